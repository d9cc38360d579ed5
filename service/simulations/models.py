# SPDX-License-Identifier: BSD-3-Clause
"""Tables: simulation jobs, their metrics (filterable in SQL) and their histories."""

from __future__ import annotations

from typing import Any

from sqlalchemy import JSON, Enum, Float, ForeignKey, Index, Integer, LargeBinary, String
from sqlalchemy.orm import Mapped, mapped_column, relationship

from ..kit.db import Base
from ..kit.jobs import JobColumns, JobState


class Simulation(JobColumns, Base):
    """One accepted scenario: the source of truth for its job state."""

    __tablename__ = "simulations"

    state: Mapped[JobState] = mapped_column(Enum(JobState, name="job_state", native_enum=False, length=16), index=True)
    scenario: Mapped[dict[str, Any]] = mapped_column(JSON)
    request_hash: Mapped[str] = mapped_column(String(64), index=True)
    idempotency_key: Mapped[str | None] = mapped_column(String(200), unique=True)
    metrics: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    worker_pid: Mapped[int | None] = mapped_column(Integer)

    metric_rows: Mapped[list[Metric]] = relationship(cascade="all, delete-orphan", passive_deletes=True)
    history: Mapped[TimeHistory | None] = relationship(cascade="all, delete-orphan", passive_deletes=True)

    __table_args__ = (Index("ix_simulations_created_at_id", "created_at", "id"),)


class Metric(Base):
    """One named scalar of a finished run (``chassis.max_displacement``...), filterable in SQL."""

    __tablename__ = "simulation_metrics"

    simulation_id: Mapped[str] = mapped_column(ForeignKey("simulations.id", ondelete="CASCADE"), primary_key=True)
    name: Mapped[str] = mapped_column(String(200), primary_key=True)
    value: Mapped[float] = mapped_column(Float)

    __table_args__ = (Index("ix_simulation_metrics_name_value", "name", "value"),)


class TimeHistory(Base):
    """The stored channels of a run as one compressed little-endian float64 matrix (channels x samples).

    ``derivation`` holds what the other channels are computed from (element maps, rates, masses), so that a read
    needs neither the scenario nor the solver model.
    """

    __tablename__ = "time_histories"

    simulation_id: Mapped[str] = mapped_column(ForeignKey("simulations.id", ondelete="CASCADE"), primary_key=True)
    n_samples: Mapped[int] = mapped_column(Integer)
    output_interval: Mapped[float] = mapped_column(Float)
    channels: Mapped[list[str]] = mapped_column(JSON)
    codec: Mapped[str] = mapped_column(String(32))
    data: Mapped[bytes] = mapped_column(LargeBinary)
    derivation: Mapped[dict[str, Any] | None] = mapped_column(JSON)
