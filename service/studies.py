"""Design studies: request checks, the stored row table, and the runner that streams chunks through the pool."""

from __future__ import annotations

import logging
import math
import threading
import time
import uuid
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, CancelledError, Future, ThreadPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

import numpy as np
from pydantic import ValidationError
from sqlalchemy.orm import Session, sessionmaker

from solver import PEAK_KEYS, LinearModel

from . import repository as repo
from . import study as st
from .calibration import resolve
from .config import Settings
from .db import as_utc, session_scope
from .errors import TYPE_BASE, Conflict, InvalidScenario, NotFound
from .models import STUDY_TERMINAL, Study, StudyState
from .presets import PRESETS
from .schemas import Scenario, StudyRequest
from .service import check_limits, invalid_token, seal, unseal
from .simulation import ELEMENT_KEYS, ENERGY_KEYS, IMPACT_KEYS, pack, scenario_model, unpack

if TYPE_CHECKING:
    from .jobs import JobManager

log = logging.getLogger(__name__)
CODEC = "zstd+shuffle8/f8le"
MAX_STARTS = 5  # a study is resumed after at most this many interrupted starts
POOL_WAIT = 120.0  # s a study waits for a pool being rebuilt
QUANTILES = (0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 0.99)
BEST_ROWS = 10


def utcnow() -> datetime:
    return datetime.now(UTC)


def _err(pointer: str, detail: str, code: str) -> InvalidScenario:
    return InvalidScenario(detail, errors=[{"source": "body", "pointer": pointer,
                                            "field": pointer.strip("/").replace("/", "."), "detail": detail,
                                            "code": code}])


def base_doc(req: StudyRequest) -> dict[str, Any]:
    """The base scenario document (a preset's or the request's)."""
    sc = PRESETS[req.preset].scenario if req.preset is not None else req.base
    assert sc is not None
    return sc.model_dump(mode="json")


def metric_keys(model: Any) -> dict[str, frozenset[str]]:
    """Metric keys each group of a model offers (``<group>.<key>``)."""
    crush = not isinstance(model, LinearModel)
    body = frozenset((*PEAK_KEYS, "settling_time"))
    element = frozenset((*ELEMENT_KEYS, *(("plastic_energy", "permanent_set") if crush else ())))
    groups = {b: body for b in model.body_names} | {e: element for e in model.element_names}
    groups["energy"] = frozenset((*ENERGY_KEYS, *(("plastic_final",) if crush else ())))
    if crush:
        groups["impact"] = frozenset(k for k in IMPACT_KEYS if k != "reference_body")
    return groups


def default_metrics(model: Any) -> tuple[str, ...]:
    return tuple(f"{b}.{p}_{q}" for b in model.body_names for q in ("displacement", "velocity", "acceleration")
                 for p in ("max", "min"))


