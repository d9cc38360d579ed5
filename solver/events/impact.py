# SPDX-License-Identifier: BSD-3-Clause
"""Barrier-impact metrics of an event-driven result: contact, dynamic and permanent crush, separation, rebound,
peak deceleration and absorbed energy."""

from __future__ import annotations

import math

from ..extrema import TIE
from ..laws import LOCKED, OPEN, STATE_NAMES, NonlinearModel
from ..model import BARRIER, GROUND
from ..results import HybridResult, ImpactMetrics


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
    pk = res.peaks
    lo = pk.min[f"{ref}.displacement"]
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
    decel = pk.max[f"{ref}.acceleration"]
    total = pk.total_absorbed_energy
    assert total is not None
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
        peak_deceleration=decel.value,
        time_of_peak_deceleration=decel.time,
        absorbed_energy=total.value,
        time_of_absorbed_energy=total.time,
        absorbed_energy_by_element=dict(pk.absorbed_at_total),
    )
