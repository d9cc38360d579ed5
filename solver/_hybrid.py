"""Exact event-driven response of piecewise-linear networks.

Between two switching events every element law is affine in the state, so the augmented state
``[x, v, w, 1]`` (``w`` the pulse exosystem) follows ``expm(A s)`` exactly. Switching functions
(guards) are linear in that state; each is located between search-grid points from the exact
degree-34 Taylor series of the state (``rho(A) * width <= 2``), to rounding.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from ._crush import (
    ELASTIC,
    LOCKED,
    OPEN,
    PLASTIC,
    STATE_NAMES,
    UNLOADING,
    Contact,
    ElasticPlastic,
    NonlinearModel,
)
from ._engine import ExoPiece, Piece, exo_pieces, grid_size
from ._kernels import (
    doubling,
    first_roots,
    gershgorin,
    guard_matrix,
    guard_scan,
    guard_tables,
    leading_sign,
    linear_system,
    scaled_powers,
    series_terms,
    taylor_apply,
)
from ._model import Element
from ._simulate import (
    TAYLOR_RADIUS,
    EnergyHistory,
    Extremum,
    Labelled,
    Peaks,
    _settling,
    extrema_of,
    taylor_degree,
)

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]
MAX_SEARCH_SAMPLES = 4_000_000
CHUNK = 128
_GL_X, _GL_W = np.polynomial.legendre.leggauss(12)
_SIG = np.arange(17) / 16.0


@dataclass
class Config:
    """Element modes, loading segments and largest deformations."""

    modes: list[int]
    segs: list[int]
    dmax: list[float]
    clip: list[int]  # 1 while an open element is still compressed (its force clipped at zero)

    def copy(self) -> Config:
        return Config(list(self.modes), list(self.segs), list(self.dmax), list(self.clip))

    def key(self) -> tuple[object, ...]:
        return (tuple(self.modes), tuple(self.segs), tuple(self.dmax), tuple(self.clip))


def _powers(x: float, p: int) -> Array:
    return np.asarray(x ** np.arange(p + 1.0))


@functools.lru_cache(maxsize=64)
def _sample_powers(p: int) -> Array:
    """``sigma_i ** k`` for the bracketing samples sigma = 0, 1/16, .., 1, shape (17, p+1)."""
    return np.ascontiguousarray(_SIG[:, None] ** np.arange(p + 1.0)[None, :])


@dataclass
class System:
    """The affine system of one configuration on one pulse interval."""

    A: Array  # (Na, Na) on z = [x, v, w, 1]
    force: Array  # (m, Na) element forces
    guards: Array  # (n_guards, Na); an event is a guard becoming > 0
    tags: list[tuple[int, str]]  # (element, transition) per guard
    loads: Array  # (n_loads, Na) applied forces
    D: Array  # deformation map (m, n)
    locked: tuple[int, ...] = ()
    n_bodies: int = 0
    lin: LinearPart | None = None
    hs: float = 0.0
    step: Array | None = None  # transposed propagator over hs
    ak: Array = field(default_factory=lambda: np.zeros((0, 0, 0)))  # (A w)^k / k! with w = ak_width
    ak_width: float = 0.0
    gk: Array = field(default_factory=lambda: np.zeros((0, 0, 0)))  # guards A^k / k!
    _spectrum: tuple[float, float] | None = None

    def _spec(self) -> tuple[float, float]:
        if self._spectrum is None and self.lin is not None and self.lin.spectrum is not None:
            self._spectrum = self.lin.spectrum
        if self._spectrum is None:
            self._spectrum = gershgorin(np.ascontiguousarray(self.A), self.n_bodies)
            if self.lin is not None:
                self.lin.spectrum = self._spectrum
        return self._spectrum

    @functools.cached_property
    def C(self) -> Array:
        """Channel rows: displacement, velocity, acceleration, deformation, force."""
        n, m, Na = self.n_bodies, self.force.shape[0], self.A.shape[0]
        C = np.zeros((3 * n + 2 * m, Na))
        C[:2 * n, :2 * n] = np.eye(2 * n)
        C[2 * n:3 * n] = self.A[n:2 * n]
        C[3 * n:3 * n + m, :n] = self.D
        C[3 * n + m:] = self.force
        return C

    @functools.cached_property
    def spring(self) -> Array:
        """Spring part of every element force (the damper removed); the constraint force when locked."""
        n = self.n_bodies
        sp = self.force.copy()
        free = [j for j in range(sp.shape[0]) if j not in self.locked]
        sp[free, n:2 * n] = 0.0
        return sp

    @functools.cached_property
    def _tables(self) -> tuple[Array, Array, Array]:
        return guard_tables(np.ascontiguousarray(self.A), np.ascontiguousarray(self.guards))

    @property
    def abs_A(self) -> Array:
        return self._tables[0]

    @property
    def abs_guards(self) -> Array:
        return self._tables[1]

    @property
    def guards_both(self) -> Array:
        """Guards and their rates as columns, shape (Na, 2 n_guards)."""
        return self._tables[2]

    @property
    def rho(self) -> float:
        """Spectral radius of ``A`` [1/s]."""
        return self._spec()[0]

    @property
    def omega(self) -> float:
        """Largest modal frequency [rad/s]."""
        return self._spec()[1]

    def series(self, width: float) -> int:
        """Taylor degree exact to rounding over ``width``; fills ``ak`` and ``gk`` two terms beyond it.

        The terms are stored scaled, ``(A w)^k / k!`` for a reference width ``w >= width``, so that they stay
        finite for stiff systems (``A^k`` alone overflows).
        """
        if width > self.ak_width * (1 + 1e-12) or self.ak.shape[0] < taylor_degree(self.rho * width) + 3:
            w = max(width, self.ak_width, self.hs)
            p = taylor_degree(self.rho * w)
            assert self.lin is not None
            # A = [[L, f], [0, 0]]: (A w)^k / k! = [[(L w)^k / k!, (L w)^(k-1) / (k-1)! (f w) / k], [0, 0]]
            self.ak, self.gk = series_terms(self.lin.powers(p + 3, w), np.ascontiguousarray(self.A[:, -1] * w),
                                            self.guards)
            self.ak_width = w
        return taylor_degree(self.rho * width)

    def taylor(self, tau: float, p: int) -> Array:
        """Coefficients ``(tau / w)^k`` of the stored scaled terms, k = 0..p."""
        return _powers(tau / self.ak_width, p)

    def propagator(self, tau: float) -> Array:
        """``expm(A tau)`` for ``rho * tau <= 2`` from the series, with two extra terms as the margin for
        the repeated products of the propagation."""
        p = self.series(tau) + 2
        Na = self.A.shape[0]
        return np.asarray((self.taylor(tau, p) @ self.ak[:p + 1].reshape(p + 1, Na * Na)).reshape(Na, Na))

    def state(self, z: Array, tau: float) -> Array:
        """``expm(A tau) @ z`` for ``0 <= tau <= hs`` from the series."""
        p = self.series(max(tau, self.hs))
        return taylor_apply(self.ak, p, tau / self.ak_width, np.ascontiguousarray(z, dtype=float))


@dataclass
class Phase(Piece):
    """One interval between events, with its configuration and search grid."""

    config: Config | None = None
    system: System | None = None
    grid_t: Array | None = None  # interior search-grid times
    grid_z: Array | None = None  # states there, (Na, k)


def _coeffs(e: object, mode: int, seg: int, dmax: float) -> tuple[float, float, float]:
    """Force ``a + b*d + c*d'`` of an element in a free mode."""
    if isinstance(e, Element):
        return 0.0, e.stiffness, e.damping
    if mode in (OPEN, LOCKED):
        return 0.0, 0.0, 0.0
    if isinstance(e, Contact):
        return -e.stiffness * e.gap, e.stiffness, e.damping
    assert isinstance(e, ElasticPlastic)
    if mode == UNLOADING:
        ku = e.unloading_stiffness
        return e.backbone(dmax) - ku * dmax, ku, e.damping
    return e.forces[seg] - e.slopes[seg] * e.points[seg], e.slopes[seg], e.damping


