# SPDX-License-Identifier: BSD-3-Clause
"""A study's stored row table: the chunk codec, pages of rows, the CSV stream, page tokens."""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np
from sqlalchemy.orm import Session, sessionmaker

from ..kit.codec import pack, unpack
from ..kit.db import session_scope
from ..kit.pagination import invalid_token, seal, unseal
from . import repository as repo
from .models import Study


def pack_rows(X: np.ndarray, Y: np.ndarray, ok: np.ndarray) -> bytes:
    """Parameters, metrics and the ok flag of consecutive rows as one compressed column-major matrix."""
    cols = np.column_stack([X, Y, ok.astype(float)])
    _, data = pack({str(i): cols[:, i] for i in range(cols.shape[1])})
    return data


def unpack_rows(data: bytes, n_rows: int, P: int, M: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`pack_rows`: X (n, P), Y (n, M), ok (n,)."""
    cols = unpack(data, P + M + 1, n_rows)
    return cols[:P].T, cols[P : P + M].T, cols[P + M] > 0.5


def iter_rows(
    *, session: Session, row: Study, first: int = 0, last: int | None = None
) -> Iterator[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
    """(first row index, X, Y, ok) of each stored chunk overlapping [first, last), one chunk in memory at a time."""
    assert row.columns is not None
    P, M = len(row.columns["parameters"]), len(row.columns["metrics"])
    for a, n in repo.chunk_bounds(session=session, study_id=row.id):
        if a + n <= first or (last is not None and a >= last):
            continue
        ch = repo.chunk_data(session=session, study_id=row.id, first_row=a)
        if ch is None:
            continue
        X, Y, ok = unpack_rows(ch.data, ch.n_rows, P, M)
        session.expunge(ch)
        yield a, X, Y, ok


def row_page(*, session: Session, row: Study, offset: int, size: int) -> tuple[list[dict[str, Any]], int | None]:
    """Rows [offset, offset + size) in design order and the next offset (None at the end)."""
    assert row.columns is not None
    params, metrics = row.columns["parameters"], row.columns["metrics"]
    end = max((a + n for a, n in repo.chunk_bounds(session=session, study_id=row.id)), default=0)
    out: list[dict[str, Any]] = []
    for a, X, Y, ok in iter_rows(session=session, row=row, first=offset, last=offset + size):
        for r in range(max(offset - a, 0), X.shape[0]):
            if a + r >= offset + size:
                break
            out.append(row_dict(a + r, params, metrics, X[r], Y[r], bool(ok[r])))
    nxt = offset + size
    return out, nxt if nxt < end else None


def row_dict(
    index: int, params: list[str], metrics: list[str], x: np.ndarray, y: np.ndarray, ok: bool
) -> dict[str, Any]:
    """One row as the API shows it (metrics null where the solve failed)."""
    return {
        "index": index,
        "ok": ok,
        "parameters": dict(zip(params, map(float, x), strict=True)),
        "metrics": {m: (float(v) if ok and math.isfinite(v) else None) for m, v in zip(metrics, y, strict=True)},
    }


def csv_lines(*, session: Session, row: Study, units: dict[str, str] | None = None) -> Iterator[str]:
    """The whole table as CSV, chunk by chunk; failed rows have empty metrics; headers carry ``units``."""
    assert row.columns is not None
    params, metrics = row.columns["parameters"], row.columns["metrics"]
    units = units or {}
    named = [f"{n} [{units[n]}]" if units.get(n) else n for n in (*params, *metrics)]
    yield ",".join(["index", "ok", *named]) + "\n"
    for a, X, Y, ok in iter_rows(session=session, row=row):
        lines = []
        for r in range(X.shape[0]):
            ys = [repr(float(v)) if ok[r] and math.isfinite(v) else "" for v in Y[r]]
            lines.append(",".join([str(a + r), "1" if ok[r] else "0", *map(repr, map(float, X[r])), *ys]))
        yield "\n".join(lines) + "\n"


def csv_stream(sessions: sessionmaker[Session], study_id: str, units: dict[str, str] | None = None) -> Iterator[str]:
    """:func:`csv_lines` in a session of its own (the response outlives the request's)."""
    with session_scope(sessions) as s:
        row = repo.get_study(session=s, study_id=study_id)
        if row is not None:
            yield from csv_lines(session=s, row=row, units=units)


def encode_offset(offset: int, study_id: str, secret: str) -> str:
    """An opaque, signed page token for a row offset of one study."""
    return seal([study_id, offset], secret)


def decode_offset(token: str, study_id: str, secret: str) -> int:
    """The row offset of a token made by :func:`encode_offset` for the same study; a 422 otherwise."""
    value = unseal(token, secret, "study")
    try:
        sid, offset = value
    except (ValueError, TypeError) as exc:
        raise invalid_token("study") from exc
    if sid != study_id or not isinstance(offset, int) or offset < 0:
        raise invalid_token("study")
    return offset
