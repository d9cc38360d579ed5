# SPDX-License-Identifier: BSD-3-Clause
"""A general adaptive integrator with event location: the cross-check of the exact event solver.

Element forces and switching functions are evaluated from the laws directly (not from the
assembled matrices); ``scipy.integrate.solve_ivp`` integrates between events and locates them.
It also serves as the fallback for laws that are not piecewise linear.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from .events.config import Config, initial_config, transition
from .events.phases import settle
from .exosystem import ExoPiece, exo_pieces
from .laws import ELASTIC, LOCKED, OPEN, PLASTIC, STATE_NAMES, UNLOADING, Contact, ElasticPlastic, NonlinearModel
from .linear import grid_size
from .model import Element

Array = NDArray[np.float64]


@dataclass
class AdaptiveResult:
    """Response of :func:`simulate_adaptive` on the output grid, with its impact measures.

    Attributes
    ----------
    t, displacement, velocity, acceleration, deformation, force, state
        As in :class:`HybridResult`.
    events : list of (time, element, from, to)
    dynamic_crush, time_of_dynamic_crush, time_of_separation, rebound_velocity : float or None
        As in :class:`ImpactMetrics` (None without a barrier).
    n_rhs : int
        Right-hand-side evaluations.
    """

    t: Array
    displacement: Array
    velocity: Array
    acceleration: Array
    deformation: Array
    force: Array
    state: NDArray[np.int8]
    events: list[tuple[float, str, str, str]] = field(default_factory=list)
    dynamic_crush: float | None = None
    time_of_dynamic_crush: float | None = None
    time_of_separation: float | None = None
    rebound_velocity: float | None = None
    n_rhs: int = 0
    status: int = 0
    message: str = ""


@dataclass
class _Guard:
    """``alpha d + beta d' + gamma (+ mu * constraint force)`` of one element."""

    laws: _Laws
    Dj: Array
    alpha: float
    beta: float
    gamma: float
    lam_index: int = -1
    mu: float = 0.0

    def __call__(self, t: float, x: Array, v: Array) -> float:
        val = self.alpha * float(self.Dj @ x) + self.beta * float(self.Dj @ v) + self.gamma
        if self.lam_index >= 0:
            val += self.mu * float(self.laws.forces(t, x, v)[0][self.lam_index])
        return val


class _Laws:
    """Forces and switching functions of a configuration, straight from the element laws."""

    def __init__(self, model: NonlinearModel, cfg: Config, loads: Callable[[float], Array]) -> None:
        self.model, self.cfg, self.loads = model, cfg, loads
        self.D = model.D
        self.minv = 1.0 / model.masses
        self.locked = [j for j, md in enumerate(cfg.modes) if md == LOCKED]
        self.body = [model.body_names.index(ld.body) for ld in model.loads]

    def forces(self, t: float, x: Array, v: Array) -> tuple[Array, Array]:
        """Element forces (compression positive) and body accelerations."""
        d, dd = self.D @ x, self.D @ v
        F = np.zeros(len(self.model.elements))
        for j, e in enumerate(self.model.elements):
            md = self.cfg.modes[j]
            if isinstance(e, Element):
                F[j] = e.stiffness * d[j] + e.damping * dd[j]
            elif md in (OPEN, LOCKED):
                F[j] = 0.0
            elif isinstance(e, Contact):
                F[j] = e.stiffness * (d[j] - e.gap) + e.damping * dd[j]
            elif md == UNLOADING:
                dm = self.cfg.dmax[j]
                F[j] = e.backbone(dm) + e.unloading_stiffness * (d[j] - dm) + e.damping * dd[j]
            else:
                F[j] = e.backbone(d[j]) + e.damping * dd[j]
        f = -self.D.T @ F
        if self.model.loads:
            u = self.loads(t)
            for li, b in enumerate(self.body):
                f[b] += u[li]
        if self.locked:
            G = self.D[self.locked]
            S = G @ (self.minv[:, None] * G.T)
            lam = np.linalg.lstsq(S, G @ (self.minv * f), rcond=None)[0]
            f = f - G.T @ lam
            F[self.locked] = lam
        return F, self.minv * f

    def guard_functions(self) -> list[_Guard]:
        """One cheap function per guard, in the order of :meth:`guards`."""
        out: list[_Guard] = []
        for j, e in enumerate(self.model.elements):
            Dj = self.D[j]
            md, clip = self.cfg.modes[j], self.cfg.clip[j]

            def g(alpha: float, beta: float, gamma: float, mu: float = 0.0, Dj: Array = Dj, j: int = j) -> _Guard:
                return _Guard(self, Dj, alpha, beta, gamma, j if mu else -1, mu)

            if isinstance(e, Contact):
                k, c, gap = e.stiffness, e.damping, e.gap
                if md == OPEN and clip:
                    out += [g(k, c, -k * gap), g(-1.0, 0.0, gap)]
                elif md == OPEN:
                    out.append(g(1.0, 0.0, -gap))
                else:
                    out.append(g(-k, -c, k * gap))
            elif isinstance(e, ElasticPlastic):
                dm, ku, c = self.cfg.dmax[j], e.unloading_stiffness, e.damping
                if md in (ELASTIC, PLASTIC):
                    if self.cfg.segs[j] + 1 < len(e.points):
                        out.append(g(1.0, 0.0, -e.points[self.cfg.segs[j] + 1]))
                    out.append(g(0.0, -1.0, 0.0))
                elif md == UNLOADING:
                    fb = e.backbone(dm)
                    out += [g(1.0, 0.0, -dm), g(-ku, -c, -(fb - ku * dm))]
                elif md == LOCKED:
                    out += [g(0.0, 0.0, -e.backbone(dm), 1.0), g(0.0, 0.0, 0.0, -1.0)]
                elif clip:
                    fb = e.backbone(dm)
                    out += [g(ku, c, fb - ku * dm), g(-1.0, 0.0, e.permanent_set(dm))]
                else:
                    out.append(g(1.0, 0.0, -e.permanent_set(dm)))
        return out


