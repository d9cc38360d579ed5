# SPDX-License-Identifier: BSD-3-Clause
"""Barrier-impact metrics of an event-driven result: contact, dynamic crush, separation and rebound."""

from __future__ import annotations

import math

import numpy as np

from ..laws import OPEN
from ..results import Extremum, HybridResult, ImpactMetrics


def _minimum(res: HybridResult, i: int) -> Extremum:
    """Exact minimum of body ``i``'s displacement: at a velocity zero crossing upward, or an end of the run."""
    n = len(res.model.bodies)
    best = Extremum(float(res.displacement[i, 0]), 0.0)
    if float(res.displacement[i, -1]) < best.value:
        best = Extremum(float(res.displacement[i, -1]), float(res.t[-1]))
    for ph in res.phases:
        sys = ph.system
        assert ph.z_start is not None and ph.z_end is not None and ph.grid_z is not None and sys is not None
        assert ph.grid_t is not None
        ts = np.concatenate([[ph.start], ph.grid_t, [ph.end]])
        v = np.concatenate([[ph.z_start[n + i]], ph.grid_z[n + i], [ph.z_end[n + i]]])
        for k in np.nonzero((v[:-1] < 0) & (v[1:] >= 0) & (np.diff(ts) > 0))[0]:
            z0 = ph.z_start if k == 0 else ph.grid_z[:, k - 1]
            lo, hi = 0.0, float(ts[k + 1] - ts[k])
            tau = hi * v[k] / (v[k] - v[k + 1])
            for _ in range(60):
                z = sys.state(z0, tau)
                f, df = z[n + i], float(sys.A[n + i] @ z)
                lo, hi = (tau, hi) if f < 0 else (lo, tau)
                new = tau - f / df if df != 0 else 0.5 * (lo + hi)
                if not lo <= new <= hi:
                    new = 0.5 * (lo + hi)
                done = abs(new - tau) <= 1e-15 * max(hi, 1e-300)
                tau = new
                if done:
                    break
            x = float(sys.state(z0, tau)[i])
            if x < best.value:
                best = Extremum(x, float(ts[k] + tau))
    return best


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
    t_contact, x_c, v_c, t_sep, v_sep = None, 0.0, 0.0, None, None
    for ph in res.phases:
        assert ph.config is not None and ph.z_start is not None
        if any(ph.config.modes[j] != OPEN for j in bar):
            t_contact, x_c, v_c = ph.start, float(ph.z_start[i]), float(ph.z_start[n + i])
            break
    if t_contact is None:
        return None
    if "peaks" in res.__dict__:
        lo = res.peaks.min[f"{ref}.displacement"]
    else:
        lo = _minimum(res, i)
    # separation: the vehicle leaves the wall after its crush (a light front body may bounce off before)
    for ph in res.phases:
        assert ph.config is not None and ph.z_start is not None
        if ph.start >= lo.time and all(ph.config.modes[j] == OPEN for j in bar):
            t_sep, v_sep = float(ph.start), float(ph.z_start[n + i])
            break
    rebound = v_sep if v_sep is not None else float(res.velocity[i, -1])
    speed = -v_c
    return ImpactMetrics(
        reference_body=ref,
        impact_speed=speed,
        time_of_contact=t_contact,
        dynamic_crush=x_c - lo.value,
        time_of_dynamic_crush=lo.time,
        time_of_separation=t_sep,
        rebound_velocity=rebound,
        coefficient_of_restitution=rebound / speed if speed > 0 else math.nan,
    )
