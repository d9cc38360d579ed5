# SPDX-License-Identifier: BSD-3-Clause
"""The study job's body: the design streamed through the pool chunk by chunk, stored as chunks finish.

The study row is the source of truth: the chunks already stored are skipped when an interrupted study resumes,
and a cancel (a state change in the row, and the runner's flag) stops it at the next chunk; the rows finished
so far are kept and summarised.
"""

from __future__ import annotations

from concurrent.futures import FIRST_COMPLETED, wait
from datetime import datetime
from functools import partial
from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from ..kit.db import session_scope, utcnow
from ..kit.jobs import JobState
from ..kit.pool import Task
from ..kit.runner import JobContext, JobKind
from ..kit.settings import Settings
from ..simulations import service as simulations
from ..simulations.parameters import set_values, value_of
from ..simulations.schemas import Scenario
from . import repository as repo
from .analysis import local_sensitivity, sobol_indices
from .design import Space, design_chunks
from .evaluation import Evaluator, evaluate_chunk
from .models import Study
from .optimisation import Evaluate, optimise
from .schemas import StudyRequest
from .service import Plan, plan_of
from .summary import column_groups, metric_columns, summarise
from .table import pack_rows

KIND = "study"
MAX_STARTS = 5  # a study is resumed after at most this many interrupted starts


class Stopping(Exception):
    """The service is stopping: the study stays unfinished and resumes at the next start."""


def _store(ctx: JobContext, position: int, first: int, X: np.ndarray, Y: np.ndarray, ok: np.ndarray) -> JobState | None:
    """One chunk of rows in its own transaction; returns the study's state afterwards (None if deleted)."""
    with session_scope(ctx.sessions) as s:
        return repo.add_chunk(
            session=s,
            study_id=ctx.job_id,
            position=position,
            first_row=first,
            n_rows=X.shape[0],
            failed=int((~ok).sum()),
            data=pack_rows(X, Y, ok),
            now=utcnow(),
        )


def _halted(ctx: JobContext, state: JobState | None) -> bool:
    if ctx.runner.stopping:
        raise Stopping
    return state != JobState.running or ctx.cancelled()


def _stream(
    ctx: JobContext, req: StudyRequest, space: Space, base: np.ndarray, evaluator: Evaluator, chunk: int
) -> None:
    """Evaluate the design's chunks, a few in flight, storing each as it finishes; stop at a cancel or a delete."""
    with session_scope(ctx.sessions) as s:
        stored = repo.chunk_positions(session=s, study_id=ctx.job_id)
    in_flight: dict[Any, tuple[Task, int, int, np.ndarray]] = {}
    limit = ctx.runner.pool.workers + 1  # one chunk queued ahead: simulations do not wait behind a backlog
    first, stop = 0, False

    def drain(block: bool) -> bool:
        futures = [t.future for t, _, _, _ in in_flight.values()]
        done, _ = wait(futures, timeout=None if block else 0, return_when=FIRST_COMPLETED)
        halted = False
        for fut in done:
            task, pos, a, X = in_flight.pop(fut)
            Y, ok = task.result()
            halted |= _halted(ctx, _store(ctx, pos, a, X, Y, ok))
        return halted

    for pos, X in enumerate(design_chunks(req, space, base, chunk)):
        a, first = first, first + X.shape[0]
        if pos in stored:
            continue
        if _halted(ctx, JobState.running):
            break
        task = ctx.submit(evaluate_chunk, evaluator, X)
        in_flight[task.future] = (task, pos, a, X)
        while len(in_flight) >= limit:
            stop |= drain(True)
        stop |= drain(False) if in_flight else False
        if stop:
            break
    while in_flight:
        drain(True)  # what is running is kept, cancelled or not


