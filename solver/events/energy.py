# SPDX-License-Identifier: BSD-3-Clause
"""Energy bookkeeping of the event solver: recoverable energy at the samples, damper and plastic work and external
work as exact integrals over each phase (Gauss-Legendre on the exact Taylor series of every search step)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..laws import ELASTIC, LOCKED, OPEN, PLASTIC, Contact, ElasticPlastic, NonlinearModel
from ..model import Element
from ..results import EnergyHistory, HybridResult
from .config import Config
from .phases import Phase
from .system import System

Array = NDArray[np.float64]
_GL_X, _GL_W = np.polynomial.legendre.leggauss(12)


def _elastic_energy(model: NonlinearModel, cfg: Config, sys: System, Z: Array) -> Array:
    """Recoverable energy of every element at states ``Z`` (Na, k), shape (m, k)."""
    n = len(model.bodies)
    out = np.zeros((len(model.elements), Z.shape[1]))
    for j, e in enumerate(model.elements):
        md = cfg.modes[j]
        if md == OPEN or md == LOCKED:
            continue
        if isinstance(e, Element):
            out[j] = 0.5 * e.stiffness * (model.D[j] @ Z[:n]) ** 2
        elif isinstance(e, Contact):
            out[j] = 0.5 * e.stiffness * (model.D[j] @ Z[:n] - e.gap) ** 2
        elif not e.rigid_unloading:
            out[j] = 0.5 * (sys.spring[j] @ Z) ** 2 / e.unloading_stiffness
    return out


def _integrands(model: NonlinearModel, cfg: Config, sys: System) -> tuple[Array, Array, Array]:
    """Rows ``alpha``, ``beta`` and factors ``gamma`` of the powers ``(alpha . z)(beta . z) gamma`` of a phase:
    every damper, every element's plastic power, every load."""
    n = len(model.bodies)
    Na = sys.A.shape[0]
    body = {b: i for i, b in enumerate(model.body_names)}
    alpha, beta, gamma = [], [], []
    for j, e in enumerate(model.elements):
        dv = np.zeros(Na)
        dv[n : 2 * n] = model.D[j]
        md = cfg.modes[j]
        closed = md not in (OPEN, LOCKED)
        alpha.append(dv)
        beta.append(dv)
        gamma.append(e.damping if closed else 0.0)
    for j, e in enumerate(model.elements):
        dv = np.zeros(Na)
        dv[n : 2 * n] = model.D[j]
        factor = 0.0
        if isinstance(e, ElasticPlastic) and cfg.modes[j] in (ELASTIC, PLASTIC):
            factor = 1.0 - e.slopes[cfg.segs[j]] / e.unloading_stiffness
        alpha.append(sys.spring[j])
        beta.append(dv)
        gamma.append(factor)
    for li, ld in enumerate(model.loads):
        ev = np.zeros(Na)
        ev[n + body[ld.body]] = 1.0
        alpha.append(ev)
        beta.append(sys.loads[li])
        gamma.append(1.0)
    return np.array(alpha), np.array(beta), np.array(gamma)


def search_points(ph: Phase) -> tuple[Array, Array]:
    """The search points of a phase (start, grid, end) and the states there (Na, K)."""
    ts = np.concatenate([[ph.start], ph.grid_t, [ph.end]])
    return ts, np.column_stack([ph.z_start[:, None], ph.grid_z, ph.z_end[:, None]])


def _step_integrals(ph: Phase, Al: Array, Be: Array, Ga: Array) -> tuple[Array, Array]:
    """The search points of a phase (start, grid, end) and the integral of every power over each step."""
    sys = ph.system
    ts, Zs = search_points(ph)
    widths = np.diff(ts)
    per = np.zeros((len(Ga), widths.size))
    p = sys.series(float(widths.max(initial=0.0)))
    for w in np.unique(widths):
        if w <= 0:
            continue
        sel = np.nonzero(widths == w)[0]
        taus = 0.5 * w * (1 + _GL_X)
        coef = (taus[:, None] / sys.ak_width) ** np.arange(p + 1.0)[None, :]
        Phi = np.tensordot(coef, sys.ak[: p + 1], axes=(1, 0))  # (g, Na, Na)
        Zg = Phi @ Zs[:, sel]  # (g, Na, k)
        vals = (Al @ Zg) * (Be @ Zg) * Ga[None, :, None]  # (g, nq, k)
        per[:, sel] = 0.5 * w * np.tensordot(_GL_W, vals, axes=(0, 0))
    return ts, per


def energy_history(res: HybridResult) -> EnergyHistory:
    """Energy terms on the grid: kinetic and recoverable at the samples, damper, plastic and load work integrated."""
    model = res.model
    n, m, nl = len(model.bodies), len(model.elements), len(model.loads)
    ns = res.t.size
    kinetic = 0.5 * model.masses @ res.velocity**2
    elastic = np.zeros((m, ns))
    cum = np.zeros((2 * m + nl, ns))  # damper, plastic, load power integrals
    carry = np.zeros(2 * m + nl)
    prev_end: Array | None = None
    initial = None
    for ph in res.phases:
        cfg, sys = ph.config, ph.system
        e_start = _elastic_energy(model, cfg, sys, ph.z_start[:, None])[:, 0]
        if initial is None:
            initial = float(0.5 * model.masses @ ph.z_start[n : 2 * n] ** 2 + e_start.sum())
        if prev_end is not None:
            carry[:m] += prev_end - e_start  # stored energy lost at a switch goes to the element's damper
        Al, Be, Ga = _integrands(model, cfg, sys)
        ts, per = _step_integrals(ph, Al, Be, Ga)
        csum = carry[:, None] + np.concatenate([np.zeros((len(Ga), 1)), np.cumsum(per, axis=1)], axis=1)
        # every element's absorbed energy and the external work at the search points, for the exact peaks
        stored = _elastic_energy(model, cfg, sys, search_points(ph)[1])
        ph.energy_points = np.vstack([stored + csum[:m] + csum[m : 2 * m], csum[2 * m :].sum(axis=0, keepdims=True)])
        if ph.count:
            assert ph.block is not None
            # output samples sit on search points (or at the start / the final end)
            out_times = res.t[ph.first : ph.first + ph.count]
            idx = np.searchsorted(ts, out_times - 1e-12 * np.maximum(1.0, out_times))
            idx = np.clip(idx, 0, ts.size - 1)
            cum[:, ph.first : ph.first + ph.count] = csum[:, idx]
            elastic[:, ph.first : ph.first + ph.count] = _elastic_energy(model, cfg, sys, ph.block.T)
        carry = csum[:, -1]
        prev_end = _elastic_energy(model, cfg, sys, ph.z_end[:, None])[:, 0]
    names = model.element_names
    return EnergyHistory(
        kinetic=kinetic,
        elastic={e: elastic[j] for j, e in enumerate(names)},
        dissipated={e: cum[j] for j, e in enumerate(names)},
        external_work=cum[2 * m :].sum(axis=0) if nl else np.zeros(ns),
        initial=float(initial or 0.0),
        plastic={e: cum[m + j] for j, e in enumerate(names)},
    )
