# SPDX-License-Identifier: BSD-3-Clause
"""Peaks of an event-driven result: exact extrema over its phases, settling times, element energies, permanent
sets."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .. import absorbed
from ..extrema import TIE, extrema_of, settling_time
from ..laws import ELASTIC, PLASTIC, ElasticPlastic
from ..results import ExtremaPair, Extremum, HybridResult, Peaks
from .energy import search_points


def result_extrema(
    res: HybridResult, channels: Sequence[str] | None = None, phases: Sequence[Any] | None = None
) -> ExtremaPair:
    """Exact maxima and minima of the given channels (default all) over the given phases (default all); a
    no-tension element's force is clipped at zero, its least force the first time it reaches zero (to
    :data:`~solver.extrema.TIE` of its scale)."""
    names = res.channel_names
    rows = np.arange(len(names)) if channels is None else np.array([names.index(c) for c in channels])
    phases = res.phases if phases is None else phases
    hi, lo = extrema_of(
        tuple(names[i] for i in rows),
        phases,
        [ph.system.C[rows] for ph in phases],
        [ph.grid_z for ph in phases],
        [ph.grid_t for ph in phases],
        [ph.system.rho for ph in phases],
    )
    for j in res.model.no_tension:
        name = f"{res.element_names[j]}.force"
        if name not in lo:
            continue
        tie = TIE * max(abs(hi[name].value), abs(lo[name].value))
        if lo[name].value > tie:
            continue
        when = lo[name].time
        for ph in phases:
            assert ph.z_start is not None
            if ph.start < when and float(ph.system.force[j] @ ph.z_start) <= tie:
                when = ph.start
                break
        lo[name] = Extremum(0.0, when)
        hi[name] = Extremum(max(hi[name].value, 0.0), hi[name].time if hi[name].value > 0 else 0.0)
    return hi, lo


def _energy_spans(res: HybridResult) -> list[absorbed.Span]:
    """Every element's absorbed energy and the external work over each phase, with their powers: an element's
    force times its deformation rate, a load times its body's velocity."""
    model = res.model
    n, m, nl = len(model.bodies), len(model.elements), len(model.loads)
    body = [model.body_names.index(ld.body) for ld in model.loads]
    # quantities: each element's work, the loads' work, the elements' total
    owner = np.concatenate([np.arange(m), np.full(nl, m), np.full(m, m + 1)])
    res.energy  # noqa: B018  (fills every phase's energy_points)
    spans = []
    for ph in res.phases:
        sys = ph.system
        Na = sys.A.shape[0]
        rate = np.zeros((m, Na))
        rate[:, n : 2 * n] = model.D
        velocity = np.zeros((nl, Na))
        velocity[np.arange(nl), n + np.array(body, dtype=int)] = 1.0
        power = absorbed.Power(
            np.vstack([sys.force, sys.loads, sys.force]), np.vstack([rate, velocity, rate]), owner, m + 2
        )
        ts, S = search_points(ph)
        assert ph.energy_points is not None
        E = np.vstack([ph.energy_points, ph.energy_points[:m].sum(axis=0)])
        spans.append(absorbed.Span(sys.A, ts, S, E, power, sys.rho))
    return spans


def result_peaks(res: HybridResult) -> Peaks:
    """Exact extrema of every channel, settling times, absorbed, dissipated and plastic energy, permanent sets."""
    if not res.success:
        raise ValueError("no peaks for a failed simulation")
    hi, lo = result_extrema(res)
    en = res.energy
    spans = _energy_spans(res)
    top, when = absorbed.largest(spans)
    m = len(res.element_names)
    split = absorbed.values_at(spans, float(when[m + 1]))[:m]
    last = res.phases[-1].config
    pset: dict[str, float] = {}
    for j, e in enumerate(res.model.elements):
        if isinstance(e, ElasticPlastic):
            # while loading, the largest deformation is the current one
            dm = (
                max(last.dmax[j], float(res.deformation[j, -1]))
                if last.modes[j] in (ELASTIC, PLASTIC)
                else last.dmax[j]
            )
            pset[e.name] = e.permanent_set(dm)
    return Peaks(
        max=hi,
        min=lo,
        settling_time={b: settling_time(res.t, res.displacement[i]) for i, b in enumerate(res.body_names)},
        absorbed_energy={e: float(top[j]) for j, e in enumerate(res.element_names)},
        dissipated_energy={e: float(en.dissipated[e][-1]) for e in res.element_names},
        plastic_energy={e: float(en.plastic[e][-1]) for e in res.element_names},
        permanent_set=pset,
        max_external_work=Extremum(float(top[m]), float(when[m])),
        total_absorbed_energy=Extremum(float(top[m + 1]), float(when[m + 1])),
        absorbed_at_total={e: float(split[j]) for j, e in enumerate(res.element_names)},
    )
