# SPDX-License-Identifier: BSD-3-Clause
"""The independent cross-check of the event solver: ``solve_ivp`` with one terminal event per switching condition.

Element forces, switching conditions, the transitions between modes and the settling of the modes at an instant
are written out here, element by element, from the element laws (docs/model.md, "Element laws"; the docstrings of
:class:`~solver.ElasticPlastic` and :class:`~solver.Contact`); nothing of the event solver's state machine or of
its assembled systems is shared. Loads come from the pulses' closed-form segments. It also serves as the fallback
for laws that are not piecewise linear.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from .laws import (
    ELASTIC,
    LOCKED,
    OPEN,
    PLASTIC,
    STATE_NAMES,
    UNLOADING,
    AnyElement,
    Contact,
    ElasticPlastic,
    Event,
    NonlinearModel,
    event_kind,
)
from .linear import grid_size
from .model import BARRIER, Element
from .pulses import Segment

Array = NDArray[np.float64]

HYSTERESIS = 1e-10  # an event fires once its guard exceeds this times the guard's scale at the phase start
SIGN_TOL = 1e-12  # a guard's derivative decides its sign where it exceeds this times its scale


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
    events: list[Event] = field(default_factory=list)
    dynamic_crush: float | None = None
    time_of_dynamic_crush: float | None = None
    time_of_separation: float | None = None
    rebound_velocity: float | None = None
    n_rhs: int = 0
    status: int = 0
    message: str = ""


# ------------------------------------------------------------------------------------------- one element


@dataclass
class _Mode:
    """What an element's law remembers: its mode, backbone segment and largest deformation, and whether it is
    open while still compressed (its force clipped at zero by its damper)."""

    mode: int = ELASTIC
    seg: int = 0
    dmax: float = 0.0
    clip: bool = False


#: A switching condition ``alpha d + beta d' + gamma + mu lambda > 0`` of one element (``lambda`` its force
#: while locked) and the transition it triggers.
Guard = tuple[str, float, float, float, float]


def _loading(e: ElasticPlastic, dmax: float) -> _Mode:
    """On the backbone at deformation ``dmax``: elastic on a first segment from zero force, else plastic."""
    seg = e.segment(dmax)
    return _Mode(ELASTIC if seg == 0 and e.forces[0] == 0.0 else PLASTIC, seg, dmax)


def _initial(e: AnyElement, d: float, rate: float) -> _Mode:
    """The mode at t = 0 from the deformation and its rate (the settling at t = 0 refines it)."""
    if isinstance(e, Contact):
        return _Mode(ELASTIC if d > e.gap or (d == e.gap and rate > 0) else OPEN)
    if isinstance(e, ElasticPlastic):
        if d > 0:
            return _loading(e, d)
        if d < 0 or rate < 0:
            return _Mode(OPEN)
        if rate == 0 and e.forces[0] > 0:
            return _Mode(LOCKED)  # a rigid-plastic element at rest holds any force below its onset
        return _loading(e, 0.0)
    return _Mode()


def _branch(e: AnyElement, st: _Mode) -> tuple[float, float, float]:
    """The force ``offset + rate d + damping d'`` of the law's current branch (zero while open or locked)."""
    if isinstance(e, Element):
        return 0.0, e.stiffness, e.damping
    if st.mode in (OPEN, LOCKED):
        return 0.0, 0.0, 0.0
    if isinstance(e, Contact):
        return -e.stiffness * e.gap, e.stiffness, e.damping
    if st.mode == UNLOADING:
        ku = e.unloading_stiffness
        return e.backbone(st.dmax) - ku * st.dmax, ku, e.damping
    return e.forces[st.seg] - e.slopes[st.seg] * e.points[st.seg], e.slopes[st.seg], e.damping


def _force(e: AnyElement, st: _Mode, d: float, rate: float) -> float:
    """The law's force at deformation ``d`` and rate ``rate`` in its current mode (a locked one's is a constraint)."""
    if isinstance(e, Element):
        return e.stiffness * d + e.damping * rate
    if st.mode in (OPEN, LOCKED):
        return 0.0
    if isinstance(e, Contact):
        return e.stiffness * (d - e.gap) + e.damping * rate
    if st.mode == UNLOADING:
        return e.backbone(st.dmax) + e.unloading_stiffness * (d - st.dmax) + e.damping * rate
    return e.backbone(d) + e.damping * rate


def _contact_guards(e: Contact, st: _Mode) -> list[Guard]:
    """A contact closes when ``d`` reaches its gap and opens when its force falls to zero; opened by its damper
    while still compressed, it re-engages when spring and damper push again, or separates below the gap."""
    k, c, gap = e.stiffness, e.damping, e.gap
    if st.mode == OPEN and st.clip:
        return [("engage", k, c, -k * gap, 0.0), ("separate", -1.0, 0.0, gap, 0.0)]
    if st.mode == OPEN:
        return [("close", 1.0, 0.0, -gap, 0.0)]
    return [("open", -k, -c, k * gap, 0.0)]


def _crush_guards(e: ElasticPlastic, st: _Mode) -> list[Guard]:
    """The switching conditions of an elastic-plastic element in its current mode (docs/model.md)."""
    dm, ku, c = st.dmax, e.unloading_stiffness, e.damping
    if st.mode in (ELASTIC, PLASTIC):  # loading: the next backbone breakpoint, or the rate turning negative
        nxt = [("next", 1.0, 0.0, -e.points[st.seg + 1], 0.0)] if st.seg + 1 < len(e.points) else []
        return [*nxt, ("unload", 0.0, -1.0, 0.0, 0.0)]
    fb = e.backbone(dm)
    if st.mode == UNLOADING:  # back on the backbone at dmax, or the force falling to zero
        return [("reload", 1.0, 0.0, -dm, 0.0), ("open", -ku, -c, -(fb - ku * dm), 0.0)]
    if st.mode == LOCKED:  # the constraint force above the backbone's, or below zero
        return [("yield", 0.0, 0.0, -fb, 1.0), ("open", 0.0, 0.0, 0.0, -1.0)]
    if st.clip:
        return [("engage", ku, c, fb - ku * dm, 0.0), ("separate", -1.0, 0.0, e.permanent_set(dm), 0.0)]
    return [("close", 1.0, 0.0, -e.permanent_set(dm), 0.0)]


def _guards(e: AnyElement, st: _Mode) -> list[Guard]:
    """Every switching condition of element ``e`` in mode ``st``."""
    if isinstance(e, Contact):
        return _contact_guards(e, st)
    if isinstance(e, ElasticPlastic):
        return _crush_guards(e, st)
    return []


def _transition(e: AnyElement, st: _Mode, tag: str, d: float) -> _Mode:
    """The mode after switching condition ``tag`` fires at deformation ``d``."""
    if tag == "open":  # a rigid element has no spring to relax through its damper
        return replace(st, mode=OPEN, clip=not (isinstance(e, ElasticPlastic) and e.rigid_unloading))
    if tag == "separate":
        return replace(st, clip=False)
    if tag == "engage":
        return replace(st, clip=False, mode=ELASTIC if isinstance(e, Contact) else UNLOADING)
    if isinstance(e, Contact):  # closes
        return replace(st, mode=ELASTIC)
    assert isinstance(e, ElasticPlastic)
    if tag == "next":
        return replace(st, seg=st.seg + 1, mode=PLASTIC)
    if tag == "unload":
        return replace(st, dmax=max(st.dmax, d), mode=LOCKED if e.rigid_unloading else UNLOADING)
    if tag in ("reload", "yield"):
        return _loading(e, max(st.dmax, d))
    # closes at its permanent set: onto the unloading line, or onto the backbone if it has none
    if e.permanent_set(st.dmax) < st.dmax:
        return replace(st, mode=UNLOADING)
    return _loading(e, max(st.dmax, d))


# ------------------------------------------------------------------------------------------ the network


class _Laws:
    """Forces, accelerations and switching conditions of the network in one configuration on one pulse piece."""

    def __init__(self, model: NonlinearModel, cfg: list[_Mode], loads: list[tuple[int, Segment | None]]) -> None:
        self.model, self.cfg, self.loads = model, cfg, loads
        self.D = model.D
        self.absD = np.abs(model.D)
        self.minv = 1.0 / model.masses
        self.locked = [j for j, st in enumerate(cfg) if st.mode == LOCKED]
        self.branches = np.array(
            [_branch(e, st) for e, st in zip(model.elements, cfg, strict=True)], dtype=float
        ).reshape(len(cfg), 3)
        self.lam_map = None
        if self.locked:
            # locked elements hold their deformation: the constraint forces of the projected equations of motion
            G = self.D[self.locked]
            self.lam_map = np.linalg.pinv(G @ (self.minv[:, None] * G.T)) @ (G * self.minv[None, :])
        self.guards = [(j, g) for j, e in enumerate(model.elements) for g in _guards(e, cfg[j])]

    def load(self, t: float, order: int = 0) -> Array:
        """The loads' ``order``-th derivatives at time ``t``."""
        return np.array([0.0 if seg is None else float(seg.evaluate(t, order)) for _, seg in self.loads])

    def forces(self, t: float, x: Array, v: Array) -> tuple[Array, Array]:
        """Element forces (compression positive) and body accelerations, straight from the laws."""
        d, dd = self.D @ x, self.D @ v
        F = np.array(
            [_force(e, st, d[j], dd[j]) for j, (e, st) in enumerate(zip(self.model.elements, self.cfg, strict=True))]
        )
        f = -self.D.T @ F
        if self.loads:
            u = self.load(t)
            for li, (b, _) in enumerate(self.loads):
                f[b] += u[li]
        return self._constrained(F, f)

    def _constrained(self, F: Array, f: Array) -> tuple[Array, Array]:
        """Forces and accelerations with the locked elements' constraint forces taken out of the body forces."""
        if self.lam_map is not None:
            lam = self.lam_map @ f
            f = f - self.D[self.locked].T @ lam
            F[self.locked] = lam
        return F, self.minv * f

    def _motion(self, p: Array, q: Array, u: Array, constant: bool, bound: bool) -> tuple[Array, Array]:
        """Forces and accelerations of the current branches at displacements ``p``, velocities ``q`` and loads
        ``u``, without their constant parts unless ``constant``; with ``bound``, their absolute bounds from
        absolute ``p``, ``q``, ``u`` (the scale against which a derivative stands out of rounding)."""
        off, rate, damp = self.branches.T
        D = self.absD if bound else self.D
        if bound:
            off, rate, damp = np.abs(off), np.abs(rate), np.abs(damp)
        F = rate * (D @ p) + damp * (D @ q) + (off if constant else 0.0)
        F[self.locked] = 0.0
        f = (D.T @ F) if bound else -(D.T @ F)
        for li, (b, _) in enumerate(self.loads):
            f[b] += u[li]
        if not bound or self.lam_map is None:
            return self._constrained(F, f)
        lam = np.abs(self.lam_map) @ f
        F[self.locked] = lam
        return F, self.minv * (f + self.absD[self.locked].T @ lam)

    def leading_signs(self, t: float, x: Array, v: Array) -> list[float]:
        """Sign of every guard just after the instant: that of its first time derivative (up to the third) that
        stands out of rounding, 0 if none does."""
        X, SX = [x, v], [np.abs(x), np.abs(v)]
        lam, slam = [], []
        for k in range(4):
            u = self.load(t, k)
            F, acc = self._motion(X[k], X[k + 1], u, k == 0, False)
            Fb, accb = self._motion(SX[k], SX[k + 1], np.abs(u), k == 0, True)
            X.append(acc)
            SX.append(accb)
            lam.append(F)
            slam.append(Fb)
        out = []
        for j, (_, alpha, beta, gamma, mu) in self.guards:
            sign = 0.0
            for k in range(4):
                val = alpha * (self.D[j] @ X[k]) + beta * (self.D[j] @ X[k + 1]) + mu * lam[k][j]
                scale = abs(alpha) * (self.absD[j] @ SX[k]) + abs(beta) * (self.absD[j] @ SX[k + 1])
                scale += abs(mu) * slam[k][j]
                if k == 0:
                    val, scale = val + gamma, scale + abs(gamma)
                if abs(val) > SIGN_TOL * scale + 1e-300:
                    sign = 1.0 if val > 0 else -1.0
                    break
            out.append(sign)
        return out

    def event_functions(self, t: float, x: Array, v: Array) -> list[_Event]:
        """One terminal event per guard, firing once the guard exceeds ``HYSTERESIS`` times its scale at the
        phase start ``(t, x, v)``, so that an event just located does not fire again from its root's rounding."""
        Fb, _ = self._motion(np.abs(x), np.abs(v), np.abs(self.load(t)), True, True)
        out = []
        for j, (_, alpha, beta, gamma, mu) in self.guards:
            scale = abs(alpha) * (self.absD[j] @ np.abs(x)) + abs(beta) * (self.absD[j] @ np.abs(v)) + abs(gamma)
            out.append(_Event(self, j, (alpha, beta, gamma, mu), HYSTERESIS * (scale + abs(mu) * Fb[j])))
        return out