def check(*, settings: Settings, req: StudyRequest) -> tuple[dict[str, Any], tuple[str, ...], int]:
    """422s naming the field for what the schema cannot see; returns (base document, metrics, rows)."""
    if req.preset is not None and req.preset not in PRESETS:
        raise _err("/preset", f"unknown preset; one of {sorted(PRESETS)}", "unknown_preset")
    doc = base_doc(req)
    for i, p in enumerate(req.parameters):
        try:
            node, key = resolve(doc, p.path)
            value = node[key]  # type: ignore[index]
        except (KeyError, IndexError, TypeError):
            raise _err(f"/parameters/{i}/path", f"unknown parameter path {p.path!r}", "unknown_path") from None
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise _err(f"/parameters/{i}/path", f"{p.path} is not a number in the scenario", "not_a_number")
    space = st.Space.of(req)
    try:
        check_limits(Scenario.model_validate(doc), settings)
    except InvalidScenario as exc:
        raise _err("/base" + (exc.errors or [{}])[0].get("pointer", ""), exc.detail or "over a limit",
                   "limit") from None
    # every value a parameter takes lies between its extremes; the field constraints are intervals
    extremes: list[tuple[str, list[float]]] = []
    for p in req.parameters:
        vals = [v for v in (p.lower, p.upper) if v is not None] if req.kind != "grid" else []
        if p.values is not None and req.kind == "grid":
            vals += [min(p.values), max(p.values)]
        extremes.append(("values" if req.kind == "grid" else "lower", sorted(set(vals))))
    for i, (field, vals) in enumerate(extremes):
        for v in vals:
            try:
                sc = Scenario.model_validate(st.with_values(doc, (space.paths[i],), np.array([v])))
                check_limits(sc, settings)
            except (ValidationError, InvalidScenario) as exc:
                msg = exc.errors()[0]["msg"] if isinstance(exc, ValidationError) else exc.detail
                where = field if field == "values" or v == vals[0] else "upper"
                raise _err(f"/parameters/{i}/{where}", f"{space.paths[i]} = {v:g} is not a valid scenario: {msg}",
                           "invalid_value") from None
    for which, pick in (("lowest", 0), ("highest", -1)):
        xs = np.array([vals[pick] for _, vals in extremes])
        try:
            sc = Scenario.model_validate(st.with_values(doc, space.paths, xs))
            check_limits(sc, settings)
        except (ValidationError, InvalidScenario) as exc:
            msg = exc.errors()[0]["msg"] if isinstance(exc, ValidationError) else exc.detail
            raise _err("/parameters", f"every parameter at its {which} value is not a valid scenario: {msg}",
                       "invalid_combination") from None
    model = scenario_model(Scenario.model_validate(doc))
    groups = metric_keys(model)
    named: list[tuple[str, str]] = [(f"/metrics/{i}", m) for i, m in enumerate(req.metrics or [])]
    if req.objective is not None:
        named.append(("/objective/metric", req.objective.metric))
    named += [(f"/constraints/{i}/metric", c.metric) for i, c in enumerate(req.constraints)]
    named += [(f"/targets/{i}/metric", t.metric) for i, t in enumerate(req.targets)]
    if req.rank_by is not None:
        named.append(("/rank_by", req.rank_by))
    for pointer, m in named:
        group, key = m.split(".", 1)
        if group not in groups:
            raise _err(pointer, f"{m} is not a metric: no body or element {group!r} (groups: {sorted(groups)})",
                       "unknown_metric")
        if key not in groups[group]:
            raise _err(pointer, f"{m} is not a metric; {group} has {sorted(groups[group])}", "unknown_metric")
    metrics = req.metric_names() if req.metrics else tuple(dict.fromkeys(default_metrics(model)
                                                                         + req.metric_names()))
    rows = st.design_size(req)
    if rows > settings.max_study_scenarios:
        pointer = {"grid": "/parameters", "optimize": "/max_iterations"}.get(req.kind, "/n")
        raise _err(pointer, f"the study has {rows} scenarios, beyond the limit of {settings.max_study_scenarios}",
                   "too_many_scenarios")
    if req.kind == "sensitivity" and req.n is not None and (req.n & (req.n - 1) or req.n < 16):
        raise _err("/n", "Saltelli sampling needs n to be a power of 2, at least 16", "not_power_of_two")
    return doc, metrics, rows


