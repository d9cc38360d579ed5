# SPDX-License-Identifier: BSD-3-Clause
"""Tables: design-study jobs and their rows, stored chunk by chunk."""

from __future__ import annotations

from typing import Any

from sqlalchemy import JSON, Enum, ForeignKey, Index, Integer, LargeBinary, String
from sqlalchemy.orm import Mapped, mapped_column, relationship

from ..kit.db import Base
from ..kit.jobs import JobColumns, JobState


class Study(JobColumns, Base):
    """A design study: the source of truth for its state; a cancelled study keeps the rows it finished."""

    __tablename__ = "studies"

    kind: Mapped[str] = mapped_column(String(16))
    state: Mapped[JobState] = mapped_column(
        Enum(JobState, name="study_state", native_enum=False, length=16), index=True
    )
    request: Mapped[dict[str, Any]] = mapped_column(JSON)
    columns: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    rows_total: Mapped[int] = mapped_column(Integer, default=0)
    rows_done: Mapped[int] = mapped_column(Integer, default=0)
    rows_failed: Mapped[int] = mapped_column(Integer, default=0)
    summary: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    result: Mapped[dict[str, Any] | None] = mapped_column(JSON)

    chunks: Mapped[list[StudyChunk]] = relationship(
        cascade="all, delete-orphan", passive_deletes=True, order_by="StudyChunk.position"
    )

    __table_args__ = (Index("ix_studies_created_at_id", "created_at", "id"),)


class StudyChunk(Base):
    """Consecutive rows of a study (parameters, metrics, ok flag) as one compressed float64 matrix."""

    __tablename__ = "study_chunks"

    study_id: Mapped[str] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"), primary_key=True)
    position: Mapped[int] = mapped_column(Integer, primary_key=True)
    first_row: Mapped[int] = mapped_column(Integer)
    n_rows: Mapped[int] = mapped_column(Integer)
    codec: Mapped[str] = mapped_column(String(32))
    data: Mapped[bytes] = mapped_column(LargeBinary)
