# SPDX-License-Identifier: BSD-3-Clause
"""Simulation queries. Functions only add/flush; the caller's unit of work commits."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime
from typing import Any

from sqlalchemy import Row, Table, bindparam, delete, exists, insert, select, update
from sqlalchemy.orm import Session

from ..kit.db import as_utc
from ..kit.jobs import UNFINISHED, JobState
from ..kit.pagination import newest_first
from .models import Metric, Simulation, TimeHistory

OPS = {"lt": "__lt__", "le": "__le__", "gt": "__gt__", "ge": "__ge__"}
_SIMULATIONS: Table = Simulation.__table__  # type: ignore[assignment]
_METRICS: Table = Metric.__table__  # type: ignore[assignment]
_HISTORIES: Table = TimeHistory.__table__  # type: ignore[assignment]


def add_simulation(*, session: Session, sim: Simulation) -> Simulation:
    """Insert a simulation row."""
    session.add(sim)
    session.flush()
    return sim


_INSERT = insert(_SIMULATIONS)
_COLUMNS = tuple(c.key for c in _SIMULATIONS.columns)


def insert_simulation(*, session: Session, sim: Simulation) -> None:
    """Insert the row of a new simulation object without adding it to the session (the hot path of a POST)."""
    session.execute(_INSERT, {c: getattr(sim, c, None) for c in _COLUMNS})


_READ = select(_SIMULATIONS).where(_SIMULATIONS.c.id == bindparam("p_id"))


def read_simulation(*, session: Session, sim_id: str) -> Row[Any] | None:
    """A simulation's row as plain values, not as an ORM object (what a read of its resource needs)."""
    return session.execute(_READ, {"p_id": sim_id}).first()


def get_simulation(*, session: Session, sim_id: str) -> Simulation | None:
    """One simulation by id."""
    return session.get(Simulation, sim_id)


def get_by_idempotency_key(*, session: Session, key: str) -> Simulation | None:
    """The simulation created with this Idempotency-Key, if any."""
    return session.scalars(select(Simulation).where(Simulation.idempotency_key == key)).first()


def find_reusable(*, session: Session, request_hash: str) -> Simulation | None:
    """A succeeded simulation of the same physics with stored histories."""
    q = (
        select(Simulation)
        .where(Simulation.request_hash == request_hash, Simulation.state == JobState.succeeded)
        .where(exists().where(TimeHistory.simulation_id == Simulation.id))
        .order_by(Simulation.created_at)
        .limit(1)
    )
    return session.scalars(q).first()


def list_simulations(
    *,
    session: Session,
    state: JobState | None = None,
    name: str | None = None,
    created_after: datetime | None = None,
    created_before: datetime | None = None,
    metric_bounds: Sequence[tuple[str, str, float]] = (),
    cursor: tuple[datetime, str] | None = None,
    limit: int = 20,
) -> list[Simulation]:
    """Newest first, keyset-paginated after ``cursor`` (created_at, id)."""
    q = select(Simulation)
    if state is not None:
        q = q.where(Simulation.state == state)
    if name is not None:
        q = q.where(Simulation.name == name)
    # timestamps are stored in UTC (SQLite keeps no offset): compare in UTC
    if created_after is not None:
        q = q.where(Simulation.created_at >= as_utc(created_after))
    if created_before is not None:
        q = q.where(Simulation.created_at < as_utc(created_before))
    for metric, op, value in metric_bounds:
        cond = getattr(Metric.value, OPS[op])(value)
        q = q.where(exists().where(Metric.simulation_id == Simulation.id, Metric.name == metric, cond))
    return list(session.scalars(newest_first(q, Simulation, cursor, limit)))


def delete_simulation(*, session: Session, sim: Simulation) -> None:
    """Remove a run, its metrics and its histories."""
    session.execute(delete(Metric).where(Metric.simulation_id == sim.id))
    session.execute(delete(TimeHistory).where(TimeHistory.simulation_id == sim.id))
    session.delete(sim)
    session.flush()


# the statements of every stored run, built once so that their compiled forms are reused
_SUCCEED = (
    update(_SIMULATIONS)
    .where(_SIMULATIONS.c.id == bindparam("p_id"), _SIMULATIONS.c.state.in_(UNFINISHED))
    .values(
        state=JobState.succeeded,
        finished_at=bindparam("p_now"),
        updated_at=bindparam("p_now"),
        metrics=bindparam("p_metrics"),
        worker_pid=bindparam("p_pid"),
        message=None,
        error=None,
    )
)
_ADD_METRICS = insert(_METRICS)
_ADD_HISTORY = insert(_HISTORIES)


def save_result(*, session: Session, sim_id: str, outcome: dict[str, Any], now: datetime, pid: int) -> bool:
    """Store metrics, histories and the succeeded state together; False if the run was deleted or finished."""
    res = session.execute(_SUCCEED, {"p_id": sim_id, "p_now": now, "p_metrics": outcome["metrics"], "p_pid": pid})
    if res.rowcount == 0:  # type: ignore[attr-defined]
        return False
    session.execute(
        _ADD_METRICS, [{"simulation_id": sim_id, "name": k, "value": v} for k, v in outcome["flat"].items()]
    )
    session.execute(_ADD_HISTORY, {"simulation_id": sim_id, **outcome["history"]})
    return True


def save_failure(*, session: Session, sim_id: str, problem: dict[str, Any], now: datetime, pid: int) -> None:
    """A solve that failed: terminal, with its problem document (a finished run keeps its outcome)."""
    session.execute(
        update(Simulation)
        .where(Simulation.id == sim_id, Simulation.state.in_(UNFINISHED))
        .values(
            state=JobState.failed,
            error=problem,
            finished_at=now,
            updated_at=now,
            worker_pid=pid,
            message=str(problem.get("detail") or problem.get("title"))[:500],
        )
    )


def copy_result(*, session: Session, source: Simulation, target: Simulation) -> None:
    """Give ``target`` the stored results of ``source`` (identical physics)."""
    src_hist = session.get(TimeHistory, source.id)
    assert src_hist is not None
    rows = session.scalars(select(Metric).where(Metric.simulation_id == source.id))
    session.add_all([Metric(simulation_id=target.id, name=m.name, value=m.value) for m in rows])
    session.add(
        TimeHistory(
            simulation_id=target.id,
            n_samples=src_hist.n_samples,
            output_interval=src_hist.output_interval,
            channels=src_hist.channels,
            codec=src_hist.codec,
            data=src_hist.data,
            derivation=src_hist.derivation,
        )
    )
    session.flush()


def get_history(*, session: Session, sim_id: str) -> TimeHistory | None:
    """The stored histories of a run."""
    return session.get(TimeHistory, sim_id)
