# SPDX-License-Identifier: BSD-3-Clause
"""Barrier-impact metrics of an event-driven result: contact, dynamic and permanent crush, separation, rebound,
peak deceleration and absorbed energy."""

from __future__ import annotations

import math

import numpy as np

from ..extrema import TIE
from ..laws import LOCKED, OPEN, STATE_NAMES, NonlinearModel
from ..model import BARRIER, GROUND
from ..results import Extremum, HybridResult, ImpactMetrics
from .peaks import result_extrema


def _joined_to_wall(model: NonlinearModel, modes: tuple[int, ...], body: int, through: frozenset[int]) -> bool:
    """Whether a chain of elements in modes ``through`` joins body ``body`` to the barrier."""
    names = model.body_names
    reached, frontier = {names[body]}, [names[body]]
    while frontier:
        node = frontier.pop()
        for j, e in enumerate(model.elements):
            if modes[j] in through and node in (e.front, e.rear):
                other = e.rear if node == e.front else e.front
                if other == BARRIER:
                    return True
                if other != GROUND and other not in reached:
                    reached.add(other)
                    frontier.append(other)
    return False


def _least_displacement(res: HybridResult, i: int) -> Extremum:
    """Exact least displacement of body ``i``, searched in the phases that can hold it.

    Those are the phases whose samples hold the least sampled value, or where the body's velocity changes sign
    or comes within 1 % of its largest magnitude of zero; elsewhere the displacement is monotonic between samples
    and above that value. The search inside them is the full one of :func:`result_extrema`.
    """
    n = len(res.model.bodies)
    sampled = []
    for ph in res.phases:
        assert ph.z_start is not None and ph.z_end is not None and ph.grid_z is not None
        z = np.column_stack([ph.z_start, ph.grid_z, ph.z_end])
        sampled.append((z[i], z[n + i]))
    x_least = min(float(x.min()) for x, _ in sampled)
    v_scale = max(float(np.abs(v).max()) for _, v in sampled)
    x_scale = max(float(np.abs(x).max()) for x, _ in sampled)
    near = [
        ph
        for ph, (x, v) in zip(res.phases, sampled, strict=True)
        if x.min() <= x_least + TIE * x_scale or v.min() <= 0.01 * v_scale and v.max() >= -0.01 * v_scale
    ]
    name = f"{res.body_names[i]}.displacement"
    return result_extrema(res, [name], near)[1][name]


def impact_metrics(res: HybridResult) -> ImpactMetrics | None:
    """The barrier-impact metrics of the reference body, or None without a barrier or contact."""
    model = res.model
    bar = model.barrier_elements
    if not bar or not res.success:
        return None
    n = len(model.bodies)
    ref = model.reference_body
    assert ref is not None
    i = model.body_names.index(ref)
    t_contact, x_c, v_c, t_sep, v_sep, x_sep = None, 0.0, 0.0, None, None, 0.0
    for ph in res.phases:
        assert ph.config is not None and ph.z_start is not None
        if any(ph.config.modes[j] != OPEN for j in bar):
            t_contact, x_c, v_c = ph.start, float(ph.z_start[i]), float(ph.z_start[n + i])
            break
    if t_contact is None:
        return None
    lo = _least_displacement(res, i)
    closed = frozenset(s for s in range(len(STATE_NAMES)) if s != OPEN)
    # separation: the vehicle leaves the wall after its crush (a light front body may bounce off before)
    for ph in res.phases:
        assert ph.config is not None and ph.z_start is not None
        if ph.start >= lo.time and not _joined_to_wall(model, ph.config.modes, i, closed):
            t_sep, v_sep, x_sep = float(ph.start), float(ph.z_start[n + i]), float(ph.z_start[i])
            break
    if t_sep is not None:
        permanent: float | None = x_c - x_sep
    elif _joined_to_wall(model, res.phases[-1].config.modes, i, frozenset({LOCKED})):
        permanent = x_c - float(res.displacement[i, -1])
    else:
        permanent = None
    rebound = v_sep if v_sep is not None else float(res.velocity[i, -1])
    speed = -v_c
    if abs(rebound) <= TIE * abs(speed):
        rebound = 0.0  # at rest to rounding
    return ImpactMetrics(
        reference_body=ref,
        impact_speed=speed,
        time_of_contact=t_contact,
        dynamic_crush=x_c - lo.value,
        time_of_dynamic_crush=lo.time,
        time_of_separation=t_sep,
        rebound_velocity=rebound,
        coefficient_of_restitution=rebound / speed if speed > 0 else math.nan,
        permanent_crush=permanent,
        result=res,
    )
