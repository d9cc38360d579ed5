# SPDX-License-Identifier: BSD-3-Clause
"""A study's summary: per-metric statistics over its successful rows and its best rows, within a memory budget."""

from __future__ import annotations

from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from . import repository as repo
from .models import Study
from .optimisation import penalised
from .schemas import StudyRequest
from .table import iter_rows, row_dict

QUANTILES = (0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 0.99)
BEST_ROWS = 10
SUMMARY_FLOATS = 8_000_000  # metric values held at once while summarising (64 MB)


def rank_key(req: StudyRequest, metrics: list[str]) -> tuple[int, float, bool] | None:
    """(column, sign, absolute) ordering the best rows: smaller key first."""
    if req.rank_by is not None:
        return metrics.index(req.rank_by), 1.0 if req.rank_order == "min" else -1.0, False
    if req.objective is not None:
        return (
            metrics.index(req.objective.metric),
            1.0 if req.objective.sense == "min" else -1.0,
            req.objective.absolute,
        )
    if not metrics:
        return None
    return 0, 1.0 if req.rank_order == "min" else -1.0, False


def metric_columns(*, session: Session, row: Study, cols: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Some metric columns of every stored row, in design order, and the ok flags."""
    ys, oks = [], []
    for _, _, Y, ok in iter_rows(session=session, row=row):
        ys.append(Y[:, cols].copy())
        oks.append(ok)
    if not ys:
        return np.zeros((0, len(cols))), np.zeros(0, bool)
    return np.vstack(ys), np.concatenate(oks)


def column_groups(n_rows: int, n_metrics: int) -> list[list[int]]:
    """Metric columns in groups small enough that a group of every row fits the summary budget."""
    width = max(1, SUMMARY_FLOATS // max(n_rows, 1))
    return [list(range(a, min(a + width, n_metrics))) for a in range(0, n_metrics, width)]


def _statistics(col: np.ndarray) -> dict[str, Any]:
    col = col[np.isfinite(col)]  # a metric a run does not define (a contact's permanent set) is left out
    if col.size == 0:
        return {"count": 0}
    q = np.quantile(col, QUANTILES)
    return {
        "count": int(col.size),
        "min": float(col.min()),
        "max": float(col.max()),
        "mean": float(col.mean()),
        "std": float(col.std()),
    } | {f"q{round(p * 100):02d}": float(v) for p, v in zip(QUANTILES, q, strict=True)}


def _scores(
    *,
    session: Session,
    row: Study,
    req: StudyRequest,
    metrics: list[str],
    ok: np.ndarray,
    kept: tuple[list[int], np.ndarray] | None,
) -> np.ndarray | None:
    """A score per row, smaller is better, inf for failed rows; None when nothing ranks the rows."""
    key = rank_key(req, metrics)
    if key is None or not ok.any():
        return None
    c, sign, absolute = key

    def columns(cols: list[int]) -> np.ndarray:
        return kept[1][:, cols] if kept else metric_columns(session=session, row=row, cols=cols)[0]

    if req.kind == "optimize" and req.rank_by is None:
        # best means what the optimiser means: feasible first, then objective (or target error)
        need = req.metric_names()
        score = penalised(req, need, columns([metrics.index(m) for m in need]), ok)
        return np.where(score >= 1e30, np.inf, score)
    Y = columns([c])
    score = sign * (np.abs(Y[:, 0]) if absolute else Y[:, 0])
    return np.where(ok & np.isfinite(score), score, np.inf)


def _best(*, session: Session, row: Study, score: np.ndarray, count: int) -> list[dict[str, Any]]:
    """The ``count`` best rows by ``score`` (positions in the stored rows), read back from their chunks only."""
    assert row.columns is not None
    params, metrics = row.columns["parameters"], row.columns["metrics"]
    k = min(count, int(np.isfinite(score).sum()))
    top = (
        np.argpartition(score, k - 1)[:k]
        if 0 < k < score.size
        else np.arange(score.size)
        if k
        else np.zeros(0, dtype=int)
    )
    top = top[np.argsort(score[top], kind="stable")]
    # positions in the stored rows are design indices only without gaps (a cancelled study may have some)
    bounds = repo.chunk_bounds(session=session, study_id=row.id)
    starts = np.cumsum([0] + [n for _, n in bounds])
    chunk = np.searchsorted(starts, top, side="right") - 1
    firsts = np.array([a for a, _ in bounds])
    index = firsts[chunk] + top - starts[chunk]
    wanted = {int(i): rank for rank, i in enumerate(index)}
    found: dict[int, dict[str, Any]] = {}
    for a0 in sorted({int(x) for x in firsts[chunk]}):
        for a, X, Yc, okc in iter_rows(session=session, row=row, first=a0, last=a0 + 1):
            for i in [i for i in wanted if a <= i < a + X.shape[0]]:
                found[i] = row_dict(i, params, metrics, X[i - a], Yc[i - a], bool(okc[i - a]))
    return [found[i] for i in sorted(found, key=wanted.__getitem__)]


def summarise(*, session: Session, row: Study, req: StudyRequest) -> dict[str, Any]:
    """Per-metric statistics over the successful rows and the best rows, a bounded group of columns at a time."""
    assert row.columns is not None
    metrics = row.columns["metrics"]
    n_rows = sum(n for _, n in repo.chunk_bounds(session=session, study_id=row.id))
    if n_rows == 0:
        return {"rows": 0, "ok": 0, "metrics": {}, "best": []}
    stats: dict[str, Any] = {}
    ok = np.zeros(0, bool)
    groups = column_groups(n_rows, len(metrics))
    kept: tuple[list[int], np.ndarray] | None = None  # the one group of every column, kept for the ranking
    for cols in groups:
        Y, ok = metric_columns(session=session, row=row, cols=cols)
        if len(groups) == 1:
            kept = (cols, Y)
        good = Y[ok]
        for j, c in enumerate(cols):
            stats[metrics[c]] = _statistics(good[:, j])
        del good, Y  # a group at a time within the summary budget
    score = _scores(session=session, row=row, req=req, metrics=metrics, ok=ok, kept=kept)
    best = (
        [] if score is None else _best(session=session, row=row, score=score, count=max(BEST_ROWS, req.keep_histories))
    )
    rank = (
        "optimizer score (feasible first)"
        if req.kind == "optimize" and req.rank_by is None
        else (metrics[key[0]] if (key := rank_key(req, metrics)) else None)
    )
    return {"rows": int(n_rows), "ok": int(ok.sum()), "metrics": stats, "best": best, "rank_by": rank}
