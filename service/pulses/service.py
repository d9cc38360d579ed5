# SPDX-License-Identifier: BSD-3-Clause
"""Pulse use cases: store a parsed upload, fetch, select and average channels, the API representation."""

from __future__ import annotations

import uuid
from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from ..kit.codec import CODEC, pack, unpack
from ..kit.db import as_utc, utcnow
from ..kit.problems import InvalidScenario, NotFound
from . import repository as repo
from .models import Pulse, PulseChannel
from .parsing import ParsedPulse, error, invalid


def store(*, session: Session, parsed: ParsedPulse) -> Pulse:
    """Insert the pulse and every channel in the caller's transaction."""
    pulse = Pulse(
        id=str(uuid.uuid4()),
        name=parsed.name,
        source=parsed.source,
        impact_speed=parsed.impact_speed,
        test_mass=parsed.test_mass,
        meta=parsed.meta,
        created_at=utcnow(),
    )
    for pos, ch in enumerate(parsed.channels):
        steps = np.diff(ch.time)
        uniform = bool(np.allclose(steps, steps.mean(), rtol=1e-6, atol=0))
        _, data = pack({"time": ch.time, "acceleration": ch.acceleration})
        pulse.channels.append(
            PulseChannel(
                name=ch.name,
                position=pos,
                description=ch.description[:500],
                unit=ch.unit,
                n_samples=int(ch.time.size),
                first_time=float(ch.time[0]),
                sample_interval=float(steps.mean()) if uniform else None,
                codec=CODEC,
                data=data,
            )
        )
    return repo.add_pulse(session=session, pulse=pulse)


def get(*, session: Session, pulse_id: str) -> Pulse:
    pulse = repo.get_pulse(session=session, pulse_id=pulse_id)
    if pulse is None:
        raise NotFound(f"no pulse {pulse_id}")
    return pulse


def samples(ch: PulseChannel) -> tuple[np.ndarray, np.ndarray]:
    """Time [s] and acceleration [m/s^2] of a stored channel."""
    data = unpack(ch.data, 2, ch.n_samples)
    return data[0], data[1]


def to_resource(p: Pulse) -> dict[str, Any]:
    """The API representation of a pulse."""
    chans = []
    for ch in p.channels:
        last = (
            ch.first_time + (ch.n_samples - 1) * ch.sample_interval if ch.sample_interval else float(samples(ch)[0][-1])
        )
        chans.append(
            {
                "name": ch.name,
                "description": ch.description,
                "unit": ch.unit,
                "n_samples": ch.n_samples,
                "first_time": ch.first_time,
                "last_time": last,
                "sample_interval": ch.sample_interval,
            }
        )
    return {
        "id": p.id,
        "name": p.name,
        "source": p.source,
        "impact_speed": p.impact_speed,
        "test_mass": p.test_mass,
        "created_at": as_utc(p.created_at),
        "meta": p.meta,
        "channels": chans,
        "links": {
            "self": f"/v1/pulses/{p.id}",
            "data": f"/v1/pulses/{p.id}/data",
            "metrics": f"/v1/pulses/{p.id}/metrics",
        },
    }


def select_channels(
    p: Pulse, wanted: list[str] | None, *, source: str = "query", pointer: str = "/channels"
) -> list[PulseChannel]:
    """The named channels of a pulse (all when none are named), or a 422 naming the unknown one."""
    if not wanted:
        return list(p.channels)
    by_name = {c.name: c for c in p.channels}
    unknown = [w for w in wanted if w not in by_name]
    if unknown:
        raise InvalidScenario(
            f"unknown channel(s): {', '.join(unknown)}",
            errors=[
                error(
                    pointer,
                    pointer.strip("/").replace("/", "."),
                    f"no channel {u!r}; the pulse has {sorted(by_name)}",
                    "unknown_channel",
                    source,
                )
                for u in unknown
            ],
        )
    return [by_name[w] for w in wanted]


def mean_of(
    chans: list[PulseChannel], *, source: str = "query", pointer: str = "/channels"
) -> tuple[np.ndarray, np.ndarray]:
    """The sample-by-sample mean of channels recorded on one time grid."""
    series = [samples(c) for c in chans]
    t = series[0][0]
    for c, (tc, _) in zip(chans[1:], series[1:], strict=True):
        if tc.size != t.size or not np.allclose(tc, t, rtol=0, atol=1e-9):
            raise invalid(
                f"channel {c.name} is not on the same time grid as {chans[0].name}; their mean is undefined",
                pointer,
                pointer.strip("/"),
                "different_grids",
                source,
            )
    return t, np.mean([a for _, a in series], axis=0)