@dataclass
class LinearPart:
    """What a configuration's system shares with every other one of the same modes: all but the constant column."""

    A: Array  # augmented matrix without the constant (affine) column
    force: Array  # element force rows without the constant column
    lam_map: Array | None  # body force vector -> constraint forces of the locked elements
    locked: tuple[int, ...]
    spectrum: tuple[float, float] | None = None
    P: Array = field(default_factory=lambda: np.zeros((0, 0, 0)))  # (L w)^k / k!, w = P_width

    P_width: float = 0.0

    def powers(self, count: int, width: float) -> Array:
        """``(L w)^k / k!`` for k < count."""
        if self.P.shape[0] < count or self.P_width != width:
            self.P = scaled_powers(np.ascontiguousarray(self.A * width), count)
            self.P_width = width
        return self.P if self.P.shape[0] == count else np.ascontiguousarray(self.P[:count])


def _linear_part(model: NonlinearModel, cfg: Config, ex: ExoPiece) -> LinearPart:
    n, m = len(model.bodies), len(model.elements)
    q = ex.S.shape[0]
    D = model.D
    bc = np.array([_coeffs(e, cfg.modes[j], cfg.segs[j], cfg.dmax[j])[1:] for j, e in enumerate(model.elements)],
                  dtype=float).reshape(m, 2)
    locked = tuple(j for j, md in enumerate(cfg.modes) if md == LOCKED)
    names = model.body_names
    load_body = np.array([names.index(ld.body) for ld in model.loads], dtype=np.int64)
    exG = np.ascontiguousarray(ex.G, dtype=float).reshape(len(model.loads), q)
    minv = 1.0 / model.masses
    A, force, Fz = linear_system(bc, D, minv, load_body, exG, np.ascontiguousarray(ex.S, dtype=float).reshape(q, q))
    lam_map = None
    if locked:
        Gc = D[list(locked)]
        lam_map = np.linalg.pinv(Gc @ (minv[:, None] * Gc.T)) @ (Gc * minv[None, :])
        lam = lam_map @ Fz
        A[n:2 * n] = minv[:, None] * (Fz - Gc.T @ lam)
        force[list(locked)] = lam
    return LinearPart(A, force, lam_map, locked)


