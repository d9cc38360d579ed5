# SPDX-License-Identifier: BSD-3-Clause
"""Table: calibration jobs."""

from __future__ import annotations

from typing import Any

from sqlalchemy import JSON, Enum, Index, Integer, String
from sqlalchemy.orm import Mapped, mapped_column

from ..kit.db import Base
from ..kit.jobs import JobColumns, JobState


class Calibration(JobColumns, Base):
    """A model-fitting job against a stored pulse: the source of truth for its state and progress."""

    __tablename__ = "calibrations"

    state: Mapped[JobState] = mapped_column(
        Enum(JobState, name="calibration_state", native_enum=False, length=16), index=True
    )
    request: Mapped[dict[str, Any]] = mapped_column(JSON)
    pulse_id: Mapped[str] = mapped_column(String(36), index=True)
    progress: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    result: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    worker_pid: Mapped[int | None] = mapped_column(Integer)

    __table_args__ = (Index("ix_calibrations_created_at_id", "created_at", "id"),)
