# SPDX-License-Identifier: BSD-3-Clause
"""Tables: measured pulses and their channels."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import JSON, DateTime, Float, ForeignKey, Index, Integer, LargeBinary, String
from sqlalchemy.orm import Mapped, mapped_column, relationship

from ..kit.db import Base


class Pulse(Base):
    """A measured (or uploaded) crash pulse: test data common to its channels."""

    __tablename__ = "pulses"

    id: Mapped[str] = mapped_column(String(36), primary_key=True)
    name: Mapped[str] = mapped_column(String(200), index=True)
    source: Mapped[str] = mapped_column(String(16))
    impact_speed: Mapped[float] = mapped_column(Float)
    test_mass: Mapped[float | None] = mapped_column(Float)
    meta: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), index=True)

    channels: Mapped[list[PulseChannel]] = relationship(
        cascade="all, delete-orphan", passive_deletes=True, order_by="PulseChannel.position"
    )

    __table_args__ = (Index("ix_pulses_created_at_id", "created_at", "id"),)


class PulseChannel(Base):
    """One channel of a pulse: time and acceleration (m/s^2) as a compressed float64 matrix (2 x samples)."""

    __tablename__ = "pulse_channels"

    pulse_id: Mapped[str] = mapped_column(ForeignKey("pulses.id", ondelete="CASCADE"), primary_key=True)
    name: Mapped[str] = mapped_column(String(100), primary_key=True)
    position: Mapped[int] = mapped_column(Integer)
    description: Mapped[str] = mapped_column(String(500))
    unit: Mapped[str] = mapped_column(String(32))
    n_samples: Mapped[int] = mapped_column(Integer)
    first_time: Mapped[float] = mapped_column(Float)
    sample_interval: Mapped[float | None] = mapped_column(Float)
    codec: Mapped[str] = mapped_column(String(32))
    data: Mapped[bytes] = mapped_column(LargeBinary)