class _Event:
    """A guard of element ``j`` less its hysteresis ``eps``, as a terminal event function of ``solve_ivp``."""

    terminal = True
    direction = 1.0

    def __init__(self, laws: _Laws, j: int, coef: tuple[float, float, float, float], eps: float) -> None:
        self.laws, self.j, self.Dj, self.n = laws, j, laws.D[j], laws.D.shape[1]
        self.alpha, self.beta, self.gamma, self.mu = coef
        self.eps = eps

    def __call__(self, t: float, y: Array) -> float:
        n = self.n
        val = self.alpha * float(self.Dj @ y[:n]) + self.beta * float(self.Dj @ y[n:]) + self.gamma
        if self.mu:
            val += self.mu * float(self.laws.forces(t, y[:n], y[n:])[0][self.j])
        return val - self.eps


def _transitions(model: NonlinearModel, cfg: list[_Mode], fired: list[tuple[int, str]], x: Array) -> list[_Mode]:
    """The configuration after the switching conditions ``fired`` (element, tag), in order, at displacements x."""
    out = list(cfg)
    d = model.D @ x
    for j, tag in fired:
        out[j] = _transition(model.elements[j], out[j], tag, float(d[j]))
    return out


def _settle(
    model: NonlinearModel, cfg: list[_Mode], loads: list[tuple[int, Segment | None]], t: float, x: Array, v: Array
) -> tuple[list[_Mode], _Laws]:
    """Switch elements (the first violated condition of each, round by round) until no switching condition
    holds just after the instant."""
    for _ in range(4 * len(model.elements) + 8):
        laws = _Laws(model, cfg, loads)
        fired: list[tuple[int, str]] = []
        for (j, g), sign in zip(laws.guards, laws.leading_signs(t, x, v), strict=True):
            if sign > 0 and all(j != jj for jj, _ in fired):
                fired.append((j, g[0]))
        if not fired:
            return cfg, laws
        cfg = _transitions(model, cfg, fired, x)
    raise RuntimeError("element modes did not settle")


