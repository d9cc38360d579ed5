# SPDX-License-Identifier: BSD-3-Clause
"""Exact extremum search shared by the linear and the event solver, and the settling time.

Every channel is linear in the state. Candidates are the states on a search grid (at most one stationary point
per step) and each piece's ends; a step where a channel's derivative changes sign is a bracket, refined by
safeguarded Newton on the exact Taylor series of the state (``rho * width <= TAYLOR_RADIUS``) or through
``expm``. The first step of each piece is subdivided, and a derivative that dips across zero and back inside a
step is split there (plateaus, :func:`plateau_candidates`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np
import scipy.linalg as sla
from numba import njit, types
from numpy.typing import NDArray

from .linalg.expm import expm
from .linalg.types import F1, F2
from .results import Extremum

Array = NDArray[np.float64]

MAX_SEARCH_SAMPLES = 4_000_000  # largest search grid of one run
TAYLOR_RADIUS = 2.0  # largest spectral radius x bracket width refined by Taylor series
TAYLOR_DEGREE = 34
TIE = 1e-12  # values closer than this fraction of the channel's scale are one extremum


class Interval(Protocol):
    """An interval of an exact solution: ``z(t) = expm(A (t - start)) z_start`` on ``[start, end)``."""

    start: float
    end: float
    A: Array
    z_start: Array | None
    z_end: Array | None  # the left limit at ``end``


@njit(
    types.UniTuple(types.float64, 2)(types.float64, types.float64, types.float64, types.float64),
    cache=True,
    nogil=True,
    error_model="numpy",
    inline="always",
)
def cubic_turn(a: float, b: float, da: float, db: float) -> tuple[float, float]:  # pragma: no cover - compiled
    """Turning point u in (0, 1) and value of the cubic with p(0) = a, p(1) = b, p'(0) = da, p'(1) = db.

    The slopes have opposite signs, so the quadratic p' has exactly one root in (0, 1).
    """
    c2 = 3 * (b - a) - 2 * da - db
    c3 = 2 * (a - b) + da + db
    # p'(u) = da + 2 c2 u + 3 c3 u**2; the root of the stable quadratic formula that lies in (0, 1)
    qa, qb, qc = 3 * c3, 2 * c2, da
    disc = max(qb * qb - 4 * qa * qc, 0.0)
    q = -0.5 * (qb + math.copysign(math.sqrt(disc), qb))
    u = 0.5
    for r in (q / qa if qa != 0 else math.inf, qc / q if q != 0 else math.inf):
        if 0.0 < r < 1.0:
            u = r
    return u, a + u * (da + u * (c2 + u * c3))


@njit(
    types.Tuple((types.int64[::1], types.int64[::1], F1))(F2, F2, F1, types.float64),
    cache=True,
    nogil=True,
    error_model="numpy",
)
def plateau_candidates(
    Yd: NDArray[np.float64], Ydd: NDArray[np.float64], dt: NDArray[np.float64], frac: float
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:  # pragma: no cover - compiled
    """Steps where a derivative (rows of ``Yd``, slopes ``Ydd``) may dip across zero and back unseen.

    The derivative keeps its sign at both ends of the step, its slope turns toward zero and away, and
    the cubic through the two values and slopes comes within ``frac`` of the row's largest
    ``|Yd|`` of zero. Returns the rows, the steps and the cubic's turn as a fraction of the step.
    """
    R, M = Yd.shape
    rows = np.empty(64, np.int64)
    cols = np.empty(64, np.int64)
    us = np.empty(64)
    n = 0
    for r in range(R):
        top = -1.0  # the row's largest |Yd|, found when a step first needs it
        for i in range(M - 1):
            if (Ydd[r, i] < 0) == (Ydd[r, i + 1] < 0):  # the slope keeps its sign: most steps, cheaply
                continue
            a, b = Yd[r, i], Yd[r, i + 1]
            na = a <= 0
            side = -1.0 if na else 1.0
            if (na != (b <= 0)) | (not dt[i] > 0) | (side * Ydd[r, i] >= 0) | (side * Ydd[r, i + 1] <= 0):
                continue
            u, p = cubic_turn(a, b, dt[i] * Ydd[r, i], dt[i] * Ydd[r, i + 1])
            if top < 0:
                top = 0.0
                for j in range(M):
                    top = max(top, abs(Yd[r, j]))
            if side * p >= frac * top:
                continue
            if n == rows.shape[0]:
                rows = np.concatenate((rows, np.empty(n, np.int64)))
                cols = np.concatenate((cols, np.empty(n, np.int64)))
                us = np.concatenate((us, np.empty(n)))
            rows[n], cols[n], us[n] = r, i, u
            n += 1
    return rows[:n].copy(), cols[:n].copy(), us[:n].copy()


@functools.lru_cache(maxsize=4096)
def taylor_degree(x: float) -> int:
    """Smallest Taylor degree with ``x^p / p! < 1e-18`` (``x = rho * width``)."""
    x = max(x, 1e-3)
    return next((q for q in range(4, TAYLOR_DEGREE) if q * math.log(x) - math.lgamma(q + 1) < -41.0), TAYLOR_DEGREE)


def _refine(
    A: Array, C: Array, rows: NDArray[np.intp], z: Array, lo: Array, hi: Array, t0: Array
) -> tuple[Array, Array]:
    """Zero of the channel derivative in each bracket by safeguarded Newton; returns (time, value)."""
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


@njit(types.float64(F1, types.int64, types.float64), cache=True, nogil=True, error_model="numpy", inline="always")
def _horner(c: Array, n: int, x: float) -> float:  # pragma: no cover - compiled
    """``sum_j c[j] x^j`` over ``j < n``."""
    out = 0.0
    for j in range(n - 1, -1, -1):
        out = out * x + c[j]
    return out


@njit(types.void(F2, F2, F2, F1, F1, types.int64, F1, F1), cache=True, nogil=True, error_model="numpy")
def taylor_refine(
    A: Array, C: Array, Z: Array, width: Array, t0: Array, p: int, t_out: Array, v_out: Array
) -> None:  # pragma: no cover - compiled
    """Per bracket k: the maximum of ``C[k] @ z(t0[k] + tau)``, tau in ``[0, width[k]]``, where ``z(t0[k]) = Z[k]``,
    by safeguarded Newton on the degree-``p`` Taylor polynomial ``sum_j C[k] A^j z tau^j / j!``."""
    na = A.shape[0]
    cy = np.empty(p + 1)
    cg = np.empty(p)
    cdg = np.empty(max(p - 1, 1))
    w = np.empty(na)
    nxt = np.empty(na)
    for k in range(Z.shape[0]):
        w[:] = Z[k]
        cy[0] = np.dot(C[k], w)
        for j in range(1, p + 1):
            for i in range(na):
                acc = 0.0
                for m in range(na):
                    acc += A[i, m] * w[m]
                nxt[i] = acc / j
            w[:] = nxt
            cy[j] = np.dot(C[k], w)
        for j in range(p):
            cg[j] = (j + 1) * cy[j + 1]
        for j in range(p - 1):
            cdg[j] = (j + 1) * cg[j + 1]
        lo, hi = 0.0, width[k]
        g_lo, g_hi = cg[0], _horner(cg, p, width[k])
        tau = width[k] * g_lo / (g_lo - g_hi)
        tau = min(max(tau, 0.0), width[k]) if math.isfinite(tau) else 0.5 * width[k]
        for _ in range(60):
            g, dg = _horner(cg, p, tau), _horner(cdg, p - 1, tau)
            if g > 0:
                lo = tau
            else:
                hi = tau
            step = 0.0 if g == 0 else g / dg
            conv = abs(step) <= 1e-13 * max(1.0, abs(t0[k] + tau))
            new = tau - step
            tau = 0.5 * (lo + hi) if not conv and not (math.isfinite(new) and lo < new < hi) else new
            if conv or hi - lo <= 1e-15 * max(1.0, abs(t0[k])):
                break
        t_out[k] = t0[k] + tau
        v_out[k] = _horner(cy, p + 1, tau)


def _refine_taylor(A: Array, C: Array, z: Array, width: Array, t0: Array, rho: float) -> tuple[Array, Array]:
    """Extremum of ``C[k] @ z(t0[k] + tau)`` in ``[0, width[k]]`` from the exact Taylor series of the state.

    ``d^j z / dt^j = A^j z``; with ``rho(A) * width <= TAYLOR_RADIUS`` the series to :func:`taylor_degree` is
    exact to far below rounding, so Newton runs on a polynomial.
    """
    p = taylor_degree(rho * float(np.max(width))) + 2
    t_out, v_out = np.empty(width.size), np.empty(width.size)
    taylor_refine(
        np.ascontiguousarray(A, dtype=float),
        np.ascontiguousarray(C, dtype=float),
        np.ascontiguousarray(z.T, dtype=float),
        np.ascontiguousarray(width, dtype=float),
        np.ascontiguousarray(t0, dtype=float),
        p,
        t_out,
        v_out,
    )
    return t_out, v_out


_FIRST_STEP = 16  # uniform sub-intervals of a piece's first search step
_OCTAVES = 24  # and points at 2**-k of it, k = 5.._OCTAVES
_FRACTIONS = np.concatenate([2.0 ** -np.arange(_OCTAVES, 4, -1.0), np.arange(1, _FIRST_STEP) / _FIRST_STEP])
_INVERSE_FACTORIALS = 1.0 / np.cumprod(np.concatenate([[1.0], np.arange(1.0, 64.0)]))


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
    frac = _FRACTIONS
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
            np.dot(K[:k], step, out=K[filled : filled + k])
            filled += k
            if filled <= p:
                step = step @ step
        K *= _INVERSE_FACTORIALS[: p + 1, None]
        inner = K.T @ (frac[None, :] ** np.arange(p + 1.0)[:, None])
    else:
        inner = np.einsum("kij,j->ik", sla.expm(A[None] * (width * frac)[:, None, None]), S[:, i])
    return (
        np.column_stack([S[:, : i + 1], inner, S[:, i + 1 :]]),
        np.concatenate([ts[: i + 1], ts[i] + width * frac, ts[i + 1 :]]),
    )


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
    both = np.vstack([CA, CA @ A]) @ S  # the derivatives and their slopes
    Yd = both[: CA.shape[0]]
    rows, cols, u = plateau_candidates(Yd, both[CA.shape[0] :], np.ascontiguousarray(dt, dtype=float), 0.01)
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


@njit(
    types.Tuple((types.int64[:, ::1], types.int64[::1], types.int64[::1], F1, F1))(F2, F2, F1, F1),
    cache=True,
    nogil=True,
    error_model="numpy",
)
def scan_piece(
    Y: Array, Yd: Array, dt: Array, scale: Array
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], Array, Array]:  # pragma: no cover - compiled
    """One piece's channels ``Y`` (derivatives ``Yd``) on its search points, steps ``dt``.

    Raises ``scale`` to each row's largest ``|Y|``. Returns the first point within ``TIE * scale`` of each row's
    maximum (row 0) and minimum (row 1), then every step where the derivative changes sign, by row and step: its
    row, step, sign (+1 for a maximum) and the bound of the value inside.
    """
    R, M = Y.shape
    first = np.zeros((2, R), np.int64)
    rows = np.empty(R * max(M - 1, 0), np.int64)
    cols = np.empty_like(rows)
    sgn, bound = np.empty(rows.size), np.empty(rows.size)
    n = 0
    for r in range(R):
        top, low, big = -np.inf, np.inf, 0.0
        for i in range(M):
            y = Y[r, i]
            top, low, big = max(top, y), min(low, y), max(big, abs(y))
            if i == M - 1:
                break
            falling = Yd[r, i] > 0
            if falling == (Yd[r, i + 1] > 0) or not dt[i] > 0:
                continue
            s = 1.0 if falling else -1.0
            rows[n], cols[n], sgn[n] = r, i, s
            bound[n] = max(s * y, s * Y[r, i + 1]) + dt[i] * max(abs(Yd[r, i]), abs(Yd[r, i + 1]))
            n += 1
        scale[r] = max(scale[r], big)
        tie = TIE * scale[r]
        i = 0
        while Y[r, i] < top - tie and i < M - 1:
            i += 1
        first[0, r] = i
        i = 0
        while -Y[r, i] < -low - tie and i < M - 1:
            i += 1
        first[1, r] = i
    return first, rows[:n].copy(), cols[:n].copy(), sgn[:n].copy(), bound[:n].copy()


def extrema_of(
    names: tuple[str, ...],
    pieces: Sequence[Interval],
    maps: Sequence[Array],
    blocks: Sequence[Array],
    times: Sequence[Array],
    rho: Sequence[float],
) -> tuple[dict[str, Extremum], dict[str, Extremum]]:
    """Exact extrema of ``maps[i] @ z(t)`` over every piece, from states ``blocks[i]`` on a search grid.

    Values within ``TIE`` of the channel's scale count as equal: the time of an extremum is the first time the
    channel reaches it (a body held at its largest crush reports the instant it got there). The grid must hold at
    most one stationary point per interval and satisfy ``rho * width <= TAYLOR_RADIUS``
    for the Taylor refinement (otherwise an expm Newton is used).
    """
    nch = len(names)
    best = {1.0: (np.full(nch, -np.inf), np.zeros(nch)), -1.0: (np.full(nch, -np.inf), np.zeros(nch))}
    scale = np.zeros(nch)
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
        first, rows_all, cols_all, sgn_all, bound_all = scan_piece(
            np.ascontiguousarray(Y), np.ascontiguousarray(Yd), dt, scale
        )
        tie = TIE * scale
        for j, sgn in enumerate((1.0, -1.0)):
            bv, bt = best[sgn]
            k = first[j]
            vals = sgn * Y[np.arange(nch), k]
            upd = vals > bv + tie
            bv[upd], bt[upd] = vals[upd], ts[k][upd]
            pick = sgn_all == sgn
            found.append((pi, sgn, rows_all[pick], cols_all[pick], bound_all[pick], C, S, ts, dt))
    for pi, sgn, rows, cols, bound, C, S, ts, dt in found:
        bv, bt = best[sgn]
        keep = bound >= bv[rows]
        rows, cols = rows[keep], cols[keep]
        if rows.size == 0:
            continue
        pc = pieces[pi]
        if rho[pi] * float(np.max(dt[cols])) <= TAYLOR_RADIUS:
            t_ref, v_ref = _refine_taylor(pc.A, sgn * C[rows], S[:, cols], dt[cols], ts[cols], rho[pi])
        else:
            t_ref, v_ref = _refine(pc.A, sgn * C, rows, S[:, cols], np.zeros(rows.size), dt[cols], ts[cols])
        order = np.lexsort((v_ref, rows))  # by row, then value: the last of each row is its best
        rows, t_ref, v_ref = rows[order], t_ref[order], v_ref[order]
        last = np.r_[rows[1:] != rows[:-1], True]
        rows, t_ref, v_ref = rows[last], t_ref[last], v_ref[last]
        tie = TIE * scale[rows]
        better = (v_ref > bv[rows] + tie) | ((v_ref >= bv[rows] - tie) & (t_ref < bt[rows]))
        bv[rows[better]], bt[rows[better]] = v_ref[better], t_ref[better]
    out = []
    for sgn in (1.0, -1.0):
        bv, bt = best[sgn]
        out.append({nm: Extremum(float(sgn * v), float(t)) for nm, v, t in zip(names, bv, bt, strict=True)})
    return out[0], out[1]


def settling_time(t: Array, x: Array) -> float | None:
    """Last time ``x`` is outside a band of 2 % of its peak magnitude around its final value (None if in the
    last 5 % of the run), linearly interpolated between samples."""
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
