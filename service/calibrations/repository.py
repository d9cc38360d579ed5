# SPDX-License-Identifier: BSD-3-Clause
"""Calibration queries. Functions only add/flush; the caller's unit of work commits."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from ..kit.jobs import UNFINISHED, JobState
from ..kit.pagination import newest_first
from .models import Calibration


def add_calibration(*, session: Session, cal: Calibration) -> Calibration:
    """Insert a calibration job row."""
    session.add(cal)
    session.flush()
    return cal


def get_calibration(*, session: Session, cal_id: str) -> Calibration | None:
    """One calibration by id."""
    return session.get(Calibration, cal_id)


def list_calibrations(
    *, session: Session, cursor: tuple[datetime, str] | None = None, limit: int = 20
) -> list[Calibration]:
    """Newest first, keyset-paginated after ``cursor`` (created_at, id)."""
    return list(session.scalars(newest_first(select(Calibration), Calibration, cursor, limit)))


def delete_calibration(*, session: Session, cal: Calibration) -> None:
    """Remove a calibration."""
    session.delete(cal)
    session.flush()


def save_progress(*, session: Session, cal_id: str, progress: dict[str, Any], now: datetime) -> None:
    """Progress of a running calibration."""
    session.execute(
        update(Calibration)
        .where(Calibration.id == cal_id, Calibration.state == JobState.running)
        .values(progress=progress, updated_at=now)
    )


def save_calibration(
    *, session: Session, cal_id: str, result: dict[str, Any], progress: dict[str, Any], now: datetime, pid: int | None
) -> bool:
    """The fitted result and the succeeded state together; False if the job was deleted or finished."""
    res = session.execute(
        update(Calibration)
        .where(Calibration.id == cal_id, Calibration.state.in_(UNFINISHED))
        .values(
            state=JobState.succeeded,
            result=result,
            progress=progress,
            finished_at=now,
            updated_at=now,
            worker_pid=pid,
            message=None,
            error=None,
        )
    )
    return bool(res.rowcount)  # type: ignore[attr-defined]


def mark_failed(*, session: Session, cal_id: str, problem: dict[str, Any], now: datetime, pid: int) -> None:
    """A fit that failed: terminal, with its problem document (a finished job keeps its outcome)."""
    session.execute(
        update(Calibration)
        .where(Calibration.id == cal_id, Calibration.state.in_(UNFINISHED))
        .values(
            state=JobState.failed,
            error=problem,
            finished_at=now,
            updated_at=now,
            worker_pid=pid,
            message=str(problem.get("detail") or problem.get("title"))[:500],
        )
    )