def _evaluate(ctx: JobContext, evaluator: Evaluator) -> Evaluate:
    """Rows evaluated in the pool, split across the workers."""

    def run(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        parts = np.array_split(X, min(ctx.runner.pool.workers, X.shape[0]))
        tasks = [ctx.submit(evaluate_chunk, evaluator, p) for p in parts]
        out = [t.result() for t in tasks]
        return np.vstack([y for y, _ in out]), np.concatenate([ok for _, ok in out])

    return run


def _optimise(
    ctx: JobContext, req: StudyRequest, space: Space, metrics: tuple[str, ...], evaluator: Evaluator
) -> dict[str, Any]:
    with session_scope(ctx.sessions) as s:
        repo.clear_chunks(session=s, study_id=ctx.job_id, now=utcnow())  # deterministic: rerun from the seed
    counter: dict[str, Any] = {"pos": 0, "rows": 0, "state": JobState.running}

    def record(X: np.ndarray, Y: np.ndarray, ok: np.ndarray) -> None:
        counter["state"] = _store(ctx, counter["pos"], counter["rows"], X, Y, ok)
        counter["pos"] += 1
        counter["rows"] += X.shape[0]

    out = optimise(req, space, metrics, _evaluate(ctx, evaluator), record, lambda: _halted(ctx, counter["state"]))
    with session_scope(ctx.sessions) as s:
        row = repo.get_study(session=s, study_id=ctx.job_id)
        if row is not None and row.state == JobState.running:
            row.rows_total = row.rows_done  # the budget was an upper bound
    return out


def _sensitivity(
    session: Session, row: Study, req: StudyRequest, space: Space, base: np.ndarray, metrics: tuple[str, ...]
) -> dict[str, Any]:
    """Local elasticities and, with ``n``, Sobol indices, a bounded group of metric columns at a time."""
    nloc = 1 + 4 * space.dim
    local: dict[str, Any] = {}
    sobol: dict[str, Any] = {}
    for cols in column_groups(row.rows_done, len(metrics)):
        Y, ok = metric_columns(session=session, row=row, cols=cols)
        names = tuple(metrics[c] for c in cols)
        local |= local_sensitivity(space, base, names, Y[:nloc], ok[:nloc])
        if req.n:
            sobol |= sobol_indices(space, int(req.n), names, Y[nloc:], ok[nloc:], req.seed)
    return {"local": local} | ({"sobol": sobol} if req.n else {})


def _keep(
    ctx: JobContext, settings: Settings, req: StudyRequest, plan: Plan, summary: dict[str, Any]
) -> list[dict[str, Any]]:
    """Run the best rows as ordinary simulations, with histories."""
    out, dispatch = [], []
    with session_scope(ctx.sessions) as s:
        for r in summary.get("best", [])[: req.keep_histories]:
            x = [r["parameters"][p.path] for p in req.parameters]
            sc = Scenario.model_validate(
                set_values(plan.doc, plan.params, x) | {"name": f"{req.name} row {r['index']}"}
            )
            sim, run = simulations.create_simulation(session=s, settings=settings, scenario=sc, idempotency_key=None)
            out.append({"row": r["index"], "simulation_id": sim.id, "link": f"/v1/simulations/{sim.id}"})
            if run is not None:
                dispatch.append((sim.id, run))
    for sim_id, run in dispatch:
        ctx.submit_job(simulations.KIND, sim_id, run)
    return out


def run_job(ctx: JobContext, settings: Settings) -> None:
    """Run, resume, or wind up after a cancel, one study."""
    with session_scope(ctx.sessions) as s:
        row = repo.get_study(session=s, study_id=ctx.job_id)
        if row is None:
            return
        req, columns = StudyRequest.model_validate(row.request), dict(row.columns or {})
    plan = plan_of(req)
    space = Space.of(req)
    metrics = tuple(columns["metrics"])
    base = np.array([value_of(plan.doc, p) for p in plan.params])
    result: dict[str, Any] | None = None
    if not ctx.cancelled():
        evaluator = Evaluator.of(plan.run, plan.params, metrics)
        if req.kind == "optimize":
            result = _optimise(ctx, req, space, metrics, evaluator)
        else:
            _stream(ctx, req, space, base, evaluator, int(columns["chunk_rows"]))
    with session_scope(ctx.sessions) as s:
        row = repo.get_study(session=s, study_id=ctx.job_id)
        if row is None:
            return
        summary = summarise(session=s, row=row, req=req)
        cancelled = row.state == JobState.cancelled
        if req.kind == "sensitivity" and not cancelled:
            result = _sensitivity(s, row, req, space, base, metrics)
    if req.keep_histories and not cancelled:
        result = (result or {}) | {"simulations": _keep(ctx, settings, req, plan, summary)}
    with session_scope(ctx.sessions) as s:
        repo.finish_study(session=s, study_id=ctx.job_id, now=utcnow(), summary=summary, result=result)


def fail_study(session: Session, study_id: str, problem: dict[str, Any], now: datetime) -> None:
    """A failed study keeps the summary of what it stored."""
    row = repo.get_study(session=session, study_id=study_id)
    if row is None:
        return
    summary = summarise(session=session, row=row, req=StudyRequest.model_validate(row.request))
    repo.finish_study(
        session=session,
        study_id=study_id,
        now=now,
        summary=summary,
        result=None,
        error=problem,
        message=str(problem.get("detail"))[:500],
    )


def job_kind(settings: Settings) -> JobKind:
    """How the runner runs studies (each spreads its chunks over the whole pool)."""
    return JobKind(
        KIND,
        Study,
        partial(run_job, settings=settings),
        timeout=settings.job_timeout,
        attempts=MAX_STARTS,
        slots=settings.concurrent_studies,
        fail=fail_study,
    )
