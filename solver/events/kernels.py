# SPDX-License-Identifier: BSD-3-Clause
"""Compiled kernels of the event solver: guard scans and roots, leading signs, spectra, assembled systems."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numpy.typing import NDArray

from ..linalg.types import B2, F1, F2, F3


@njit(types.int64[::1](F2, F2, F2, F1, F1, B2), cache=True, nogil=True, error_model="numpy")
def guard_scan(
    YY: NDArray[np.float64],
    absG: NDArray[np.float64],
    S: NDArray[np.float64],
    ts: NDArray[np.float64],
    tol: NDArray[np.float64],
    cand: NDArray[np.bool_],
) -> NDArray[np.int64]:  # pragma: no cover - compiled
    """Grid steps where a guard may cross its threshold; fills ``tol`` and ``cand``, returns the steps.

    ``YY`` holds the guards, then their rates, at the states ``S`` (rows) at times ``ts``. A guard's
    threshold is 1e-13 of its absolute row times the largest absolute state. Step i (from row i to
    i + 1) is a candidate for a guard that is above its threshold at the step's end, or that has a
    maximum inside the step (rate from + to -) which the tangent from the start lifts above it.
    """
    k1, Na = S.shape
    ng = absG.shape[0]
    top = np.zeros(Na)
    for i in range(k1):
        for j in range(Na):
            top[j] = max(top[j], abs(S[i, j]))
    for g in range(ng):
        acc = 0.0
        for j in range(Na):
            acc += absG[g, j] * top[j]
        tol[g] = 1e-13 * acc
    rows = np.empty(k1, np.int64)
    n = 0
    for i in range(k1 - 1):
        dt = ts[i + 1] - ts[i]
        hit = False
        for g in range(ng):
            c = YY[i + 1, g] > tol[g] or (
                YY[i, ng + g] > 0 and YY[i + 1, ng + g] < 0 and YY[i, g] + dt * YY[i, ng + g] > tol[g]
            )
            cand[i, g] = c
            hit = hit or c
        if hit:
            rows[n] = i
            n += 1
    return rows[:n].copy()


@njit(types.UniTuple(types.float64, 2)(F1, types.float64), cache=True, nogil=True, error_model="numpy")
def _horner1(c: NDArray[np.float64], x: float) -> tuple[float, float]:  # pragma: no cover - compiled
    """Value and first derivative of the polynomial with coefficients ``c`` (highest degree first)."""
    f = 0.0
    df = 0.0
    for a in c:
        df = df * x + f
        f = f * x + a
    return f, df


@njit(types.UniTuple(types.float64, 2)(F1, types.float64), cache=True, nogil=True, error_model="numpy")
def _horner12(c: NDArray[np.float64], x: float) -> tuple[float, float]:  # pragma: no cover - compiled
    """First and second derivatives of the polynomial with coefficients ``c`` (highest degree first)."""
    f = 0.0
    df = 0.0
    d2 = 0.0
    for a in c:
        d2 = d2 * x + 2.0 * df
        df = df * x + f
        f = f * x + a
    return df, d2


@njit(
    types.float64(F1, types.float64, types.float64, types.int64, types.float64),
    cache=True,
    nogil=True,
    error_model="numpy",
)
def _poly_root(
    c: NDArray[np.float64], lo: float, hi: float, order: int, start: float
) -> float:  # pragma: no cover - compiled
    """Root in [lo, hi] of the polynomial (``order=0``, negative at ``lo``) or of its derivative (``order=1``,
    a maximum): safeguarded Newton to 1e-14 from ``start`` (the midpoint if outside)."""
    sign = 1.0 if order == 0 else -1.0
    x = start if lo <= start <= hi else 0.5 * (lo + hi)
    for _ in range(100):
        if order == 0:
            f, df = _horner1(c, x)
        else:
            f, df = _horner12(c, x)
        if f == 0.0:
            break
        if sign * f < 0:
            lo = x
        else:
            hi = x
        new = x - f / df if df != 0.0 else math.nan
        if not lo <= new <= hi:
            new = 0.5 * (lo + hi)
        elif abs(new - x) <= 1e-14:
            return new
        x = new
        if hi - lo <= 1e-14:
            break
    return x


@njit(
    types.float64(types.float64, types.float64, types.float64, types.float64),
    cache=True,
    nogil=True,
    error_model="numpy",
)
def _secant(lo: float, hi: float, f_lo: float, f_hi: float) -> float:  # pragma: no cover - compiled
    """Where the chord through (lo, f_lo) and (hi, f_hi) crosses zero (the midpoint if it does not)."""
    d = f_hi - f_lo
    x = lo - f_lo * (hi - lo) / d if d != 0.0 else math.nan
    return x if lo < x < hi else 0.5 * (lo + hi)


# numba kernel: the series terms, guard rows, samples and output passed flat
@njit(
    types.void(F3, F1, types.float64, types.int64, types.int64[::1], F1, types.float64, F2, F1),
    cache=True,
    nogil=True,
    error_model="numpy",
)
def first_roots(
    gk: NDArray[np.float64],
    z: NDArray[np.float64],
    ratio: float,
    p: int,
    gi: NDArray[np.int64],
    tol: NDArray[np.float64],
    width: float,
    spow: NDArray[np.float64],
    out: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    """Earliest ``tau`` in (0, width] where guards ``gi`` exceed ``tol`` (NaN if none), from the exact series.

    ``gk[k]`` are the guards times ``(A w)^k / k!``; with ``ratio = width / w`` the guard's polynomial in
    ``sigma = tau / width`` has coefficients ``(gk[k] z) ratio^k``. It is sampled (with its slope) at
    sigma = 0, 1/16, ..., 1 (``spow[i, k] = (i / 16)^k``); a guard positive at a sample, or with a
    maximum between samples before that which rises above zero, is refined by safeguarded Newton.
    """
    ng = gi.shape[0]
    Na = z.shape[0]
    cy = np.empty((p + 1, ng))
    for k in range(p + 1):
        rk = ratio**k
        for j in range(ng):
            acc = 0.0
            row = gi[j]
            for a in range(Na):
                acc += gk[k, row, a] * z[a]
            cy[k, j] = acc * rk
    c = np.empty(p + 1)
    vals = np.empty(17)
    slopes = np.empty(17)
    for j in range(ng):
        out[j] = math.nan
        cy[0, j] -= tol[j]
        vals[0] = cy[0, j]
        slopes[0] = cy[1, j] if p >= 1 else 0.0
        for i in range(1, 17):
            v = 0.0
            for k in range(p + 1):
                v += spow[i, k] * cy[k, j]
            vals[i] = v
            d = 0.0
            for k in range(1, p + 1):
                d += spow[i, k - 1] * (cy[k, j] * k)
            slopes[i] = d
        first = 16
        for i in range(16):
            if vals[i + 1] > 0:
                first = i
                break
        for k in range(p + 1):
            c[k] = cy[p - k, j]  # highest degree first, for Horner
        for k in range(first):
            if not (slopes[k] > 0 and slopes[k + 1] <= 0):
                continue
            lo, hi = k / 16.0, (k + 1) / 16.0
            xm = _poly_root(c, lo, hi, 1, _secant(lo, hi, slopes[k], slopes[k + 1]))
            vm = _horner1(c, xm)[0]
            if vm > 0:
                out[j] = _poly_root(c, lo, xm, 0, _secant(lo, xm, vals[k], vm)) * width
                break
        if math.isnan(out[j]) and first < 16:
            lo, hi = first / 16.0, (first + 1) / 16.0
            out[j] = _poly_root(c, lo, hi, 0, _secant(lo, hi, vals[first], vals[first + 1])) * width


@njit(F1(F2, F2, F2, F2, F1), cache=True, nogil=True, error_model="numpy")
def leading_sign(
    G: NDArray[np.float64],
    absG: NDArray[np.float64],
    A: NDArray[np.float64],
    absA: NDArray[np.float64],
    z: NDArray[np.float64],
) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """Sign of every guard row of ``G`` just after the instant of state ``z``: of its first derivative
    ``G A^k z`` (k < 4) that stands out of rounding (1e-12 of ``|G| |A|^k |z|``); 0 if none does."""
    ng, Na = G.shape
    out = np.zeros(ng)
    undecided = np.ones(ng, np.bool_)
    v = z.copy()
    s = np.abs(z)
    left = ng
    for k in range(4):
        if k > 0:
            v = np.dot(A, v)
            s = np.dot(absA, s)
        for g in range(ng):
            if not undecided[g]:
                continue
            val = 0.0
            scale = 0.0
            for j in range(Na):
                val += G[g, j] * v[j]
                scale += absG[g, j] * s[j]
            if abs(val) > 1e-12 * scale + 1e-300:
                out[g] = 1.0 if val > 0 else -1.0
                undecided[g] = False
                left -= 1
        if left == 0:
            break
    return out


@njit(types.UniTuple(types.float64, 2)(F2, types.int64), cache=True, nogil=True, error_model="numpy")
def gershgorin(A: NDArray[np.float64], n: int) -> tuple[float, float]:  # pragma: no cover - compiled
    """(bound on the spectral radius, on the largest frequency) of ``A`` on ``[x, v, w, 1]`` with ``n`` bodies.

    Gershgorin on the acceleration block: ``|omega|^2`` is at most a row sum of ``|M^-1 K|`` and a decay
    rate at most one of ``|M^-1 C|``; the pulse exosystem adds its own frequencies.
    """
    Na = A.shape[0]
    w2 = 0.0
    cr = 0.0
    for i in range(n, 2 * n):
        sk = 0.0
        sc = 0.0
        for j in range(n):
            sk += abs(A[i, j])
            sc += abs(A[i, n + j])
        w2 = max(w2, sk)
        cr = max(cr, sc)
    wx = 0.0
    for i in range(2 * n, Na - 1):
        for j in range(2 * n, Na - 1):
            wx = max(wx, abs(A[i, j]))
    w = max(math.sqrt(w2) + 0.5 * cr, wx)
    return max(w, cr), w


@njit(types.Tuple((F3, F3))(F3, F1, F2), cache=True, nogil=True, error_model="numpy")
def series_terms(
    P: NDArray[np.float64], f: NDArray[np.float64], G: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:  # pragma: no cover - compiled
    """Taylor terms ``(A w)^k / k!`` of ``A = [[L, f / w], [0, 0]]`` from those of ``L w`` (``P``), and ``G``
    times them.

    The affine column of term k is ``P[k - 1] f / k``; ``f`` is the constant column times ``w``.
    """
    count, Na, _ = P.shape
    ng = G.shape[0]
    ak = P.copy()
    for k in range(1, count):
        col = np.dot(P[k - 1], f)
        for i in range(Na):
            ak[k, i, Na - 1] = col[i] / k
    gk = np.empty((count, ng, Na))
    for k in range(count):
        np.dot(G, ak[k], gk[k])
    return ak, gk


@njit(types.UniTuple(F2, 3)(F2, F2), cache=True, nogil=True, error_model="numpy")
def guard_tables(
    A: NDArray[np.float64], G: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:  # pragma: no cover - compiled
    """``|A|``, ``|G|`` and the guards with their rates as columns, ``[G; G A]^T`` (C order)."""
    ng = G.shape[0]
    GA = np.dot(G, A)
    both = np.empty((A.shape[0], 2 * ng))
    for g in range(ng):
        for j in range(A.shape[0]):
            both[j, g] = G[g, j]
            both[j, ng + g] = GA[g, j]
    return np.abs(A), np.abs(G), both


@njit(F2(types.int64[::1], F2, F2, F2), cache=True, nogil=True, error_model="numpy")
def guard_matrix(
    js: NDArray[np.int64], coef: NDArray[np.float64], D: NDArray[np.float64], force: NDArray[np.float64]
) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """Guard rows ``p d + r d' + s 1 + f F`` on ``[x, v, w, 1]``: row i of element ``js[i]`` with
    ``coef[i] = (p, r, s, f)``, deformations ``D`` (elements by bodies) and element force rows ``force``."""
    ng = js.shape[0]
    m, Na = force.shape
    n = D.shape[1]
    G = np.zeros((ng, Na))
    for i in range(ng):
        j = js[i]
        for b in range(n):
            G[i, b] = coef[i, 0] * D[j, b]
            G[i, n + b] = coef[i, 1] * D[j, b]
        G[i, Na - 1] = coef[i, 2]
        f = coef[i, 3]
        if f != 0.0:
            for a in range(Na):
                G[i, a] += f * force[j, a]
    return G


@njit(types.UniTuple(F2, 3)(F2, F2, F1, types.int64[::1], F2, F2), cache=True, nogil=True, error_model="numpy")
def linear_system(
    bc: NDArray[np.float64],
    D: NDArray[np.float64],
    minv: NDArray[np.float64],
    load_body: NDArray[np.int64],
    exG: NDArray[np.float64],
    S: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:  # pragma: no cover - compiled
    """State matrix on ``[x, v, w, 1]`` (affine column zero), element force rows and body forces ``Fz``.

    Element j's force is ``bc[j, 0] d_j + bc[j, 1] d_j'`` with ``d = D x``; load l acts on body
    ``load_body[l]`` as ``exG[l] w``, the exosystem follows ``w' = S w``. The accelerations are
    ``minv Fz`` (no element locked; with locked ones the caller projects them).
    """
    m, n = D.shape
    q = S.shape[0]
    Na = 2 * n + q + 1
    force = np.zeros((m, Na))
    for j in range(m):
        for b in range(n):
            force[j, b] = bc[j, 0] * D[j, b]
            force[j, n + b] = bc[j, 1] * D[j, b]
    Fz = np.zeros((n, Na))
    for b in range(n):
        for a in range(Na):
            acc = 0.0
            for j in range(m):
                acc -= D[j, b] * force[j, a]
            Fz[b, a] = acc
    for ld in range(load_body.shape[0]):
        for r in range(q):
            Fz[load_body[ld], 2 * n + r] += exG[ld, r]
    A = np.zeros((Na, Na))
    for b in range(n):
        A[b, n + b] = 1.0
        for a in range(Na):
            A[n + b, a] = minv[b] * Fz[b, a]
    for i in range(q):
        for r in range(q):
            A[2 * n + i, 2 * n + r] = S[i, r]
    return A, force, Fz