# ----------------------------------------------------------------------------------------- integration


Loads = list[tuple[int, Segment | None]]  # per load: its body and its pulse's segment on the piece (None: zero)


def _pieces(model: NonlinearModel, end_time: float) -> list[tuple[float, float, Loads]]:
    """The pulse pieces ``[a, b)`` between consecutive breakpoints of every load, with each load's segment."""
    cuts = {0.0, float(end_time)}
    for ld in model.loads:
        cuts.update(float(x) for x in ld.pulse.breakpoints() if 0.0 < x < end_time)
    edges = sorted(cuts)
    out = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        loads = [
            (model.body_names.index(ld.body), next((sg for sg in ld.pulse.segments() if sg.start <= a < sg.end), None))
            for ld in model.loads
        ]
        out.append((a, b, loads))
    return out


class _Run:
    """The integration from phase to phase, its samples, events and impact measures."""

    def __init__(
        self, model: NonlinearModel, end_time: float, output_interval: float, ivp: dict[str, Any], max_events: int
    ) -> None:
        self.model, self.ivp, self.max_events = model, ivp, max_events
        h = float(output_interval)
        self.tg = np.arange(grid_size(end_time, h), dtype=float) * h
        n, m, ns = len(model.bodies), len(model.elements), self.tg.size
        self.n = n
        self.Y = np.full((2 * n, ns), np.nan)
        self.state = np.zeros((m, ns), dtype=np.int8)
        d0, r0 = model.D @ model.x0, model.D @ model.v0
        self.cfg = [_initial(e, float(d0[j]), float(r0[j])) for j, e in enumerate(model.elements)]
        self.y = np.concatenate([model.x0, model.v0])
        self.t = 0.0
        self.events: list[Event] = []
        self.phases: list[tuple[float, float, list[_Mode], _Laws]] = []
        self.n_rhs = 0
        self.status, self.message = 0, "adaptive solution"
        self.bar = model.barrier_elements
        self.ref = model.body_names.index(model.reference_body or model.body_names[0])
        self.t_contact: float | None = None
        self.x_contact = 0.0
        self.t_sep: float | None = None
        self.v_sep: float | None = None
        self.crush: tuple[float, float] | None = None

    def _record(self, before: list[_Mode], after: list[_Mode]) -> None:
        """Every element whose mode differs between two configurations at the current time."""
        for j, e in enumerate(self.model.elements):
            a, b = before[j].mode, after[j].mode
            if a != b or (after[j].seg != before[j].seg and b in (ELASTIC, PLASTIC)):
                self.events.append(
                    Event(self.t, e.name, STATE_NAMES[a], STATE_NAMES[b], event_kind(a, b), after[j].seg)
                )

    def piece(self, stop: float, loads: Loads, last: bool) -> None:
        """Integrate phase by phase to the end ``stop`` of a pulse piece (or to a failure)."""
        n = self.n
        while self.t < stop - 1e-15 * max(1.0, stop):
            try:
                cfg, laws = _settle(self.model, self.cfg, loads, self.t, self.y[:n], self.y[n:])
            except RuntimeError as exc:
                self.status, self.message = -2, str(exc)
                return
            self._record(self.cfg, cfg)
            self.cfg = cfg
            self._at_rest_where_locked()
            modes = [st.mode for st in cfg]
            if self.t_contact is None and any(modes[j] != OPEN for j in self.bar):
                self.t_contact, self.x_contact = self.t, float(self.y[self.ref])
            elif self.crush is not None and self.t_sep is None and not self._touching(modes):
                self.t_sep, self.v_sep = self.t, float(self.y[n + self.ref])
            if not self._phase(laws, stop, last) or self.status:
                return

    def _touching(self, modes: list[int]) -> bool:
        """Whether closed elements still join the reference body to the barrier."""
        model = self.model
        seen, todo = {self.ref}, [self.ref]
        index = {b: i for i, b in enumerate(model.body_names)}
        while todo:
            name = model.body_names[todo.pop()]
            for e, mode in zip(model.elements, modes, strict=True):
                if mode == OPEN or name not in (e.front, e.rear):
                    continue
                far = e.front if e.rear == name else e.rear
                if far == BARRIER:
                    return True
                if far in index and index[far] not in seen:
                    seen.add(index[far])
                    todo.append(index[far])
        return False

    def _at_rest_where_locked(self) -> None:
        """Remove the rounding-sized deformation rate of every locked element: the velocity change of least
        kinetic energy (an impulse through the locked elements) that makes their rates zero."""
        rows = [j for j, st in enumerate(self.cfg) if st.mode == LOCKED]
        if not rows:
            return
        n = self.n
        G = self.model.D[rows]
        w = 1.0 / self.model.masses
        v = self.y[n:]
        p = np.linalg.lstsq((G * w) @ G.T, G @ v, rcond=None)[0]
        self.y[n:] = v - w * (G.T @ p)

    def _phase(self, laws: _Laws, stop: float, last: bool) -> bool:
        """One ``solve_ivp`` run to the first switching event or ``stop``; False once the run has failed."""
        n, ref, t = self.n, self.ref, self.t

        def rhs(tt: float, yy: Array) -> Array:
            return np.concatenate([yy[n:], laws.forces(tt, yy[:n], yy[n:])[1]])

        def stationary(tt: float, yy: Array) -> float:
            return float(yy[n + ref])

        stationary.direction = 1.0  # type: ignore[attr-defined]
        fns = laws.event_functions(t, self.y[:n], self.y[n:])
        sol = solve_ivp(rhs, (t, stop), self.y, events=[*fns, stationary], dense_output=True, **self.ivp)
        self.n_rhs += sol.nfev
        if sol.status < 0:
            self.status, self.message = -1, sol.message
            return False
        t_end = float(sol.t[-1])
        if self.crush is None and self.t_contact is not None and sol.t_events[-1].size:
            ts = float(sol.t_events[-1][0])
            self.crush = (ts, float(sol.sol(ts)[ref]))
        tg = self.tg
        sel = (tg >= t) & ((tg < t_end) | ((tg <= t_end) & last & (sol.status == 0)))
        if sel.any():
            self.Y[:, sel] = sol.sol(tg[sel])
            self.state[:, sel] = np.array([st.mode for st in laws.cfg], dtype=np.int8)[:, None]
        self.phases.append((t, t_end, laws.cfg, laws))
        self.y = sol.y[:, -1].copy()
        self.t = t_end
        if sol.status == 1:
            fired = [(j, g[0]) for (j, g), te in zip(laws.guards, sol.t_events, strict=False) if te.size]
            before = self.cfg
            # the opening rule: a locked element whose held force falls to zero as another element switches is
            # left to the settling, which opens it only if holding it would need tension
            held = [(j, g) for j, g in fired if g == "open" and before[j].mode == LOCKED]
            if len(held) < len(fired):
                fired = [f for f in fired if f not in held]
            self.cfg = _transitions(self.model, before, fired, self.y[:n])
            self._record(before, self.cfg)
            if len(self.events) > self.max_events:
                self.status, self.message = -3, "too many events"
                return False
        return True

    def result(self) -> AdaptiveResult:
        """The samples, forces and accelerations on the grid, the events and the impact measures."""
        n, m, ref, tg = self.n, len(self.model.elements), self.ref, self.tg
        X, V = self.Y[:n], self.Y[n:]
        acc = np.full((n, tg.size), np.nan)
        F = np.full((m, tg.size), np.nan)
        for t0, t1, cfg, laws in self.phases:
            modes = np.array([st.mode for st in cfg], dtype=np.int8)
            for k in np.nonzero((tg >= t0) & (tg <= t1))[0]:
                if np.array_equal(self.state[:, k], modes):
                    F[:, k], acc[:, k] = laws.forces(tg[k], X[:, k], V[:, k])
        out = AdaptiveResult(
            t=tg,
            displacement=X,
            velocity=V,
            acceleration=acc,
            deformation=self.model.D @ X,
            force=F,
            state=self.state,
            events=self.events,
            n_rhs=self.n_rhs,
            status=self.status,
            message=self.message,
        )
        if self.t_contact is not None:
            tc, xc = self.crush if self.crush is not None else (float(tg[np.argmin(X[ref])]), float(np.min(X[ref])))
            out.dynamic_crush, out.time_of_dynamic_crush = self.x_contact - xc, tc
            out.time_of_separation = self.t_sep
            out.rebound_velocity = self.v_sep if self.v_sep is not None else float(V[ref, -1])
        if math.isnan(float(np.sum(X))) and self.status == 0:
            out.status, out.message = -1, "response is not finite"
        return out


def simulate_adaptive(
    model: NonlinearModel,
    end_time: float,
    output_interval: float,
    *,
    method: str = "DOP853",
    rtol: float = 1e-12,
    atol: float | None = 1e-14,
    max_events: int = 10_000,
) -> AdaptiveResult:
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
    max_events : int
        Stop (status -3) after this many switching events.

    Returns
    -------
    AdaptiveResult
    """
    n = len(model.bodies)
    vscale = max(1.0, float(np.max(np.abs(model.v0))))
    atol_vec = (
        np.full(2 * n, 1e-6)
        if atol is None
        else np.concatenate([np.full(n, atol * vscale * end_time), np.full(n, atol * vscale)])
    )
    run = _Run(model, end_time, output_interval, {"method": method, "rtol": rtol, "atol": atol_vec}, max_events)
    pieces = _pieces(model, end_time)
    for i, (_, stop, loads) in enumerate(pieces):
        run.piece(stop, loads, i == len(pieces) - 1)
        if run.status:
            break
    return run.result()
