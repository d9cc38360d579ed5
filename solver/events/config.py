# SPDX-License-Identifier: BSD-3-Clause
"""Element modes of the event solver: configurations, their switching transitions, the modes at t = 0."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..laws import ELASTIC, LOCKED, OPEN, PLASTIC, UNLOADING, Contact, ElasticPlastic, NonlinearModel

Array = NDArray[np.float64]


@dataclass
class Config:
    """Element modes, loading segments and largest deformations."""

    modes: list[int]
    segs: list[int]
    dmax: list[float]
    clip: list[int]  # 1 while an open element is still compressed (its force clipped at zero)

    def copy(self) -> Config:
        """An independent copy."""
        return Config(list(self.modes), list(self.segs), list(self.dmax), list(self.clip))

    def key(self) -> tuple[object, ...]:
        """Hashable identity of the configuration."""
        return (tuple(self.modes), tuple(self.segs), tuple(self.dmax), tuple(self.clip))


def _loading(e: ElasticPlastic, dmax: float) -> tuple[int, int]:
    """Loading mode and backbone segment at largest deformation ``dmax``."""
    seg = e.segment(dmax)
    return (ELASTIC if seg == 0 and e.forces[0] == 0.0 else PLASTIC), seg


def transition(model: NonlinearModel, cfg: Config, j: int, tag: str, z: Array) -> None:
    """Apply one switching event of element ``j`` at augmented state ``z`` (in place)."""
    e = model.elements[j]
    n = len(model.bodies)
    delta = float(model.D[j] @ z[:n])
    if tag == "open":
        cfg.modes[j] = OPEN
        cfg.clip[j] = 0 if isinstance(e, ElasticPlastic) and e.rigid_unloading else 1
    elif tag == "separate":
        cfg.clip[j] = 0
    elif tag == "engage":
        cfg.clip[j] = 0
        cfg.modes[j] = ELASTIC if isinstance(e, Contact) else UNLOADING
    elif isinstance(e, Contact):
        cfg.modes[j] = ELASTIC
    else:
        assert isinstance(e, ElasticPlastic)
        if tag == "next":
            cfg.segs[j] += 1
            cfg.modes[j] = PLASTIC
        elif tag == "unload":
            cfg.dmax[j] = max(cfg.dmax[j], delta)
            cfg.modes[j] = LOCKED if e.rigid_unloading else UNLOADING
        elif tag in ("reload", "yield"):
            cfg.dmax[j] = max(cfg.dmax[j], delta)
            cfg.modes[j], cfg.segs[j] = _loading(e, cfg.dmax[j])
        elif tag == "close":
            if e.permanent_set(cfg.dmax[j]) < cfg.dmax[j]:
                cfg.modes[j] = UNLOADING
            else:
                cfg.modes[j], cfg.segs[j] = _loading(e, max(cfg.dmax[j], delta))


def initial_config(model: NonlinearModel) -> Config:
    """Modes at t = 0 from the initial deformations and rates (refined by :func:`settle`)."""
    d0, r0 = model.D @ model.x0, model.D @ model.v0
    m = len(model.elements)
    cfg = Config([ELASTIC] * m, [0] * m, [0.0] * m, [0] * m)
    for j, e in enumerate(model.elements):
        if isinstance(e, Contact):
            closed = d0[j] > e.gap or (d0[j] == e.gap and r0[j] > 0)
            cfg.modes[j] = ELASTIC if closed else OPEN
        elif isinstance(e, ElasticPlastic):
            if d0[j] > 0:
                cfg.dmax[j] = float(d0[j])
                cfg.modes[j], cfg.segs[j] = _loading(e, cfg.dmax[j])
            elif d0[j] < 0 or r0[j] < 0:
                cfg.modes[j] = OPEN
            elif r0[j] == 0 and e.forces[0] > 0:
                cfg.modes[j] = LOCKED
            else:
                cfg.modes[j], cfg.segs[j] = _loading(e, 0.0)
    return cfg
