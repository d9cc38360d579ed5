# SPDX-License-Identifier: BSD-3-Clause
"""Pulse queries. Functions only add/flush; the caller's unit of work commits."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import select
from sqlalchemy.orm import Session

from ..kit.pagination import newest_first
from .models import Pulse


def add_pulse(*, session: Session, pulse: Pulse) -> Pulse:
    """Insert a pulse with its channels."""
    session.add(pulse)
    session.flush()
    return pulse


def get_pulse(*, session: Session, pulse_id: str) -> Pulse | None:
    """One pulse by id (channels load on access)."""
    return session.get(Pulse, pulse_id)


def list_pulses(
    *, session: Session, name: str | None = None, cursor: tuple[datetime, str] | None = None, limit: int = 20
) -> list[Pulse]:
    """Newest first, keyset-paginated after ``cursor`` (created_at, id)."""
    q = select(Pulse)
    if name is not None:
        q = q.where(Pulse.name == name)
    return list(session.scalars(newest_first(q, Pulse, cursor, limit)))


def delete_pulse(*, session: Session, pulse: Pulse) -> None:
    """Remove a pulse and its channels."""
    session.delete(pulse)
    session.flush()
