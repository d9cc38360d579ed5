# SPDX-License-Identifier: BSD-3-Clause
"""Peaks of an event-driven result: exact extrema over its phases, settling times, element energies, permanent
sets."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..extrema import extrema_of, settling_time
from ..laws import ELASTIC, PLASTIC, ElasticPlastic
from ..results import ExtremaPair, HybridResult, Peaks


def result_extrema(res: HybridResult, channels: Sequence[str] | None = None) -> ExtremaPair:
    """Exact maxima and minima of the given channels (default all)."""
    names = res.channel_names
    rows = np.arange(len(names)) if channels is None else np.array([names.index(c) for c in channels])
    phases = res.phases
    return extrema_of(
        tuple(names[i] for i in rows),
        phases,
        [ph.system.C[rows] for ph in phases],
        [ph.grid_z for ph in phases],
        [ph.grid_t for ph in phases],
        [ph.system.rho for ph in phases],
    )


def result_peaks(res: HybridResult) -> Peaks:
    """Exact extrema of every channel, settling times, absorbed, dissipated and plastic energy, permanent sets."""
    if not res.success:
        raise ValueError("no peaks for a failed simulation")
    hi, lo = result_extrema(res)
    en = res.energy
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
        absorbed_energy={e: float(np.max(en.elastic[e] + en.dissipated[e] + en.plastic[e])) for e in res.element_names},
        dissipated_energy={e: float(en.dissipated[e][-1]) for e in res.element_names},
        plastic_energy={e: float(en.plastic[e][-1]) for e in res.element_names},
        permanent_set=pset,
    )