def assemble(model: NonlinearModel, cfg: Config, ex: ExoPiece,
             cache: dict[tuple[object, ...], LinearPart] | None = None) -> System:
    """Augmented matrix, channel map and guards of a configuration."""
    n = len(model.bodies)
    q = ex.S.shape[0]
    Na = 2 * n + q + 1
    one = Na - 1
    D = model.D
    key = ("linear", tuple(cfg.modes), tuple(cfg.segs), tuple(cfg.clip), id(ex))
    lin = cache.get(key) if cache is not None else None
    if lin is None:
        lin = _linear_part(model, cfg, ex)
        if cache is not None:
            cache[key] = lin
    a = np.array([_coeffs(e, cfg.modes[j], cfg.segs[j], cfg.dmax[j])[0] for j, e in enumerate(model.elements)])
    locked = list(lin.locked)
    f_body = -D.T @ a  # constant body forces
    minv = 1.0 / model.masses
    force = lin.force.copy()
    force[:, one] = a
    A = lin.A.copy()
    if locked:
        assert lin.lam_map is not None
        lam0 = lin.lam_map @ f_body
        A[n:2 * n, one] = minv * (f_body - D[locked].T @ lam0)
        force[locked, one] = lam0
    else:
        A[n:2 * n, one] = minv * f_body
    loads = np.zeros((len(model.loads), Na))
    if q:
        loads[:, 2 * n:2 * n + q] = ex.G
    # every guard is  p*d + r*d' + s*1 + f*force  of one element
    spec: list[tuple[int, str, float, float, float, float]] = []
    for j, e in enumerate(model.elements):
        md = cfg.modes[j]
        if isinstance(e, Contact):
            if md == OPEN and cfg.clip[j]:
                spec += [(j, "engage", e.stiffness, e.damping, -e.stiffness * e.gap, 0.0),
                         (j, "separate", -1.0, 0.0, e.gap, 0.0)]
            elif md == OPEN:
                spec.append((j, "close", 1.0, 0.0, -e.gap, 0.0))
            else:
                spec.append((j, "open", 0.0, 0.0, 0.0, -1.0))
        elif isinstance(e, ElasticPlastic):
            dm = cfg.dmax[j]
            if md in (ELASTIC, PLASTIC):
                if cfg.segs[j] + 1 < len(e.points):
                    spec.append((j, "next", 1.0, 0.0, -e.points[cfg.segs[j] + 1], 0.0))
                spec.append((j, "unload", 0.0, -1.0, 0.0, 0.0))
            elif md == UNLOADING:
                spec += [(j, "reload", 1.0, 0.0, -dm, 0.0), (j, "open", 0.0, 0.0, 0.0, -1.0)]
            elif md == LOCKED:
                spec += [(j, "yield", 0.0, 0.0, -e.backbone(dm), 1.0), (j, "open", 0.0, 0.0, 0.0, -1.0)]
            elif cfg.clip[j]:
                ku = e.unloading_stiffness
                spec += [(j, "engage", ku, e.damping, e.backbone(dm) - ku * dm, 0.0),
                         (j, "separate", -1.0, 0.0, e.permanent_set(dm), 0.0)]
            else:
                spec.append((j, "close", 1.0, 0.0, -e.permanent_set(dm), 0.0))
    G = guard_matrix(np.array([g[0] for g in spec], dtype=np.int64),
                     np.array([g[2:] for g in spec], dtype=float).reshape(len(spec), 4), D, force)
    return System(A, force, G, [(g[0], g[1]) for g in spec], loads, D, tuple(locked), n_bodies=n, lin=lin)


