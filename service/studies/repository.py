# SPDX-License-Identifier: BSD-3-Clause
"""Study queries: the job rows and their stored chunks. Functions only add/flush; the caller commits."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import delete, insert, select, update
from sqlalchemy.orm import Session

from ..kit.codec import CODEC
from ..kit.jobs import TERMINAL, UNFINISHED, JobState, state_of
from ..kit.pagination import newest_first
from .models import Study, StudyChunk


def add_study(*, session: Session, study: Study) -> Study:
    """Insert a study job row."""
    session.add(study)
    session.flush()
    return study


def get_study(*, session: Session, study_id: str) -> Study | None:
    """One study by id."""
    return session.get(Study, study_id)


def list_studies(*, session: Session, cursor: tuple[datetime, str] | None = None, limit: int = 20) -> list[Study]:
    """Newest first, keyset-paginated after ``cursor`` (created_at, id)."""
    return list(session.scalars(newest_first(select(Study), Study, cursor, limit)))


def delete_study(*, session: Session, study: Study) -> None:
    """Remove a study and its rows."""
    session.execute(delete(StudyChunk).where(StudyChunk.study_id == study.id))
    session.delete(study)
    session.flush()


def chunk_positions(*, session: Session, study_id: str) -> set[int]:
    """Positions of the chunks already stored."""
    return set(session.scalars(select(StudyChunk.position).where(StudyChunk.study_id == study_id)))


def clear_chunks(*, session: Session, study_id: str, now: datetime) -> None:
    """Forget a study's rows (an optimisation restarted from its seed)."""
    session.execute(delete(StudyChunk).where(StudyChunk.study_id == study_id))
    session.execute(update(Study).where(Study.id == study_id).values(rows_done=0, rows_failed=0, updated_at=now))


def add_chunk(
    *,
    session: Session,
    study_id: str,
    position: int,
    first_row: int,
    n_rows: int,
    failed: int,
    data: bytes,
    now: datetime,
) -> JobState | None:
    """Store one chunk of rows and count it; returns the study's state afterwards (None if it was deleted)."""
    if state_of(session=session, table=Study, job_id=study_id) is None:
        return None
    session.execute(
        insert(StudyChunk).values(
            study_id=study_id, position=position, first_row=first_row, n_rows=n_rows, codec=CODEC, data=data
        )
    )
    session.execute(
        update(Study)
        .where(Study.id == study_id)
        .values(rows_done=Study.rows_done + n_rows, rows_failed=Study.rows_failed + failed, updated_at=now)
    )
    return state_of(session=session, table=Study, job_id=study_id)


def chunk_bounds(*, session: Session, study_id: str) -> list[tuple[int, int]]:
    """(first_row, n_rows) of every stored chunk, in row order (no data loaded)."""
    q = (
        select(StudyChunk.first_row, StudyChunk.n_rows)
        .where(StudyChunk.study_id == study_id)
        .order_by(StudyChunk.first_row)
    )
    return [(int(a), int(b)) for a, b in session.execute(q)]


def chunk_data(*, session: Session, study_id: str, first_row: int) -> StudyChunk | None:
    """The chunk starting at ``first_row``."""
    return session.scalars(
        select(StudyChunk).where(StudyChunk.study_id == study_id, StudyChunk.first_row == first_row)
    ).first()


def finish_study(
    *,
    session: Session,
    study_id: str,
    now: datetime,
    summary: dict[str, Any] | None,
    result: dict[str, Any] | None,
    error: dict[str, Any] | None = None,
    message: str | None = None,
) -> None:
    """Terminal outcome; a study cancelled meanwhile stays cancelled but keeps its summary."""
    state = JobState.failed if error is not None else JobState.succeeded
    session.execute(update(Study).where(Study.id == study_id, Study.state.in_(UNFINISHED)).values(state=state))
    session.execute(update(Study).where(Study.id == study_id, Study.finished_at.is_(None)).values(finished_at=now))
    values: dict[str, Any] = {"summary": summary, "result": result, "error": error, "updated_at": now}
    if message is not None or error is not None:
        values["message"] = message
    session.execute(update(Study).where(Study.id == study_id).values(**values))


def cancel_study(*, session: Session, study_id: str, now: datetime) -> bool:
    """Mark an unfinished study cancelled (the runner stops, summarises and sets finished_at); False if finished."""
    res = session.execute(
        update(Study)
        .where(Study.id == study_id, Study.state.not_in(TERMINAL))
        .values(state=JobState.cancelled, updated_at=now, message="cancelled; the rows finished so far are kept")
    )
    return bool(res.rowcount)  # type: ignore[attr-defined]
