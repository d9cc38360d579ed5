"""The public entry point: exact linear response, peaks and energy."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any, overload

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ._engine import Piece, build_pieces, grid_size, piece_block, propagate, van_loan
from ._kernels import expm, plateau_candidates
from ._model import LinearModel

if TYPE_CHECKING:
    from ._crush import NonlinearModel
    from ._hybrid import HybridResult

Array = NDArray[np.float64]

BODY_QUANTITIES = ("displacement", "velocity", "acceleration")
ELEMENT_QUANTITIES = ("deformation", "force")
MAX_SEARCH_SAMPLES = 4_000_000
TAYLOR_RADIUS = 2.0  # largest spectral radius x bracket width refined by Taylor series
TAYLOR_DEGREE = 34
PEAK_KEYS = tuple(
    f"{p}{q}" for q in BODY_QUANTITIES for p in ("max_", "t_max_", "min_", "t_min_")
)


def _output_map(model: LinearModel, A_aug: Array) -> Array:
    """Rows mapping the augmented state to every channel, in ``channel_names`` order."""
    n, m = len(model.bodies), len(model.elements)
    Na = A_aug.shape[0]
    C = np.zeros((3 * n + 2 * m, Na))
    C[:n, :n] = np.eye(n)
    C[n:2 * n, n:2 * n] = np.eye(n)
    C[2 * n:3 * n] = A_aug[n:2 * n]
    C[3 * n:3 * n + m, :n] = model.D
    C[3 * n + m:, :n] = model.stiffnesses[:, None] * model.D
    C[3 * n + m:, n:2 * n] = model.dampings[:, None] * model.D
    return C


@dataclass(frozen=True)
class Extremum:
    """A located extremum: ``value`` at time ``time`` [s]."""

    value: float
    time: float


class Labelled:
    """Row labels and status of a result (needs ``model`` and ``status``)."""

    model: Any
    status: int

    @property
    def success(self) -> bool:
        """True when ``status == 0``."""
        return self.status == 0

    @property
    def body_names(self) -> tuple[str, ...]:
        return tuple(self.model.body_names)

    @property
    def element_names(self) -> tuple[str, ...]:
        return tuple(self.model.element_names)

    @property
    def channel_names(self) -> tuple[str, ...]:
        """Names of every body and element channel, ``<name>.<quantity>``."""
        names = [f"{b}.{q}" for q in BODY_QUANTITIES for b in self.body_names]
        names += [f"{e}.{q}" for q in ELEMENT_QUANTITIES for e in self.element_names]
        return tuple(names)


@dataclass
class SimulationResult(Labelled):
    """Exact response of a linear lumped model on a uniform grid.

    Attributes
    ----------
    t : ndarray, shape (n_samples,)
        Sample times [s]: 0, h, 2h, ...
    displacement, velocity, acceleration : ndarray, shape (n_bodies, n_samples)
        Body kinematics [m], [m/s], [m/s^2], positive rearward.
    deformation, force : ndarray, shape (n_elements, n_samples)
        Element deformation [m] and force [N], positive in compression.
    applied_force : ndarray, shape (n_loads, n_samples)
        External forces [N].
    body_names, element_names : tuple of str
        Row labels.
    status : int
        0 on success, -1 when the response is not finite.
    message : str
        Human-readable status.
    """

    model: LinearModel
    t: Array
    displacement: Array
    velocity: Array
    acceleration: Array
    applied_force: Array
    status: int
    message: str
    pieces: list[Piece] = field(repr=False)
    method: str = "exact-expm"

    @property
    def blocks(self) -> list[Array]:
        return [piece_block(pc) for pc in self.pieces]

    @cached_property
    def deformation(self) -> Array:
        return self.model.element_deformation(self.displacement)

    @cached_property
    def force(self) -> Array:
        return self.model.element_force(self.displacement, self.velocity)

    @property
    def channels(self) -> dict[str, Array]:
        """Every time history by channel name, energy terms included (``energy.<term>``)."""
        stack = np.vstack([self.displacement, self.velocity, self.acceleration, self.deformation, self.force])
        out = dict(zip(self.channel_names, stack, strict=True))
        if self.success:
            out.update({f"energy.{k}": v for k, v in self.energy.as_channels().items()})
        return out

    @cached_property
    def peaks(self) -> Peaks:
        """Exact extrema of every channel (located between samples), per body and element."""
        return _peaks(self)

    @cached_property
    def energy(self) -> EnergyHistory:
        """Energy bookkeeping on the sample grid, each term computed on its own."""
        return _energy(self)


@dataclass(frozen=True)
class EnergyHistory:
    """Energy terms [J] on the sample grid.

    ``residual = kinetic + elastic_total + dissipated_total - initial - external_work``;
    it is a check (each term is computed independently), ideally zero.
    """

    kinetic: Array
    elastic: dict[str, Array]
    dissipated: dict[str, Array]
    external_work: Array
    initial: float
    plastic: dict[str, Array] = field(default_factory=dict)

    @property
    def plastic_total(self) -> Array:
        return np.sum(list(self.plastic.values()), axis=0) if self.plastic else np.zeros_like(self.kinetic)

    @property
    def elastic_total(self) -> Array:
        return np.sum(list(self.elastic.values()), axis=0) if self.elastic else np.zeros_like(self.kinetic)

    @property
    def dissipated_total(self) -> Array:
        return (np.sum(list(self.dissipated.values()), axis=0) if self.dissipated
                else np.zeros_like(self.kinetic))

    @property
    def residual(self) -> Array:
        return (self.kinetic + self.elastic_total + self.dissipated_total + self.plastic_total
                - self.initial - self.external_work)

    def as_channels(self) -> dict[str, Array]:
        out = {"kinetic": self.kinetic, "elastic": self.elastic_total, "dissipated": self.dissipated_total,
               "external_work": self.external_work, "residual": self.residual}
        out.update({f"elastic.{k}": v for k, v in self.elastic.items()})
        out.update({f"dissipated.{k}": v for k, v in self.dissipated.items()})
        if self.plastic:
            out["plastic"] = self.plastic_total
            out.update({f"plastic.{k}": v for k, v in self.plastic.items()})
        return out


@dataclass(frozen=True)
class Peaks:
    """Extrema of every channel and derived metrics.

    Attributes
    ----------
    max, min : dict of str to Extremum
        Per channel (``chassis.displacement``...), the exact supremum / infimum and its time.
    settling_time : dict of str to float or None
        Per body: last time [s] the displacement is outside a band of 2 % of its peak
        magnitude around its final value; None if it is still outside that band in the last
        5 % of the run (not demonstrably settled).
    absorbed_energy : dict of str to float
        Per element: largest elastic plus dissipated energy [J] over the run.
    dissipated_energy : dict of str to float
        Per element: energy dissipated by its damper over the run [J].
    plastic_energy : dict of str to float
        Per element: plastic (hysteretic) energy absorbed over the run [J]; empty for linear models.
    permanent_set : dict of str to float
        Per elastic-plastic element: deformation at which it opens at the end of the run [m].
    """

    max: dict[str, Extremum]
    min: dict[str, Extremum]
    settling_time: dict[str, float | None]
    absorbed_energy: dict[str, float]
    dissipated_energy: dict[str, float]
    plastic_energy: dict[str, float] = field(default_factory=dict)
    permanent_set: dict[str, float] = field(default_factory=dict)

    def body(self, name: str) -> dict[str, float]:
        """The twelve standard metrics of a body (``max_displacement``, ``t_max_displacement``...)."""
        out: dict[str, float] = {}
        for q in BODY_QUANTITIES:
            hi, lo = self.max[f"{name}.{q}"], self.min[f"{name}.{q}"]
            out.update({f"max_{q}": hi.value, f"t_max_{q}": hi.time, f"min_{q}": lo.value, f"t_min_{q}": lo.time})
        return out


@overload
def simulate(model: LinearModel, end_time: float = ..., output_interval: float = ...,
             *, max_samples: int = ...) -> SimulationResult: ...
@overload
def simulate(model: NonlinearModel, end_time: float = ..., output_interval: float = ...,
             *, max_samples: int = ...) -> HybridResult: ...


def simulate(model: LinearModel | NonlinearModel, end_time: float = 2.0, output_interval: float = 1e-3,
             *, max_samples: int = 10_000_000) -> SimulationResult | HybridResult:
    """Exact response of a lumped model to its loads and initial conditions.

    A :class:`LinearModel` is propagated with matrix exponentials over the pulse pieces. A
    :class:`NonlinearModel` (crush and contact elements, a barrier) is piecewise linear: every
    switching event is located to rounding and the response continues exactly from it
    (a :class:`HybridResult`, with element states and impact metrics).

    Parameters
    ----------
    model : LinearModel or NonlinearModel
        Bodies, elements and loads.
    end_time : float
        Last time of the grid [s], > 0.
    output_interval : float
        Grid spacing h [s], 0 < h <= end_time.
    max_samples : int
        Refuse grids with more samples than this.

    Returns
    -------
    SimulationResult or HybridResult
        Time histories on ``0, h, ..., end_time``; ``peaks`` and ``energy`` are computed on access.

    Raises
    ------
    ValueError
        On invalid times or a grid larger than ``max_samples``.

    Examples
    --------
    >>> from solver import paper_model, simulate
    >>> r = simulate(paper_model(), 2.0, 1e-3)
    >>> round(r.peaks.max["chassis.displacement"].value, 5)
    0.33708
    """
    end_time, h = float(end_time), float(output_interval)
    if not (math.isfinite(end_time) and end_time > 0):
        raise ValueError(f"end_time must be finite and > 0, got {end_time!r}")
    if not (math.isfinite(h) and 0 < h <= end_time):
        raise ValueError(f"output_interval must be finite, > 0 and <= end_time, got {h!r}")
    if not isinstance(model, LinearModel):
        from ._hybrid import simulate_hybrid

        return simulate_hybrid(model, end_time, h, max_samples=max_samples)
    n_samples = grid_size(end_time, h)
    if n_samples > max_samples:
        raise ValueError(f"grid of {n_samples} samples exceeds max_samples={max_samples}")
    pieces = build_pieces(model, end_time)
    propagate(pieces, model.z0_state, h, n_samples)
    n, N = len(model.bodies), 2 * len(model.bodies)
    zt = np.empty((n_samples, N))
    acc_t = np.empty((n_samples, n))
    u_t = np.zeros((n_samples, len(model.loads)))
    for pc in pieces:
        blk = pc.block
        assert blk is not None
        sl = slice(pc.first, pc.first + pc.count)
        zt[sl] = blk[:, :N]
        np.dot(blk, np.ascontiguousarray(pc.A[n:N].T), out=acc_t[sl])
        if pc.G.size:
            np.dot(blk[:, N:], pc.G.T, out=u_t[sl])
    # non-finite values propagate to the last state or into the accelerations
    ok = math.isfinite(float(zt[-1].sum()) + float(acc_t.sum()))
    acc, U = acc_t.T, u_t.T
    kin_x, kin_v = zt[:, :n].T, zt[:, n:].T
    return SimulationResult(
        model=model, t=np.arange(n_samples, dtype=float) * h,
        displacement=kin_x, velocity=kin_v, acceleration=acc, applied_force=U,
        status=0 if ok else -1,
        message="exact solution" if ok else "response is not finite",
        pieces=pieces,
    )


def _search_blocks(res: SimulationResult) -> tuple[list[Piece], list[Array], list[Array], list[float]]:
    """Augmented states per piece on the grid used to bracket extrema, their times and spectral radii."""
    h = float(res.t[1] - res.t[0]) if res.t.size > 1 else res.pieces[-1].end
    eig = [np.linalg.eigvals(pc.A) for pc in res.pieces]
    w = max(float(np.max(np.abs(e.imag), initial=0.0)) for e in eig)
    rho = [float(np.max(np.abs(e), initial=0.0)) for e in eig]
    # brackets narrow enough to hold one extremum per oscillation and for the Taylor refinement
    r = max(1, math.ceil(w * h / (math.pi / 4)), math.ceil(max(rho) * h / TAYLOR_RADIUS))
    r = min(r, max(1, MAX_SEARCH_SAMPLES // max(1, res.t.size)))
    if r == 1:
        times = [res.t[pc.first:pc.first + pc.count] for pc in res.pieces]
        return res.pieces, res.blocks, times, rho
    hs = h / r
    n_fine = grid_size(res.t[-1], hs)
    pieces = build_pieces(res.model, res.pieces[-1].end)
    z0 = np.concatenate([res.model.x0, res.model.v0])
    propagate(pieces, z0, hs, n_fine)
    times = [np.arange(pc.first, pc.first + pc.count, dtype=float) * hs for pc in pieces]
    return pieces, [piece_block(pc) for pc in pieces], times, rho


def _refine(pc: Piece, C: Array, rows: NDArray[np.intp], z: Array, lo: Array, hi: Array,
            t0: Array) -> tuple[Array, Array]:
    """Zero of the channel derivative in each bracket by safeguarded Newton; returns (time, value)."""
    A = pc.A
    CA, CAA = C @ A, C @ A @ A
    z = np.asarray(z)  # (Na, k) states at bracket starts t0
    tau = 0.5 * (lo + hi)
    for _ in range(60):
        mats = sla.expm(A[None] * tau[:, None, None])
        zz = np.einsum("kij,jk->ik", mats, z)
        g = np.einsum("ki,ik->k", CA[rows], zz)
        dg = np.einsum("ki,ik->k", CAA[rows], zz)
        # for a maximum g decreases through zero: g > 0 means the root lies later
        lo = np.where(g > 0, tau, lo)
        hi = np.where(g > 0, hi, tau)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(g == 0, 0.0, g / dg)
        tol = 1e-13 * np.maximum(1.0, np.abs(t0 + tau))
        conv = np.abs(step) <= tol
        newton = tau - step
        bad = ~conv & (~np.isfinite(newton) | (newton <= lo) | (newton >= hi))
        tau = np.where(bad, 0.5 * (lo + hi), newton)
        if np.all(conv | (hi - lo <= tol)):
            break
    mats = sla.expm(A[None] * tau[:, None, None])
    zz = np.einsum("kij,jk->ik", mats, z)
    return t0 + tau, np.einsum("ki,ik->k", C[rows], zz)


def _refine_taylor(A: Array, C: Array, z: Array, width: Array, t0: Array) -> tuple[Array, Array]:
    """Extremum of ``C[k] @ z(t0[k] + tau)`` in ``[0, width[k]]`` from the exact Taylor series of the state.

    ``d^j z / dt^j = A^j z``; with ``rho(A) * width <= TAYLOR_RADIUS`` the degree-34 series is exact to
    far below rounding, so Newton runs on a polynomial.
    """
    p = TAYLOR_DEGREE
    K = np.empty((p + 1,) + z.shape)
    K[0] = z
    for j in range(1, p + 1):
        K[j] = A @ K[j - 1]
    fact = np.cumprod(np.concatenate([[1.0], np.arange(1.0, p + 1)]))
    cy = np.einsum("kn,jnk->kj", C, K) / fact[None, :]  # y(tau) = sum_j cy[:, j] tau^j
    jj = np.arange(p + 1, dtype=float)
    cg = cy[:, 1:] * jj[1:]  # y'(tau)
    cdg = cg[:, 1:] * jj[1:-1]  # y''(tau)
    lo, hi = np.zeros_like(width), width.copy()
    g_lo = cg[:, 0]
    g_hi = np.sum(cg * width[:, None] ** jj[None, :-1], axis=1)
    with np.errstate(all="ignore"):
        tau = width * g_lo / (g_lo - g_hi)
    tau = np.where(np.isfinite(tau), np.clip(tau, 0.0, width), 0.5 * width)
    for _ in range(60):
        pw = tau[:, None] ** jj[None, :-1]
        g = np.sum(cg * pw, axis=1)
        dg = np.sum(cdg * pw[:, :-1], axis=1)
        lo = np.where(g > 0, tau, lo)
        hi = np.where(g > 0, hi, tau)
        with np.errstate(all="ignore"):
            step = np.where(g == 0, 0.0, g / dg)
        conv = np.abs(step) <= 1e-13 * np.maximum(1.0, np.abs(t0 + tau))
        new = tau - step
        bad = ~conv & (~np.isfinite(new) | (new <= lo) | (new >= hi))
        tau = np.where(bad, 0.5 * (lo + hi), new)
        if np.all(conv | (hi - lo <= 1e-15 * np.maximum(1.0, np.abs(t0)))):
            break
    return t0 + tau, np.sum(cy * tau[:, None] ** jj[None, :], axis=1)


def _extrema(res: SimulationResult) -> tuple[dict[str, Extremum], dict[str, Extremum]]:
    """Exact maxima and minima of every channel (suprema/infima, one-sided limits at jumps included)."""
    pieces, blocks, times, rho = _search_blocks(res)
    return extrema_of(res.channel_names, pieces, [_output_map(res.model, pc.A) for pc in pieces],
                      blocks, times, rho)


@functools.lru_cache(maxsize=4096)
def taylor_degree(x: float) -> int:
    """Smallest Taylor degree with ``x^p / p! < 1e-18`` (``x = rho * width``)."""
    x = max(x, 1e-3)
    return next((q for q in range(4, TAYLOR_DEGREE) if q * math.log(x) - math.lgamma(q + 1) < -41.0), TAYLOR_DEGREE)


_FIRST_STEP = 16  # uniform sub-intervals of a piece's first search step
_OCTAVES = 24  # and points at 2**-k of it, k = 5.._OCTAVES


def _subdivide_first_step(A: Array, S: Array, ts: Array, rho: float) -> tuple[Array, Array]:
    """Insert states inside the first search step of a piece: uniform, and at every octave toward its start.

    A channel that starts a piece at rest (zero derivative) can turn twice within that step, at a time
    scale set by the load and the initial state rather than by any mode, which the derivative's signs at
    the step's two ends do not show.
    """
    pos = np.nonzero(np.diff(ts) > 0)[0]
    if pos.size == 0:
        return S, ts
    i = int(pos[0])
    width = float(ts[i + 1] - ts[i])
    frac = np.concatenate([2.0 ** -np.arange(_OCTAVES, 4, -1.0), np.arange(1, _FIRST_STEP) / _FIRST_STEP])
    x = rho * width
    if x <= TAYLOR_RADIUS:
        # z(sigma w) = sum_j (A w)^j z / j! sigma^j, the Krylov rows built by doubling
        p = taylor_degree(x)
        K = np.empty((p + 1, S.shape[0]))
        K[0] = S[:, i]
        step = (A * width).T
        filled = 1
        while filled <= p:
            k = min(filled, p + 1 - filled)
            np.dot(K[:k], step, out=K[filled:filled + k])
            filled += k
            if filled <= p:
                step = step @ step
        K /= np.cumprod(np.concatenate([[1.0], np.arange(1.0, p + 1)]))[:, None]
        inner = (K.T @ (frac[None, :] ** np.arange(p + 1.0)[:, None]))
    else:
        inner = np.einsum("kij,j->ik", sla.expm(A[None] * (width * frac)[:, None, None]), S[:, i])
    return (np.column_stack([S[:, :i + 1], inner, S[:, i + 1:]]),
            np.concatenate([ts[:i + 1], ts[i] + width * frac, ts[i + 1:]]))


def _split_plateaus(A: Array, CA: Array, S: Array, ts: Array) -> tuple[Array, Array, Array]:
    """Insert a state where a channel's derivative dips across zero and back inside one search step.

    A value that levels off can turn twice between two samples while its derivative keeps its sign at
    both. Where the derivative's slope turns inside a step (toward zero, then away), the cubic through
    the two derivatives and slopes is checked; if it comes within 1 % of the derivative's largest sample
    of zero, the derivative is evaluated exactly at the cubic's turn, and a sign change there puts that
    state on the grid, which turns the step into two brackets. ``CA`` maps states to the channels'
    derivatives; returns the states, their times and the derivatives there.
    """
    dt = np.diff(ts)
    Yd = CA @ S
    rows, cols, u = plateau_candidates(np.ascontiguousarray(Yd), np.ascontiguousarray((CA @ A) @ S),
                                       np.ascontiguousarray(dt, dtype=float), 0.01)
    if rows.size == 0:
        return S, ts, Yd
    cut: list[tuple[int, float, Array]] = []
    for r, c, uu in zip(rows, cols, u, strict=True):
        z = expm(np.ascontiguousarray(A * (uu * dt[c]))) @ S[:, c]
        if (CA[r] @ z <= 0) != (Yd[r, c] <= 0):
            cut.append((int(c), float(ts[c] + uu * dt[c]), z))
    if not cut:
        return S, ts, Yd
    cut.sort(key=lambda x: (x[0], x[1]))
    at = [c + 1 for c, _, _ in cut]
    Z = np.column_stack([z for _, _, z in cut])
    return np.insert(S, at, Z, axis=1), np.insert(ts, at, [t for _, t, _ in cut]), np.insert(Yd, at, CA @ Z, axis=1)


def extrema_of(names: tuple[str, ...], pieces: list[Piece], maps: list[Array], blocks: list[Array],
               times: list[Array], rho: list[float]) -> tuple[dict[str, Extremum], dict[str, Extremum]]:
    """Exact extrema of ``maps[i] @ z(t)`` over every piece, from states ``blocks[i]`` on a search grid.

    The grid must hold at most one stationary point per interval and satisfy ``rho * width <= TAYLOR_RADIUS``
    for the Taylor refinement (otherwise an expm Newton is used).
    """
    nch = len(names)
    best = {1.0: (np.full(nch, -np.inf), np.zeros(nch)), -1.0: (np.full(nch, -np.inf), np.zeros(nch))}
    found = []
    for pi, (pc, Z, tg, C) in enumerate(zip(pieces, blocks, times, maps, strict=True)):
        assert pc.z_start is not None and pc.z_end is not None
        S = np.column_stack([pc.z_start[:, None], Z, pc.z_end[:, None]])
        ts = np.concatenate([[pc.start], tg, [pc.end]])
        S, ts = _subdivide_first_step(pc.A, S, ts, rho[pi])
        CA = C @ pc.A
        S, ts, Yd = _split_plateaus(pc.A, CA, S, ts)
        Y = C @ S
        dt = np.diff(ts)
        neg = Yd <= 0
        change = (neg[:, :-1] != neg[:, 1:]) & (dt[None, :] > 0)
        rows_all, cols_all = np.nonzero(change)
        falling = ~neg[rows_all, cols_all]
        for sgn in (1.0, -1.0):
            bv, bt = best[sgn]
            k = np.argmax(sgn * Y, axis=1)
            vals = sgn * Y[np.arange(nch), k]
            upd = vals > bv
            bv[upd], bt[upd] = vals[upd], ts[k][upd]
            pick = falling if sgn > 0 else ~falling
            rows, cols = rows_all[pick], cols_all[pick]
            gl, gr = sgn * Yd[rows, cols], sgn * Yd[rows, cols + 1]
            bound = np.maximum(
                sgn * Y[rows, cols], sgn * Y[rows, cols + 1]) + dt[cols] * np.maximum(np.abs(gl), np.abs(gr))
            found.append((pi, sgn, rows, cols, bound, C, S, ts, dt))
    for pi, sgn, rows, cols, bound, C, S, ts, dt in found:
        bv, bt = best[sgn]
        keep = bound >= bv[rows]
        rows, cols = rows[keep], cols[keep]
        if rows.size == 0:
            continue
        pc = pieces[pi]
        if rho[pi] * float(np.max(dt[cols])) <= TAYLOR_RADIUS:
            t_ref, v_ref = _refine_taylor(pc.A, sgn * C[rows], S[:, cols], dt[cols], ts[cols])
        else:
            t_ref, v_ref = _refine(pc, sgn * C, rows, S[:, cols], np.zeros(rows.size), dt[cols], ts[cols])
        order = np.lexsort((v_ref, rows))  # by row, then value: the last of each row is its best
        rows, t_ref, v_ref = rows[order], t_ref[order], v_ref[order]
        last = np.r_[rows[1:] != rows[:-1], True]
        rows, t_ref, v_ref = rows[last], t_ref[last], v_ref[last]
        better = v_ref > bv[rows]
        bv[rows[better]], bt[rows[better]] = v_ref[better], t_ref[better]
    out = []
    for sgn in (1.0, -1.0):
        bv, bt = best[sgn]
        out.append({nm: Extremum(float(sgn * v), float(t)) for nm, v, t in zip(names, bv, bt, strict=True)})
    return out[0], out[1]


def _settling(t: Array, x: Array) -> float | None:
    final = x[-1]
    dev = np.abs(x - final)
    peak = float(np.max(np.abs(x)))
    band = 0.02 * peak
    if peak == 0.0:
        return 0.0
    outside = np.nonzero(dev > band)[0]
    if outside.size == 0:
        return 0.0
    i = int(outside[-1])
    if t[i] >= t[0] + 0.95 * (t[-1] - t[0]):
        return None
    # linear interpolation of the last band crossing
    d0, d1 = dev[i] - band, dev[i + 1] - band
    return float(t[i] + (t[i + 1] - t[i]) * d0 / (d0 - d1))


def _peaks(res: SimulationResult) -> Peaks:
    if not res.success:
        raise ValueError("no peaks for a failed simulation")
    en = res.energy
    absorbed = {e: float(np.max(en.elastic[e] + en.dissipated[e])) for e in res.element_names}
    hi, lo = _extrema(res)
    return Peaks(
        max=hi, min=lo,
        settling_time={b: _settling(res.t, res.displacement[i]) for i, b in enumerate(res.body_names)},
        absorbed_energy=absorbed,
        dissipated_energy={e: float(en.dissipated[e][-1]) for e in res.element_names},
    )


def _energy(res: SimulationResult) -> EnergyHistory:
    model = res.model
    n = len(model.bodies)
    h = float(res.t[1] - res.t[0]) if res.t.size > 1 else 0.0
    masses = np.diag(model.M)
    k, c = model.stiffnesses, model.dampings
    kinetic = 0.5 * masses @ res.velocity**2
    elastic = {e: 0.5 * k[j] * res.deformation[j] ** 2 for j, e in enumerate(model.element_names)}
    initial = model.initial_energy
    n_el, n_ld = len(model.elements), len(model.loads)
    body_index = {b: i for i, b in enumerate(model.body_names)}
    # cumulative integrals of quadratic forms of the augmented state: damper powers, then load powers
    acc = np.zeros((n_el + n_ld, res.t.size))
    carry = np.zeros(n_el + n_ld)
    for pc, Z in zip(res.pieces, res.blocks, strict=True):
        assert pc.z_start is not None
        Na = pc.A.shape[0]
        Q = np.zeros((n_el + n_ld, Na, Na))
        for j in range(n_el):
            g = np.zeros(Na)
            g[n:2 * n] = model.D[j]
            Q[j] = c[j] * np.outer(g, g)
        for j, ld in enumerate(model.loads):
            ev = np.zeros(Na)
            ev[n + body_index[ld.body]] = 1.0
            eu = np.zeros(Na)
            eu[2 * n:] = pc.G[j]
            Q[n_el + j] = 0.5 * (np.outer(ev, eu) + np.outer(eu, ev))
        cache: dict[float, Array] = {}

        def W(tau: float, pc: Piece = pc, Q: Array = Q, cache: dict[float, Array] = cache) -> Array:
            key = round(tau / h, 9) if h else tau
            if key not in cache:
                cache[key] = van_loan(pc.A, Q, tau)
            return cache[key]

        def quad(z: Array, Wm: Array) -> Array:
            return np.asarray(np.einsum("i,mij,j->m", z, Wm, z))

        if pc.count == 0:
            carry += quad(pc.z_start, W(pc.length))
            continue
        s0 = pc.first * h - pc.start
        head = quad(pc.z_start, W(s0)) if s0 > 1e-15 else np.zeros(len(Q))
        base = carry + head
        seg = acc[:, pc.first:pc.first + pc.count]
        seg[:, 0] = base
        if pc.count > 1:
            Zl = Z[:, :-1]
            per = np.sum(np.matmul(W(h), Zl) * Zl[None], axis=1)  # z_k^T W z_k for every interval
            seg[:, 1:] = base[:, None] + np.cumsum(per, axis=1)
        tail = pc.end - (pc.first + pc.count - 1) * h
        carry = seg[:, -1] + (quad(Z[:, -1], W(tail)) if tail > 1e-15 else 0.0)
    dissipated = {e: acc[j] for j, e in enumerate(model.element_names)}
    work = acc[n_el:].sum(axis=0) if n_ld else np.zeros(res.t.size)
    return EnergyHistory(kinetic=kinetic, elastic=elastic, dissipated=dissipated,
                         external_work=work, initial=initial)