def _loading(e: ElasticPlastic, dmax: float) -> tuple[int, int]:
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


def _leading_sign(sys: System, z: Array) -> Array:
    """Sign of every guard just after the instant of state ``z`` (first significant derivative)."""
    if sys.guards.shape[0] == 0:
        return np.zeros(0)
    return leading_sign(sys.guards, sys.abs_guards, sys.A, sys.abs_A, np.ascontiguousarray(z, dtype=float))


def settle(model: NonlinearModel, cfg: Config, z: Array, ex: ExoPiece,
           cache: dict[tuple[object, ...], System]) -> tuple[Config, System]:
    """Switch elements until no guard is violated just after the current instant."""
    for _ in range(4 * len(model.elements) + 8):
        key = (cfg.key(), id(ex))
        if key not in cache:
            cache[key] = assemble(model, cfg, ex, cache)  # type: ignore[arg-type]
        sys = cache[key]
        fire = np.nonzero(_leading_sign(sys, z) > 0)[0]
        if fire.size == 0:
            return cfg, sys
        cfg = cfg.copy()
        done = set()
        for g in fire:
            j, tag = sys.tags[g]
            if j not in done:
                transition(model, cfg, j, tag, z)
                done.add(j)
    raise RuntimeError("element modes did not settle")


def _first_roots(sys: System, z: Array, width: float, gi: IntArray, tol: Array) -> Array:
    """Earliest ``tau`` in (0, width] where guards ``gi`` exceed ``tol`` (nan if none), from the exact series.

    A guard that rises above its threshold and falls back between two of the 16 bracketing samples is found
    from the maxima of its polynomial (where the derivative changes sign); see :func:`first_roots`.
    """
    p = sys.series(width)
    out = np.empty(gi.size)
    first_roots(sys.gk, np.ascontiguousarray(z, dtype=float), width / sys.ak_width, p,
                np.ascontiguousarray(gi, dtype=np.int64), np.ascontiguousarray(tol, dtype=float), width,
                _sample_powers(p), out)
    return out


@dataclass(frozen=True)
class ImpactMetrics:
    """Barrier-impact measures of the reference body (all None without a barrier).

    Attributes
    ----------
    reference_body : str
    impact_speed : float
        Approach speed of the reference body at first contact [m/s].
    time_of_contact : float
        First time any barrier element is closed [s].
    dynamic_crush : float
        Largest approach of the reference body toward the barrier after contact [m].
    time_of_dynamic_crush : float
        When it occurs (zero relative velocity) [s].
    time_of_separation : float or None
        First time after the dynamic crush that every barrier element is open [s]; None if still in contact.
    rebound_velocity : float
        Reference-body velocity away from the barrier at separation, or at the end if none [m/s].
    coefficient_of_restitution : float
        ``rebound_velocity / impact_speed`` [-].
    """

    reference_body: str
    impact_speed: float
    time_of_contact: float
    dynamic_crush: float
    time_of_dynamic_crush: float
    time_of_separation: float | None
    rebound_velocity: float
    coefficient_of_restitution: float


