# SPDX-License-Identifier: BSD-3-Clause
"""Job rows: their states, the columns every job table has, and the queries the runner runs on any of them."""

from __future__ import annotations

import enum
from datetime import datetime
from typing import Any

from sqlalchemy import (
    JSON,
    BindParameter,
    DateTime,
    Integer,
    String,
    Table,
    Update,
    and_,
    bindparam,
    func,
    or_,
    select,
    update,
)
from sqlalchemy.orm import Mapped, Session, mapped_column


class JobState(enum.StrEnum):
    """Lifecycle of a job; only studies are ever ``cancelled``."""

    queued = "queued"
    running = "running"
    succeeded = "succeeded"
    failed = "failed"
    cancelled = "cancelled"


UNFINISHED = (JobState.queued, JobState.running)
TERMINAL = (JobState.succeeded, JobState.failed, JobState.cancelled)


class JobColumns:
    """Columns shared by the simulation, calibration and study tables (the row is the job's source of truth)."""

    id: Mapped[str] = mapped_column(String(36), primary_key=True)
    name: Mapped[str] = mapped_column(String(200), index=True)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    message: Mapped[str | None] = mapped_column(String(500))
    error: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), index=True)
    started_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    updated_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    state: Mapped[JobState]


JobTable = type[Any]  # a mapped class with JobColumns and a ``state`` column


def _unfinished(table: JobTable) -> Any:
    """Queued or running, or cancelled while running and not yet wound up (its runner stopped first)."""
    return or_(table.state.in_(UNFINISHED), and_(table.state == JobState.cancelled, table.finished_at.is_(None)))


_CLAIMS: dict[JobTable, Update] = {}


def _claim_statement(table: JobTable) -> Update:
    """The claim, built once per table (a statement used on every job: its compiled form is reused)."""
    if table in _CLAIMS:
        return _CLAIMS[table]
    t: Table = table.__table__
    now: BindParameter[datetime] = bindparam("p_now")
    _CLAIMS[table] = (
        update(t)
        .where(t.c.id == bindparam("p_id"), t.c.state.in_(UNFINISHED))
        .values(
            state=JobState.running,
            updated_at=now,
            attempts=t.c.attempts + 1,
            started_at=func.coalesce(t.c.started_at, now),
        )
    )
    return _CLAIMS[table]


def claim(*, session: Session, table: JobTable, job_id: str, now: datetime) -> JobState | None:
    """Start (or resume) a job: queued or running becomes running and counts an attempt; a job cancelled but not
    wound up stays cancelled; None if it is gone or finished."""
    res = session.execute(_claim_statement(table), {"p_id": job_id, "p_now": now})
    if res.rowcount:  # type: ignore[attr-defined]
        return JobState.running
    row = session.execute(select(table.state, table.finished_at).where(table.id == job_id)).first()
    return JobState.cancelled if row is not None and row[0] == JobState.cancelled and row[1] is None else None


def unclaim(*, session: Session, table: JobTable, job_id: str, now: datetime, message: str | None = None) -> None:
    """Put a running job back in the queue without charging the attempt (it never ran to its end by its fault)."""
    session.execute(
        update(table)
        .where(table.id == job_id, table.state == JobState.running)
        .values(state=JobState.queued, updated_at=now, attempts=table.attempts - 1, message=message)
    )


def requeue(*, session: Session, table: JobTable, job_id: str, now: datetime, message: str) -> None:
    """Put a running job back in the queue; the attempt stays counted."""
    session.execute(
        update(table)
        .where(table.id == job_id, table.state == JobState.running)
        .values(state=JobState.queued, updated_at=now, message=message)
    )


def attempts_of(*, session: Session, table: JobTable, job_id: str) -> int | None:
    """Attempts used by a job; None if it is gone."""
    return session.scalar(select(table.attempts).where(table.id == job_id))


def state_of(*, session: Session, table: JobTable, job_id: str) -> JobState | None:
    """A job's current state; None if it is gone."""
    return session.scalar(select(table.state).where(table.id == job_id))


def mark_failed(*, session: Session, table: JobTable, job_id: str, problem: dict[str, Any], now: datetime) -> None:
    """Terminal failure with a problem document (a job that already finished keeps its outcome)."""
    session.execute(
        update(table)
        .where(table.id == job_id, table.state.in_(UNFINISHED))
        .values(
            state=JobState.failed,
            error=problem,
            finished_at=now,
            updated_at=now,
            message=str(problem.get("detail") or problem.get("title"))[:500],
        )
    )


def unfinished(*, session: Session, table: JobTable) -> list[tuple[str, int]]:
    """(id, attempts) of the jobs a stopped service left unfinished, oldest first."""
    q = select(table.id, table.attempts).where(_unfinished(table)).order_by(table.created_at)
    return [(str(i), int(a)) for i, a in session.execute(q)]