def _exo_state(ex: ExoPiece, s: float) -> Array:
    """Closed-form exosystem state: ``[1, s]`` for polynomial terms, ``[sin, cos](w s)`` for sines."""
    w = np.empty(ex.S.shape[0])
    for i0 in range(0, w.size, 2):
        om = ex.S[i0, i0 + 1]
        if om == 0.0:
            w[i0], w[i0 + 1] = 1.0, s
        else:
            w[i0], w[i0 + 1] = math.sin(om * s), math.cos(om * s)
    return w


def simulate_adaptive(model: NonlinearModel, end_time: float, output_interval: float, *,
                      method: str = "DOP853", rtol: float = 1e-12, atol: float | None = 1e-14,
                      max_events: int = 10_000) -> AdaptiveResult:
    """Integrate a piecewise-linear network with ``solve_ivp`` and terminal event functions.

    Parameters
    ----------
    model : NonlinearModel
    end_time, output_interval : float
        Output grid ``0, h, ..., end_time`` [s].
    method, rtol, atol
        Passed to :func:`scipy.integrate.solve_ivp`; ``atol`` is scaled per state by the initial
        speed (velocities) and the speed times ``end_time`` (displacements); None is solve_ivp's
        default (1e-6 on every state).

    Returns
    -------
    AdaptiveResult
    """
    h = float(output_interval)
    ns = grid_size(end_time, h)
    tg = np.arange(ns, dtype=float) * h
    n, m = len(model.bodies), len(model.elements)
    exos = exo_pieces(model.loads, end_time)
    vscale = max(1.0, float(np.max(np.abs(model.v0))))
    atol_vec = np.full(2 * n, 1e-6) if atol is None else np.concatenate(
        [np.full(n, atol * vscale * end_time), np.full(n, atol * vscale)])
    Y = np.full((2 * n, ns), np.nan)
    state = np.zeros((m, ns), dtype=np.int8)
    cfg = initial_config(model)
    cache: dict[tuple[object, ...], object] = {}
    y = np.concatenate([model.x0, model.v0])
    t = 0.0
    events: list[tuple[float, str, str, str]] = []
    n_rhs = 0
    bar = model.barrier_elements
    ref = model.body_names.index(model.reference_body or model.body_names[0])
    t_contact = x_contact = None
    t_sep = v_sep = None
    crush: tuple[float, float] | None = None
    status, message = 0, "adaptive solution"
    phases: list[tuple[float, float, Config, _Laws]] = []
    for xi, ex in enumerate(exos):
        def w_at(tt: float, ex: ExoPiece = ex) -> Array:
            return _exo_state(ex, tt - ex.start)

        def loads(tt: float, ex: ExoPiece = ex) -> Array:
            return np.asarray(ex.G @ _exo_state(ex, tt - ex.start))

        stop = ex.end
        while t < stop - 1e-15 * max(1.0, stop):
            z = np.concatenate([y, w_at(t), [1.0]])
            try:
                new, _ = settle(model, cfg, z, ex, cache)  # type: ignore[arg-type]
            except RuntimeError as exc:
                status, message = -2, str(exc)
                break
            for j in range(m):
                if new.modes[j] != cfg.modes[j]:
                    events.append((t, model.elements[j].name, STATE_NAMES[cfg.modes[j]], STATE_NAMES[new.modes[j]]))
            cfg = new
            if t_contact is None and any(cfg.modes[j] != OPEN for j in bar):
                t_contact, x_contact = t, float(y[ref])
            elif t_contact is not None and t_sep is None and bar and all(cfg.modes[j] == OPEN for j in bar):
                t_sep, v_sep = t, float(y[n + ref])
            laws = _Laws(model, cfg, loads)

            def rhs(tt: float, yy: Array, laws: _Laws = laws) -> Array:
                _, acc = laws.forces(tt, yy[:n], yy[n:])
                return np.concatenate([yy[n:], acc])

            gfns = laws.guard_functions()
            ng = len(gfns)
            # a guard fires once it exceeds a hysteresis of 1e-10 of its scale, so that an event just
            # located does not fire again from the rounding of its own root
            sysm = cache[(cfg.key(), id(ex))]
            eps = 1e-10 * (np.abs(sysm.guards) @ np.abs(z))  # type: ignore[attr-defined]
            fns = []
            for g in range(ng):
                def fn(tt: float, yy: Array, gf: _Guard = gfns[g], e: float = float(eps[g])) -> float:
                    return gf(tt, yy[:n], yy[n:]) - e
                fn.terminal = True  # type: ignore[attr-defined]
                fn.direction = 1.0  # type: ignore[attr-defined]
                fns.append(fn)

            def stationary(tt: float, yy: Array) -> float:
                return float(yy[n + ref])
            stationary.direction = 1.0  # type: ignore[attr-defined]
            sol = solve_ivp(rhs, (t, stop), y, method=method, rtol=rtol, atol=atol_vec,
                            events=[*fns, stationary], dense_output=True)
            n_rhs += sol.nfev
            if sol.status < 0:
                status, message = -1, sol.message
                break
            t_end = float(sol.t[-1])
            if crush is None and t_contact is not None and sol.t_events[-1].size:
                ts = float(sol.t_events[-1][0])
                crush = (ts, float(sol.sol(ts)[ref]))
            sel = (tg >= t) & ((tg < t_end) | ((tg <= t_end) & (xi == len(exos) - 1) & (sol.status == 0)))
            if sel.any():
                Y[:, sel] = sol.sol(tg[sel])
                state[:, sel] = np.array(cfg.modes, dtype=np.int8)[:, None]
            phases.append((t, t_end, cfg, laws))
            y = sol.y[:, -1].copy()
            t = t_end
            if sol.status == 1:
                hits = [g for g in range(ng) if sol.t_events[g].size]
                z = np.concatenate([y, w_at(t), [1.0]])
                before = cfg
                cfg = cfg.copy()
                key = (before.key(), id(ex))
                tags = cache[key].tags  # type: ignore[attr-defined]
                for g in hits:
                    transition(model, cfg, tags[g][0], tags[g][1], z)
                for j in range(m):
                    if cfg.modes[j] != before.modes[j]:
                        events.append((t, model.elements[j].name, STATE_NAMES[before.modes[j]],
                                       STATE_NAMES[cfg.modes[j]]))
                if len(events) > max_events:
                    status, message = -3, "too many events"
                    break
        if status:
            break
    X, V = Y[:n], Y[n:]
    acc = np.full((n, ns), np.nan)
    F = np.full((m, ns), np.nan)
    for t0, t1, c, laws in phases:
        sel = (tg >= t0) & (tg <= t1)
        for k in np.nonzero(sel)[0]:
            if np.array_equal(state[:, k], np.array(c.modes, dtype=np.int8)):
                F[:, k], acc[:, k] = laws.forces(tg[k], X[:, k], V[:, k])  # type: ignore[attr-defined]
    out = AdaptiveResult(t=tg, displacement=X, velocity=V, acceleration=acc, deformation=model.D @ X, force=F,
                         state=state, events=events, n_rhs=n_rhs, status=status, message=message)
    if t_contact is not None and x_contact is not None:
        tc, xc = crush if crush is not None else (float(tg[np.argmin(X[ref])]), float(np.min(X[ref])))
        out.dynamic_crush, out.time_of_dynamic_crush = x_contact - xc, tc
        out.time_of_separation = t_sep
        out.rebound_velocity = v_sep if v_sep is not None else float(V[ref, -1])
    if math.isnan(float(np.sum(X))) and status == 0:
        out.status, out.message = -1, "response is not finite"
    return out