@dataclass
class HybridResult(Labelled):
    """Exact response of a piecewise-linear network on a uniform grid.

    Same channels as :class:`SimulationResult` plus ``state`` (per element, codes of
    ``STATE_NAMES``), ``events`` and, with a barrier, ``impact``.
    """

    model: NonlinearModel
    t: Array
    displacement: Array
    velocity: Array
    acceleration: Array
    deformation: Array
    force: Array
    state: NDArray[np.int8]
    applied_force: Array
    status: int
    message: str
    phases: list[Phase] = field(repr=False)
    events: list[tuple[float, str, str, str]] = field(default_factory=list)
    method: str = "exact-events"

    @property
    def channels(self) -> dict[str, Array]:
        stack = np.vstack([self.displacement, self.velocity, self.acceleration, self.deformation, self.force])
        out = dict(zip(self.channel_names, stack, strict=True))
        out.update({f"{e}.state": self.state[j].astype(float) for j, e in enumerate(self.element_names)})
        if self.success:
            out.update({f"energy.{k}": v for k, v in self.energy.as_channels().items()})
        return out

    @cached_property
    def peaks(self) -> Peaks:
        """Exact extrema of every channel, settling times, absorbed, dissipated and plastic energy, set."""
        if not self.success:
            raise ValueError("no peaks for a failed simulation")
        hi, lo = self.extrema()
        en = self.energy
        last = self.phases[-1].config
        assert last is not None
        pset: dict[str, float] = {}
        for j, e in enumerate(self.model.elements):
            if isinstance(e, ElasticPlastic):
                # while loading, the largest deformation is the current one
                dm = max(last.dmax[j], float(self.deformation[j, -1])) if last.modes[j] in (ELASTIC, PLASTIC) \
                    else last.dmax[j]
                pset[e.name] = e.permanent_set(dm)
        return Peaks(
            max=hi, min=lo,
            settling_time={b: _settling(self.t, self.displacement[i]) for i, b in enumerate(self.body_names)},
            absorbed_energy={e: float(np.max(en.elastic[e] + en.dissipated[e] + en.plastic[e]))
                             for e in self.element_names},
            dissipated_energy={e: float(en.dissipated[e][-1]) for e in self.element_names},
            plastic_energy={e: float(en.plastic[e][-1]) for e in self.element_names},
            permanent_set=pset,
        )

    def extrema(self, channels: list[str] | None = None) -> tuple[dict[str, Extremum], dict[str, Extremum]]:
        """Exact maxima and minima of the given channels (default all)."""
        names = self.channel_names
        rows = np.arange(len(names)) if channels is None else np.array([names.index(c) for c in channels])
        items = [(ph, ph.system.C[rows], ph.grid_z, ph.grid_t, ph.system.rho) for ph in self.phases
                 if ph.system is not None and ph.grid_z is not None and ph.grid_t is not None]
        return extrema_of(tuple(names[i] for i in rows), [i[0] for i in items], [i[1] for i in items],
                          [i[2] for i in items], [i[3] for i in items], [i[4] for i in items])

    @cached_property
    def energy(self) -> EnergyHistory:
        """Energy terms on the grid; damper, plastic and load work are exact integrals."""
        return _energy(self)

    @cached_property
    def impact(self) -> ImpactMetrics | None:
        """Barrier-impact metrics, or None when no element touches the barrier."""
        return _impact(self)

    def state_names(self, element: str) -> list[str]:
        """State history of one element as names."""
        j = self.element_names.index(element)
        return [STATE_NAMES[int(s)] for s in self.state[j]]


