# SPDX-License-Identifier: BSD-3-Clause
"""The affine system of one configuration on one pulse piece: ``[x, v, w, 1]' = A [x, v, w, 1]``, its channel,
force and guard rows, and its exact Taylor series."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..exosystem import ExoPiece
from ..extrema import taylor_degree
from ..laws import ELASTIC, LOCKED, OPEN, PLASTIC, UNLOADING, Contact, ElasticPlastic, NonlinearModel
from ..linalg.series import scaled_powers, taylor_apply
from ..model import Element
from .config import Config
from .kernels import gershgorin, guard_matrix, guard_tables, linear_system, series_terms

Array = NDArray[np.float64]


def _powers(x: float, p: int) -> Array:
    """``x**k`` for k = 0..p."""
    return np.asarray(x ** np.arange(p + 1.0))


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
        """(spectral radius bound, largest frequency bound), shared by the systems of one linear part."""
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
        C[: 2 * n, : 2 * n] = np.eye(2 * n)
        C[2 * n : 3 * n] = self.A[n : 2 * n]
        C[3 * n : 3 * n + m, :n] = self.D
        C[3 * n + m :] = self.force
        return C

    @functools.cached_property
    def spring(self) -> Array:
        """Spring part of every element force (the damper removed); the constraint force when locked."""
        n = self.n_bodies
        sp = self.force.copy()
        free = [j for j in range(sp.shape[0]) if j not in self.locked]
        sp[free, n : 2 * n] = 0.0
        return sp

    @functools.cached_property
    def _tables(self) -> tuple[Array, Array, Array]:
        """``|A|``, ``|G|`` and the guards with their rates as columns."""
        return guard_tables(np.ascontiguousarray(self.A), np.ascontiguousarray(self.guards))

    @property
    def abs_A(self) -> Array:
        """Entrywise ``|A|``."""
        return self._tables[0]

    @property
    def abs_guards(self) -> Array:
        """Entrywise ``|guards|``."""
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
            self.ak, self.gk = series_terms(
                self.lin.powers(p + 3, w), np.ascontiguousarray(self.A[:, -1] * w), self.guards
            )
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
        return np.asarray((self.taylor(tau, p) @ self.ak[: p + 1].reshape(p + 1, Na * Na)).reshape(Na, Na))

    def state(self, z: Array, tau: float) -> Array:
        """``expm(A tau) @ z`` for ``0 <= tau <= hs`` from the series."""
        p = self.series(max(tau, self.hs))
        return taylor_apply(self.ak, p, tau / self.ak_width, np.ascontiguousarray(z, dtype=float))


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
    """The parts of a configuration's system shared by every system of the same modes (the affine column aside)."""
    n, m = len(model.bodies), len(model.elements)
    q = ex.S.shape[0]
    D = model.D
    bc = np.array(
        [_coeffs(e, cfg.modes[j], cfg.segs[j], cfg.dmax[j])[1:] for j, e in enumerate(model.elements)], dtype=float
    ).reshape(m, 2)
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
        A[n : 2 * n] = minv[:, None] * (Fz - Gc.T @ lam)
        force[list(locked)] = lam
    return LinearPart(A, force, lam_map, locked)


def assemble(
    model: NonlinearModel, cfg: Config, ex: ExoPiece, cache: dict[tuple[object, ...], LinearPart] | None = None
) -> System:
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
        A[n : 2 * n, one] = minv * (f_body - D[locked].T @ lam0)
        force[locked, one] = lam0
    else:
        A[n : 2 * n, one] = minv * f_body
    loads = np.zeros((len(model.loads), Na))
    if q:
        loads[:, 2 * n : 2 * n + q] = ex.G
    # every guard is  p*d + r*d' + s*1 + f*force  of one element
    spec: list[tuple[int, str, float, float, float, float]] = []
    for j, e in enumerate(model.elements):
        md = cfg.modes[j]
        if isinstance(e, Contact):
            if md == OPEN and cfg.clip[j]:
                spec += [
                    (j, "engage", e.stiffness, e.damping, -e.stiffness * e.gap, 0.0),
                    (j, "separate", -1.0, 0.0, e.gap, 0.0),
                ]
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
                spec += [
                    (j, "engage", ku, e.damping, e.backbone(dm) - ku * dm, 0.0),
                    (j, "separate", -1.0, 0.0, e.permanent_set(dm), 0.0),
                ]
            else:
                spec.append((j, "close", 1.0, 0.0, -e.permanent_set(dm), 0.0))
    G = guard_matrix(
        np.array([g[0] for g in spec], dtype=np.int64),
        np.array([g[2:] for g in spec], dtype=float).reshape(len(spec), 4),
        D,
        force,
    )
    return System(A, force, G, [(g[0], g[1]) for g in spec], loads, D, tuple(locked), n_bodies=n, lin=lin)