def chunk_rows(settings: Settings, req: StudyRequest, metrics: tuple[str, ...]) -> int:
    """Rows per chunk, fixed when the study is created (a resumed study keeps its chunks)."""
    doc = base_doc(req)
    vectorised = st.batch_mapping(doc, st.Space.of(req), metrics, float(doc["simulation"]["end_time"])) is not None
    # a row run in full takes milliseconds: small chunks keep a simulation from waiting long behind one
    return settings.study_chunk_rows if vectorised else max(16, settings.study_chunk_rows // 64)


def columns_of(study_id: str, sessions: sessionmaker[Session]) -> dict[str, Any]:
    with session_scope(sessions) as s:
        row = repo.get_study(session=s, study_id=study_id)
        return dict(row.columns or {}) if row is not None else {}


def create(*, session: Session, settings: Settings, req: StudyRequest) -> Study:
    """Check the request and insert its job row (committed by the caller before dispatch)."""
    _, metrics, rows = check(settings=settings, req=req)
    now = utcnow()
    study = Study(id=str(uuid.uuid4()), name=req.name, kind=req.kind, state=StudyState.queued,
                  request=req.model_dump(mode="json"), attempts=0, rows_total=rows, rows_done=0, rows_failed=0,
                  columns={"parameters": [p.path for p in req.parameters], "metrics": list(metrics),
                           "chunk_rows": chunk_rows(settings, req, metrics)},
                  created_at=now, updated_at=now)
    return repo.add_study(session=session, study=study)


def get(*, session: Session, study_id: str) -> Study:
    row = repo.get_study(session=session, study_id=study_id)
    if row is None:
        raise NotFound(f"no study {study_id}")
    return row


def is_done(row: Study) -> bool:
    """Terminal, and for a cancel: its in-flight chunks stored and its summary written."""
    return row.state in STUDY_TERMINAL and row.finished_at is not None


def to_resource(row: Study) -> dict[str, Any]:
    """The API representation of a study row."""
    started = as_utc(row.started_at)
    end = as_utc(row.finished_at) if is_done(row) else utcnow()
    elapsed = (end - started).total_seconds() if started and end else None
    rate = row.rows_done / elapsed if elapsed and row.rows_done else None
    eta = 0.0 if is_done(row) else (
        max(row.rows_total - row.rows_done, 0) / rate if rate else None)
    return {
        "id": row.id, "name": row.name, "state": row.state.value, "done": is_done(row),
        "created_at": as_utc(row.created_at), "started_at": started, "finished_at": as_utc(row.finished_at),
        "request": row.request, "columns": row.columns,
        "progress": {"done": row.rows_done, "total": row.rows_total, "failed": row.rows_failed, "elapsed": elapsed,
                     "eta": eta, "rate": rate},
        "error": row.error if row.state == StudyState.failed else None,
        "summary": row.summary, "result": row.result,
        "links": {"self": f"/v1/studies/{row.id}", "rows": f"/v1/studies/{row.id}/rows",
                  "csv": f"/v1/studies/{row.id}/rows.csv", "cancel": f"/v1/studies/{row.id}:cancel"},
    }


def cancel(*, session: Session, study_id: str) -> Study:
    """Stop a running study; it keeps the rows it finished."""
    row = get(session=session, study_id=study_id)
    if not repo.cancel_study(session=session, study_id=study_id, now=utcnow()):
        raise Conflict(f"study {study_id} is already {row.state.value}")
    session.expire(row)
    return row


# the row table ----------------------------------------------------------------------------------------------


def pack_rows(X: np.ndarray, Y: np.ndarray, ok: np.ndarray) -> bytes:
    """Parameters, metrics and the ok flag of consecutive rows as one compressed column-major matrix."""
    cols = np.column_stack([X, Y, ok.astype(float)])
    _, data = pack({str(i): cols[:, i] for i in range(cols.shape[1])})
    return data


def unpack_rows(data: bytes, n_rows: int, P: int, M: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cols = unpack(data, P + M + 1, n_rows)
    return cols[:P].T, cols[P:P + M].T, cols[P + M] > 0.5


def iter_rows(*, session: Session, row: Study, first: int = 0,
              last: int | None = None) -> Iterator[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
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
            out.append(_row(a + r, params, metrics, X[r], Y[r], bool(ok[r])))
    nxt = offset + size
    return out, nxt if nxt < end else None


def _row(index: int, params: list[str], metrics: list[str], x: np.ndarray, y: np.ndarray,
         ok: bool) -> dict[str, Any]:
    return {"index": index, "ok": ok, "parameters": dict(zip(params, map(float, x), strict=True)),
            "metrics": {m: (float(v) if ok and math.isfinite(v) else None) for m, v in zip(metrics, y, strict=True)}}


def csv_lines(*, session: Session, row: Study) -> Iterator[str]:
    """The whole table as CSV, chunk by chunk; failed rows have empty metrics."""
    assert row.columns is not None
    params, metrics = row.columns["parameters"], row.columns["metrics"]
    yield ",".join(["index", "ok", *params, *metrics]) + "\n"
    for a, X, Y, ok in iter_rows(session=session, row=row):
        lines = []
        for r in range(X.shape[0]):
            ys = [repr(float(v)) if ok[r] and math.isfinite(v) else "" for v in Y[r]]
            lines.append(",".join([str(a + r), "1" if ok[r] else "0", *map(repr, map(float, X[r])), *ys]))
        yield "\n".join(lines) + "\n"


def csv_stream(sessions: sessionmaker[Session], study_id: str) -> Iterator[str]:
    """:func:`csv_lines` in a session of its own (the response outlives the request's)."""
    with session_scope(sessions) as s:
        row = repo.get_study(session=s, study_id=study_id)
        if row is not None:
            yield from csv_lines(session=s, row=row)


def encode_offset(offset: int, study_id: str, secret: str) -> str:
    """An opaque, signed page token for a row offset of one study."""
    return seal([study_id, offset], secret)


def decode_offset(token: str, study_id: str, secret: str) -> int:
    value = unseal(token, secret, "study")
    try:
        sid, offset = value
    except (ValueError, TypeError) as exc:
        raise invalid_token("study") from exc
    if sid != study_id or not isinstance(offset, int) or offset < 0:
        raise invalid_token("study")
    return offset


def rank_key(req: StudyRequest, metrics: list[str]) -> tuple[int, float, bool] | None:
    """(column, sign, absolute) ordering the best rows: smaller key first."""
    if req.rank_by is not None:
        return metrics.index(req.rank_by), 1.0 if req.rank_order == "min" else -1.0, False
    if req.objective is not None:
        return (metrics.index(req.objective.metric), 1.0 if req.objective.sense == "min" else -1.0,
                req.objective.absolute)
    if not metrics:
        return None
    return 0, 1.0 if req.rank_order == "min" else -1.0, False


SUMMARY_FLOATS = 8_000_000  # metric values held at once while summarising (64 MB)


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


def summarise(*, session: Session, row: Study, req: StudyRequest) -> dict[str, Any]:
    """Per-metric statistics over the successful rows and the best rows, a bounded group of columns at a time."""
    assert row.columns is not None
    params, metrics = row.columns["parameters"], row.columns["metrics"]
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
            col = good[:, j]
            col = col[np.isfinite(col)]  # a metric a run does not define (a contact's permanent set) is left out
            if col.size == 0:
                stats[metrics[c]] = {"count": 0}
                continue
            q = np.quantile(col, QUANTILES)
            stats[metrics[c]] = {"count": int(col.size), "min": float(col.min()), "max": float(col.max()),
                                 "mean": float(col.mean()), "std": float(col.std())} | {
                f"q{round(p * 100):02d}": float(v) for p, v in zip(QUANTILES, q, strict=True)}
        del good
        if kept is None:
            del Y  # a group at a time within the summary budget
    best: list[dict[str, Any]] = []
    key = rank_key(req, metrics)
    if key is not None and ok.any():
        c, sign, absolute = key
        if req.kind == "optimize" and req.rank_by is None:
            # best means what the optimiser means: feasible first, then objective (or target error)
            need = req.metric_names()
            cols = [metrics.index(m) for m in need]
            Y = kept[1][:, cols] if kept else metric_columns(session=session, row=row, cols=cols)[0]
            score = st.penalised(req, need, Y, ok)
            score = np.where(score >= 1e30, np.inf, score)
        else:
            Y = kept[1][:, [c]] if kept else metric_columns(session=session, row=row, cols=[c])[0]
            score = sign * (np.abs(Y[:, 0]) if absolute else Y[:, 0])
            score = np.where(ok & np.isfinite(score), score, np.inf)
        k = min(max(BEST_ROWS, req.keep_histories), int(np.isfinite(score).sum()))
        top = (np.argpartition(score, k - 1)[:k] if 0 < k < score.size else np.arange(score.size) if k
               else np.zeros(0, dtype=int))
        top = top[np.argsort(score[top], kind="stable")]
        # positions in the stored rows are design indices only without gaps (a cancelled study may have some)
        bounds = repo.chunk_bounds(session=session, study_id=row.id)
        starts = np.cumsum([0] + [n for _, n in bounds])
        chunk = np.searchsorted(starts, top, side="right") - 1
        index = np.array([a for a, _ in bounds])[chunk] + top - starts[chunk]
        wanted = {int(i): rank for rank, i in enumerate(index)}
        found: dict[int, dict[str, Any]] = {}
        for a0 in sorted({int(x) for x in np.array([a for a, _ in bounds])[chunk]}):  # only the chunks holding them
            for a, X, Yc, okc in iter_rows(session=session, row=row, first=a0, last=a0 + 1):
                for i in [i for i in wanted if a <= i < a + X.shape[0]]:
                    found[i] = _row(i, params, metrics, X[i - a], Yc[i - a], bool(okc[i - a]))
        best = [found[i] for i in sorted(found, key=wanted.__getitem__)]
    rank = "optimizer score (feasible first)" if req.kind == "optimize" and req.rank_by is None else (
        metrics[key[0]] if key else None)
    return {"rows": int(n_rows), "ok": int(ok.sum()), "metrics": stats, "best": best, "rank_by": rank}


def row_scenario(*, session: Session, row: Study, index: int) -> Scenario:
    """The scenario of one stored row (to run it as a simulation)."""
    if not 0 <= index < max(row.rows_total, row.rows_done):
        raise NotFound(f"study {row.id} has no row {index}")
    page, _ = row_page(session=session, row=row, offset=index, size=1)
    if not page or page[0]["index"] != index:
        raise NotFound(f"row {index} of study {row.id} is not stored (yet)")
    req = StudyRequest.model_validate(row.request)
    space = st.Space.of(req)
    x = np.array([page[0]["parameters"][p] for p in space.paths])
    doc = st.with_values(base_doc(req), space.paths, x) | {"name": f"{req.name} row {index}"}
    try:
        return Scenario.model_validate(doc)
    except ValidationError as exc:
        raise _err("/index", f"row {index} is not a valid scenario: {exc.errors()[0]['msg']}",
                   "invalid_row") from None


# the runner -------------------------------------------------------------------------------------------------


class Cancelled(Exception):
    pass


def _retriable() -> tuple[type[BaseException], ...]:
    """Errors of a chunk whose worker died or whose pool was replaced: the chunk is run again."""
    out: list[type[BaseException]] = [BrokenProcessPool, CancelledError]
    try:
        from distributed import KilledWorker

        out.append(KilledWorker)
    except ImportError:  # pragma: no cover - distributed is a dependency
        pass
    return tuple(out)


RETRIABLE = _retriable()


class StudyRunner:
    """Runs studies: the design is cut into chunks, evaluated in the job manager's pool, stored as they finish.

    The study row is the source of truth: stored chunks are skipped when an interrupted study resumes,
    and a cancel (a state change in the database) stops it at the next chunk.
    """

    def __init__(self, sessions: sessionmaker[Session], jobs: JobManager, settings: Settings) -> None:
        self.sessions, self.jobs, self.settings = sessions, jobs, settings
        self._threads = ThreadPoolExecutor(max_workers=settings.concurrent_studies, thread_name_prefix="study")
        self._events: dict[str, threading.Event] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()

    def start(self) -> None:
        """Resume the studies a stopped service left unfinished."""
        with session_scope(self.sessions) as s:
            ids = repo.unfinished_studies(session=s)
        for i in ids:
            self.submit(i)
        if ids:
            log.info("resuming %d unfinished studies", len(ids))

    def stop(self) -> None:
        """Stop taking chunks (the pool is shut down next); unfinished studies resume at the next start."""
        self._stop.set()

    def shutdown(self) -> None:
        self._stop.set()
        self._threads.shutdown(wait=True, cancel_futures=True)

    def submit(self, study_id: str) -> None:
        """Run (or resume, or finish after a cancel) a study; a study already queued or running here is left."""
        with self._lock:
            if study_id in self._events:
                return
            self._events[study_id] = threading.Event()
        self._threads.submit(self._guarded, study_id)

    def wait(self, study_id: str, timeout: float) -> bool:
        with self._lock:
            ev = self._events.get(study_id)
        return True if ev is None else ev.wait(timeout)

    def _guarded(self, study_id: str) -> None:
        try:
            self._run(study_id)
        except Cancelled:
            pass
        except Exception as exc:
            if self._stop.is_set():
                return  # shutting down: resumed at the next start
            log.exception("study %s failed", study_id)
            detail = f"{type(exc).__name__}: {exc}"
            problem = {"type": TYPE_BASE + "internal", "title": "Internal error", "status": 500, "detail": detail}
            with session_scope(self.sessions) as s:
                repo.finish_study(session=s, study_id=study_id, now=utcnow(), summary=None, result=None,
                                  error=problem, message=detail[:500])
        finally:
            with self._lock:
                ev = self._events.pop(study_id, None)
            if ev is not None and not self._stop.is_set():
                ev.set()

    # evaluation in the pool ---------------------------------------------------------------------------------
    def _submit_chunk(self, spec: str, X: np.ndarray) -> Future[tuple[np.ndarray, np.ndarray]]:
        """Submit to the current pool, waiting (bounded) while it is being rebuilt."""
        deadline = time.monotonic() + POOL_WAIT
        refused = 0
        while True:
            if self._stop.is_set():
                raise Cancelled
            ex = self.jobs.pool()
            if ex is not None:
                try:
                    return ex.submit(st.evaluate_chunk, spec, X)
                except (BrokenProcessPool, RuntimeError):
                    refused += 1
                    self.jobs.pool_broken(ex)
            if refused >= 3 or time.monotonic() > deadline:
                raise RuntimeError("the worker pool is unavailable")
            time.sleep(0.1)

    def _result(self, fut: Future[tuple[np.ndarray, np.ndarray]], spec: str,
                X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        for _attempt in range(3):
            try:
                return fut.result()
            except RETRIABLE:
                if self._stop.is_set():
                    raise Cancelled from None
                fut = self._submit_chunk(spec, X)  # a worker died (or was killed for a timeout): run it again
        return fut.result()

    def _evaluate(self, spec: str) -> st.Evaluate:
        """Evaluate rows in the pool, split across the workers."""
        def run(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            parts = np.array_split(X, min(self.settings.workers, X.shape[0]))
            futs = [(self._submit_chunk(spec, p), p) for p in parts]
            out = [self._result(f, spec, p) for f, p in futs]
            return np.vstack([y for y, _ in out]), np.concatenate([ok for _, ok in out])
        return run

    # the study ------------------------------------------------------------------------------------------
    def _store(self, study_id: str, position: int, first: int, X: np.ndarray, Y: np.ndarray, ok: np.ndarray,
               total: int | None = None) -> StudyState | None:
        with session_scope(self.sessions) as s:
            return repo.add_chunk(session=s, study_id=study_id, position=position, first_row=first,
                                  n_rows=X.shape[0], failed=int((~ok).sum()), codec=CODEC,
                                  data=pack_rows(X, Y, ok), now=utcnow(), total=total)

    def _run(self, study_id: str) -> None:
        with session_scope(self.sessions) as s:
            raw = repo.claim_study(session=s, study_id=study_id, now=utcnow())
            row = repo.get_study(session=s, study_id=study_id)
            columns = row.columns if row is not None else None
        if columns is None:
            return
        if raw is None:
            if row is not None and row.state == StudyState.cancelled and row.finished_at is None:
                self._finalise_cancelled(study_id, StudyRequest.model_validate(row.request))
            return
        assert row is not None
        if row.attempts > MAX_STARTS:  # the service died this often while running it: stop resuming it
            detail = f"the service stopped while this study was running, {row.attempts - 1} times"
            problem = {"type": TYPE_BASE + "interrupted", "title": "Study interrupted", "status": 500,
                       "detail": detail}
            with session_scope(self.sessions) as s:
                summary = summarise(session=s, row=row, req=StudyRequest.model_validate(raw))
                repo.finish_study(session=s, study_id=study_id, now=utcnow(), summary=summary, result=None,
                                  error=problem, message=detail)
            return
        req = StudyRequest.model_validate(raw)
        doc = base_doc(req)
        space = st.Space.of(req)
        metrics = tuple(columns["metrics"])
        base = st.base_values(doc, space.paths)
        spec = st.evaluator_spec(doc, space, metrics)
        result: dict[str, Any] | None = None
        if req.kind == "optimize":
            result = self._optimise(study_id, req, space, metrics, spec)
        else:
            self._stream(study_id, req, space, base, spec)
        with session_scope(self.sessions) as s:
            row = repo.get_study(session=s, study_id=study_id)
            if row is None:
                return
            summary = summarise(session=s, row=row, req=req)
            if req.kind == "sensitivity" and row.state != StudyState.cancelled:
                nloc = 1 + 4 * space.dim
                local: dict[str, Any] = {}
                sobol: dict[str, Any] = {}
                for cols in column_groups(row.rows_done, len(metrics)):
                    Y, ok = metric_columns(session=s, row=row, cols=cols)
                    names = tuple(metrics[c] for c in cols)
                    local |= st.local_sensitivity(space, base, names, Y[:nloc], ok[:nloc])
                    if req.n:
                        sobol |= st.sobol_indices(space, int(req.n), names, Y[nloc:], ok[nloc:], req.seed)
                result = {"local": local} | ({"sobol": sobol} if req.n else {})
            cancelled = row.state == StudyState.cancelled
        if req.keep_histories and not cancelled:
            result = (result or {}) | {"simulations": self._keep(req, doc, space, summary)}
        with session_scope(self.sessions) as s:
            repo.finish_study(session=s, study_id=study_id, now=utcnow(), summary=summary, result=result)

    def _finalise_cancelled(self, study_id: str, req: StudyRequest) -> None:
        """A study cancelled before (or while) it ran here: summarise what is stored and finish it."""
        with session_scope(self.sessions) as s:
            row = repo.get_study(session=s, study_id=study_id)
            if row is None:
                return
            summary = summarise(session=s, row=row, req=req)
            repo.finish_study(session=s, study_id=study_id, now=utcnow(), summary=summary, result=None)

    def _stream(self, study_id: str, req: StudyRequest, space: st.Space, base: np.ndarray, spec: str) -> None:
        chunk = int(columns_of(study_id, self.sessions).get("chunk_rows", self.settings.study_chunk_rows))
        with session_scope(self.sessions) as s:
            stored = repo.chunk_positions(session=s, study_id=study_id)
        in_flight: dict[Future[tuple[np.ndarray, np.ndarray]], tuple[int, int, np.ndarray]] = {}
        limit = self.settings.workers + 1  # one chunk queued ahead: simulations do not wait behind a backlog
        first = 0
        stop = False

        def drain(block: bool) -> bool:
            if not in_flight:
                return False
            done, _ = wait(list(in_flight), timeout=None if block else 0, return_when=FIRST_COMPLETED)
            halted = False
            for fut in done:
                pos, a, X = in_flight.pop(fut)
                Y, ok = self._result(fut, spec, X)
                state = self._store(study_id, pos, a, X, Y, ok)
                halted |= state != StudyState.running
            return halted

        for pos, X in enumerate(st.design_chunks(req, space, base, chunk)):
            a, first = first, first + X.shape[0]
            if pos in stored:
                continue
            if self._stop.is_set():
                raise Cancelled
            in_flight[self._submit_chunk(spec, X)] = (pos, a, X)
            while len(in_flight) >= limit:
                stop |= drain(True)
            stop |= drain(False)
            if stop:
                break
        while in_flight:
            drain(True)  # what is running is kept, cancelled or not

    def _optimise(self, study_id: str, req: StudyRequest, space: st.Space, metrics: tuple[str, ...],
                  spec: str) -> dict[str, Any]:
        with session_scope(self.sessions) as s:
            repo.clear_chunks(session=s, study_id=study_id, now=utcnow())  # deterministic: rerun from the seed
        counter = {"pos": 0, "rows": 0, "state": StudyState.running}

        def record(X: np.ndarray, Y: np.ndarray, ok: np.ndarray) -> None:
            state = self._store(study_id, counter["pos"], counter["rows"], X, Y, ok)  # type: ignore[arg-type]
            counter["pos"] += 1  # type: ignore[operator]
            counter["rows"] += X.shape[0]  # type: ignore[operator]
            counter["state"] = state

        def cancelled() -> bool:
            return self._stop.is_set() or counter["state"] != StudyState.running

        out = st.optimise(req, space, metrics, self._evaluate(spec), record, cancelled)
        if self._stop.is_set():
            raise Cancelled
        with session_scope(self.sessions) as s:
            row = repo.get_study(session=s, study_id=study_id)
            if row is not None and row.state == StudyState.running:
                row.rows_total = row.rows_done  # the budget was an upper bound
        return out

    def _keep(self, req: StudyRequest, doc: dict[str, Any], space: st.Space,
              summary: dict[str, Any]) -> list[dict[str, Any]]:
        """Run the best rows as ordinary simulations, with histories."""
        from . import service as svc

        out, dispatch = [], []
        with session_scope(self.sessions) as s:
            for r in summary.get("best", [])[:req.keep_histories]:
                x = np.array([r["parameters"][p] for p in space.paths])
                sc = Scenario.model_validate(st.with_values(doc, space.paths, x) | {"name": f"{req.name} row "
                                                                                          f"{r['index']}"})
                sim, needs = svc.create_simulation(session=s, settings=self.settings, scenario=sc,
                                                   idempotency_key=None)
                out.append({"row": r["index"], "simulation_id": sim.id, "link": f"/v1/simulations/{sim.id}"})
                if needs:
                    dispatch.append(sim.id)
        for sim_id in dispatch:
            self.jobs.submit(sim_id)
        return out