def simulate_hybrid(model: NonlinearModel, end_time: float, output_interval: float, *,
                    max_samples: int = 10_000_000, max_events: int = 100_000) -> HybridResult:
    """Exact event-driven response (see :func:`solver.simulate`)."""
    h = float(output_interval)
    n_samples = grid_size(end_time, h)
    if n_samples > max_samples:
        raise ValueError(f"grid of {n_samples} samples exceeds max_samples={max_samples}")
    n, m = len(model.bodies), len(model.elements)
    exos = exo_pieces(model.loads, end_time)
    cache: dict[tuple[object, ...], System] = {}
    cfg = initial_config(model)
    z = np.concatenate([model.x0, model.v0, exos[0].w0, [1.0]])
    t = 0.0
    phases: list[Phase] = []
    events: list[tuple[float, str, str, str]] = []
    status, message = 0, "exact solution"
    T_last = (n_samples - 1) * h
    for xi, ex in enumerate(exos):
        last_piece = xi == len(exos) - 1
        if xi > 0:
            z = np.concatenate([z[:2 * n], ex.w0, [1.0]])
        while True:
            try:
                new_cfg, sys = settle(model, cfg, z, ex, cache)
            except RuntimeError as exc:
                status, message = -2, str(exc)
                break
            for j in range(m):
                if new_cfg.modes[j] != cfg.modes[j]:
                    events.append((t, model.elements[j].name, STATE_NAMES[cfg.modes[j]],
                                   STATE_NAMES[new_cfg.modes[j]]))
            cfg = new_cfg
            if len(events) > max_events:
                status, message = -3, f"more than {max_events} switching events (chattering)"
                break
            stop = ex.end
            ph, z, t, fired = _run_phase(sys, cfg, z, t, stop, h, n_samples, T_last if last_piece else None)
            phases.append(ph)
            if not np.all(np.isfinite(z)):
                status, message = -1, "response is not finite"
                break
            if fired is None:
                break
            before = cfg
            cfg = cfg.copy()
            for g in fired:
                j, tag = sys.tags[g]
                transition(model, cfg, j, tag, z)
            for j in range(m):
                if cfg.modes[j] != before.modes[j]:
                    events.append((t, model.elements[j].name, STATE_NAMES[before.modes[j]],
                                   STATE_NAMES[cfg.modes[j]]))
        if status != 0:
            break
    return _collect(model, phases, events, n_samples, h, status, message)


def _run_phase(sys: System, cfg: Config, z: Array, t: float, stop: float, h: float, n_samples: int,
               t_final: float | None) -> tuple[Phase, Array, float, IntArray | None]:
    """Propagate from ``(t, z)`` to the first event or ``stop``; returns the phase, end state and time."""
    A = sys.A
    r = max(1, math.ceil(sys.omega * h / (math.pi / 4)), math.ceil(sys.rho * h / TAYLOR_RADIUS))
    r = min(r, max(1, MAX_SEARCH_SAMPLES // n_samples))
    hs = h / r
    if sys.step is None or sys.hs != hs:
        sys.hs = hs
        sys.step = np.ascontiguousarray(sys.propagator(hs).T)
    j = math.ceil(t / hs - 1e-9)
    if j * hs < t:
        j += 1
    last_j = math.floor(stop / hs + 1e-9)
    if t_final is not None:
        last_j = (n_samples - 1) * r
        stop = max(stop, t_final)
    elif last_j * hs >= stop:
        last_j -= 1
    tl: list[Array] = []
    zl: list[Array] = []
    z_prev, t_prev = z, t
    fired: IntArray | None = None
    t_end, z_end = stop, None
    chunk = CHUNK
    while j <= last_j:
        k = min(chunk, last_j - j + 1)
        chunk = min(4 * chunk, 8192)
        blk = np.empty((k, z.size))
        if zl:
            np.dot(z_prev, sys.step, out=blk[0])
        else:
            s0 = j * hs - t
            blk[0] = z if s0 <= 1e-15 * max(1.0, t) else sys.state(z, s0)
        doubling(sys.step, blk)
        times = np.arange(j, j + k, dtype=float) * hs
        hit = _search(sys, z_prev, t_prev, blk, times)
        if hit is not None:
            i, tau, gi = hit
            t_left, z_left = (t_prev, z_prev) if i == 0 else (times[i - 1], blk[i - 1])
            t_end, z_end = t_left + tau, sys.state(z_left, tau)
            fired = gi
            tl.append(times[:i])
            zl.append(blk[:i])
            break
        tl.append(times)
        zl.append(blk)
        z_prev, t_prev = blk[-1], times[-1]
        j += k
    if z_end is None:
        if t_final is not None:
            t_end, z_end = t_prev, z_prev
        else:
            tau = stop - t_prev
            hit2 = _search_tail(sys, z_prev, tau)
            if hit2 is not None:
                tau2, gi = hit2
                t_end, z_end, fired = t_prev + tau2, sys.state(z_prev, tau2), gi
            else:
                z_end = z_prev if tau <= 0 else sys.state(z_prev, tau)
    j_first = math.ceil(t / hs - 1e-9)
    if j_first * hs < t:
        j_first += 1
    grid_t = (tl[0] if len(tl) == 1 else np.concatenate(tl)) if tl else np.zeros(0)
    grid_z = (zl[0] if len(zl) == 1 else np.concatenate(zl)) if zl else np.zeros((0, z.size))
    if t_final is not None and fired is None and grid_t.size:
        grid_t, grid_z = grid_t[:-1], grid_z[:-1]  # the final sample is the phase end
    skip = 1 if grid_t.size and grid_t[0] <= t else 0  # a grid point at the phase start
    ph = Phase(start=t, end=t_end, A=A, w0=np.zeros(0), G=np.zeros((0, 0)), config=cfg, system=sys,
               grid_t=grid_t[skip:], grid_z=grid_z[skip:].T, z_start=z, z_end=z_end)
    # output samples: grid indices that are multiples of r (the final one inclusive)
    if r == 1:
        out_t, out_z = grid_t, grid_z
    else:
        keep = (np.arange(j_first, j_first + grid_t.size) % r) == 0
        out_t, out_z = grid_t[keep], grid_z[keep]
    if t_final is not None and fired is None:
        out_t = np.append(out_t, t_end)
        out_z = np.vstack([out_z, z_end[None, :]])
    ph.first = int(round(out_t[0] / h)) if out_t.size else 0
    ph.count = int(out_t.size)
    ph.block = out_z
    return ph, z_end, t_end, fired


def _search(sys: System, z_prev: Array, t_prev: float, blk: Array,
            times: Array) -> tuple[int, float, IntArray] | None:
    """First guard crossing in the intervals [t_prev, times[0]], [times[0], times[1]], ..."""
    if sys.guards.shape[0] == 0:
        return None
    ng = sys.guards.shape[0]
    S = np.concatenate((z_prev[None, :], blk))
    YY = np.ascontiguousarray(S @ sys.guards_both)
    ts = np.concatenate(((t_prev,), times))
    tol = np.empty(ng)
    cand = np.empty((S.shape[0] - 1, ng), dtype=bool)
    for i in guard_scan(YY, sys.abs_guards, S, ts, tol, cand):
        width = float(ts[i + 1] - ts[i])
        if width <= 0:
            continue
        # with the candidates, guards within rounding of crossing too (a symmetric twin)
        gi = np.nonzero(cand[i] | (YY[i + 1, :ng] > -1e4 * tol))[0]
        tau = _first_roots(sys, S[i], width, gi, tol[gi])
        fin = tau == tau
        if fin.any():
            best = float(tau[fin].min())
            fired = gi[fin & (tau <= best + 1e-12 * width)]
            return int(i), best, fired
    return None


def _search_tail(sys: System, z: Array, width: float) -> tuple[float, IntArray] | None:
    """Guard crossing in the last partial interval of a pulse piece."""
    if sys.guards.shape[0] == 0 or width <= 0:
        return None
    gi = np.arange(sys.guards.shape[0])
    tol = 1e-13 * (np.abs(sys.guards) @ np.abs(z))
    tau = _first_roots(sys, z, width, gi, tol)
    if np.any(np.isfinite(tau)):
        best = float(np.nanmin(tau))
        return best, gi[np.isfinite(tau) & (tau <= best + 1e-12 * width)]
    return None


def _collect(model: NonlinearModel, phases: list[Phase], events: list[tuple[float, str, str, str]],
             n_samples: int, h: float, status: int, message: str) -> HybridResult:
    n, m = len(model.bodies), len(model.elements)
    nc = 3 * n + 2 * m
    Y = np.full((nc, n_samples), np.nan)
    state = np.zeros((m, n_samples), dtype=np.int8)
    U = np.zeros((len(model.loads), n_samples))
    for ph in phases:
        if ph.count == 0:
            continue
        assert ph.system is not None and ph.block is not None and ph.config is not None
        sl = slice(ph.first, ph.first + ph.count)
        Y[:, sl] = ph.system.C @ ph.block.T
        state[:, sl] = np.array(ph.config.modes, dtype=np.int8)[:, None]
        U[:, sl] = ph.system.loads @ ph.block.T
    if status == 0 and not np.all(np.isfinite(Y)):
        status, message = -1, "response is not finite"
    return HybridResult(
        model=model, t=np.arange(n_samples, dtype=float) * h,
        displacement=Y[:n], velocity=Y[n:2 * n], acceleration=Y[2 * n:3 * n],
        deformation=Y[3 * n:3 * n + m], force=Y[3 * n + m:], state=state, applied_force=U,
        status=status, message=message, phases=phases, events=events)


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


def _energy(res: HybridResult) -> EnergyHistory:
    model = res.model
    n, m, nl = len(model.bodies), len(model.elements), len(model.loads)
    ns = res.t.size
    kinetic = 0.5 * model.masses @ res.velocity**2
    elastic = np.zeros((m, ns))
    cum = np.zeros((2 * m + nl, ns))  # damper, plastic, load power integrals
    carry = np.zeros(2 * m + nl)
    body = {b: i for i, b in enumerate(model.body_names)}
    prev_end: Array | None = None
    initial = None
    for ph in res.phases:
        cfg, sys = ph.config, ph.system
        assert cfg is not None and sys is not None and ph.z_start is not None and ph.z_end is not None
        Na = sys.A.shape[0]
        e_start = _elastic_energy(model, cfg, sys, ph.z_start[:, None])[:, 0]
        if initial is None:
            initial = float(0.5 * model.masses @ ph.z_start[n:2 * n] ** 2 + e_start.sum())
        if prev_end is not None:
            carry[:m] += prev_end - e_start  # stored energy lost at a switch goes to the element's damper
        # integrands (alpha . z)(beta . z) * gamma
        alpha, beta, gamma = [], [], []
        for j, e in enumerate(model.elements):
            dv = np.zeros(Na)
            dv[n:2 * n] = model.D[j]
            md = cfg.modes[j]
            closed = md not in (OPEN, LOCKED)
            alpha.append(dv)
            beta.append(dv)
            gamma.append(e.damping if closed else 0.0)
        for j, e in enumerate(model.elements):
            dv = np.zeros(Na)
            dv[n:2 * n] = model.D[j]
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
        Al, Be, Ga = np.array(alpha), np.array(beta), np.array(gamma)
        # search points of the phase: start, grid, end; integrate interval by interval
        ts = np.concatenate([[ph.start], ph.grid_t if ph.grid_t is not None else [], [ph.end]])
        assert ph.grid_z is not None
        Zs = np.column_stack([ph.z_start[:, None], ph.grid_z, ph.z_end[:, None]])
        widths = np.diff(ts)
        per = np.zeros((len(Ga), widths.size))
        p = sys.series(float(widths.max(initial=0.0)))
        for w in np.unique(widths):
            if w <= 0:
                continue
            sel = np.nonzero(widths == w)[0]
            taus = 0.5 * w * (1 + _GL_X)
            coef = (taus[:, None] / sys.ak_width) ** np.arange(p + 1.0)[None, :]
            Phi = np.tensordot(coef, sys.ak[:p + 1], axes=(1, 0))  # (g, Na, Na)
            Zg = Phi @ Zs[:, sel]  # (g, Na, k)
            vals = (Al @ Zg) * (Be @ Zg) * Ga[None, :, None]  # (g, nq, k)
            per[:, sel] = 0.5 * w * np.tensordot(_GL_W, vals, axes=(0, 0))
        csum = carry[:, None] + np.concatenate([np.zeros((len(Ga), 1)), np.cumsum(per, axis=1)], axis=1)
        if ph.count:
            assert ph.grid_t is not None and ph.block is not None
            # output samples sit on search points (or at the start / the final end)
            out_times = res.t[ph.first:ph.first + ph.count]
            idx = np.searchsorted(ts, out_times - 1e-12 * np.maximum(1.0, out_times))
            idx = np.clip(idx, 0, ts.size - 1)
            cum[:, ph.first:ph.first + ph.count] = csum[:, idx]
            elastic[:, ph.first:ph.first + ph.count] = _elastic_energy(model, cfg, sys, ph.block.T)
        carry = csum[:, -1]
        prev_end = _elastic_energy(model, cfg, sys, ph.z_end[:, None])[:, 0]
    names = model.element_names
    return EnergyHistory(
        kinetic=kinetic,
        elastic={e: elastic[j] for j, e in enumerate(names)},
        dissipated={e: cum[j] for j, e in enumerate(names)},
        external_work=cum[2 * m:].sum(axis=0) if nl else np.zeros(ns),
        initial=float(initial or 0.0),
        plastic={e: cum[m + j] for j, e in enumerate(names)},
    )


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


def _impact(res: HybridResult) -> ImpactMetrics | None:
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
        reference_body=ref, impact_speed=speed, time_of_contact=t_contact,
        dynamic_crush=x_c - lo.value, time_of_dynamic_crush=lo.time, time_of_separation=t_sep,
        rebound_velocity=rebound, coefficient_of_restitution=rebound / speed if speed > 0 else math.nan)
