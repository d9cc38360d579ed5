# SPDX-License-Identifier: BSD-3-Clause
"""Modal decomposition of a batch of scenarios (compiled): spectrum checks, eigenvectors, their inverse, the modal
coefficients of the initial state and of each load piece."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numpy.typing import NDArray

from ..linalg.types import B1, C2, C3, F1, F2, F3
from .scalar import cabs

_SHORT_RAMP = 1e-2  # |lambda| times a ramp piece's length below which modal sums cancel (see modal_piece)


@njit(types.void(C2, F1, B1), cache=True, nogil=True, error_model="numpy")
def spectrum_check(
    lam: NDArray[np.complex128], scale: NDArray[np.float64], bad: NDArray[np.bool_]
) -> None:  # pragma: no cover - compiled
    """Flag spectra with a zero or a repeated eigenvalue (a Jordan block modal sums cannot represent).

    LAPACK returns such a block split by about sqrt(eps) with a modest condition number, so the test is
    relative to ``scale = max |lam| + 1``, which is written too.
    """
    S, N = lam.shape
    for s in range(S):
        top = 0.0
        for i in range(N):
            top = max(top, cabs(lam[s, i]))
        sc = top + 1.0
        scale[s] = sc
        for i in range(N):
            if cabs(lam[s, i]) < 1e-7 * sc:
                bad[s] = True
            for j in range(i + 1, N):
                if cabs(lam[s, i] - lam[s, j]) < 1e-7 * sc:
                    bad[s] = True


@njit(types.void(C2, F2, F3, F3, C3), cache=True, nogil=True, error_model="numpy")
def modal_vectors(
    lam: NDArray[np.complex128],
    mass: NDArray[np.float64],
    K: NDArray[np.float64],
    C: NDArray[np.float64],
    V: NDArray[np.complex128],
) -> None:  # pragma: no cover - compiled
    """Unit eigenvectors of the first-order form of each scenario, from its second-order form.

    Column i of ``V`` is ``[phi; lam_i phi]`` scaled to unit norm, with ``phi`` spanning the null space of
    ``P = lam^2 diag(mass) + lam C + K`` (n x n): LU with complete pivoting leaves the vanishing pivot
    last, and back substitution with the last unknown set to 1 gives ``phi``. The second eigenvalue of a
    conjugate pair gets the conjugate vector, so that the pair's modal coefficients stay exact conjugates.
    (The left eigenvectors ``[(lam M + C) phi; M phi]`` would give ``V^-1`` without an inverse, but only
    as accurately as the vectors are biorthogonal: 4e-10 off on a stiff light body, where the inverse
    is good to 5e-14.)
    """
    S, N = lam.shape
    n = N // 2
    P = np.empty((n, n), np.complex128)
    pc = np.empty(n, np.int64)
    x = np.empty(n, np.complex128)
    for s in range(S):
        for i in range(N):
            la = lam[s, i]
            if i > 0 and la.imag < 0 and lam[s, i - 1] == la.conjugate():
                for r in range(N):
                    V[s, r, i] = V[s, r, i - 1].conjugate()
                continue
            for r in range(n):
                for c in range(n):
                    P[r, c] = la * C[s, r, c] + K[s, r, c]
                P[r, r] += la * la * mass[s, r]
            for c in range(n):
                pc[c] = c
            for k in range(n - 1):
                best, br, bc = -1.0, k, k
                for r in range(k, n):
                    for c in range(k, n):
                        a = P[r, c].real ** 2 + P[r, c].imag ** 2
                        if a > best:
                            best, br, bc = a, r, c
                if br != k:
                    for c in range(n):
                        P[k, c], P[br, c] = P[br, c], P[k, c]
                if bc != k:
                    for r in range(n):
                        P[r, k], P[r, bc] = P[r, bc], P[r, k]
                    pc[k], pc[bc] = pc[bc], pc[k]
                if best == 0:
                    continue
                inv = 1.0 / P[k, k]
                for r in range(k + 1, n):
                    f = P[r, k] * inv
                    for c in range(k + 1, n):
                        P[r, c] -= f * P[k, c]
            x[n - 1] = 1.0
            for k in range(n - 2, -1, -1):
                acc = 0j
                for c in range(k + 1, n):
                    acc += P[k, c] * x[c]
                x[k] = -acc / P[k, k] if P[k, k] != 0 else 0j
            nrm = 0.0
            for k in range(n):
                nrm += x[k].real ** 2 + x[k].imag ** 2
            nrm = 1.0 / math.sqrt(nrm * (1.0 + la.real**2 + la.imag**2))
            for k in range(n):
                ph = x[k] * nrm
                V[s, pc[k], i] = ph
                V[s, n + pc[k], i] = la * ph


@njit(types.void(C2, C3, C3, B1), cache=True, nogil=True, error_model="numpy")
def modal_inverse(
    lam: NDArray[np.complex128], V: NDArray[np.complex128], Vinv: NDArray[np.complex128], bad: NDArray[np.bool_]
) -> None:  # pragma: no cover - compiled
    """``Vinv = V^-1`` through the real form ``W = V P^-1`` (LU with partial pivoting, real arithmetic).

    ``V``'s columns come as ``modal_vectors`` writes them: a real eigenvalue's vector is real and a
    conjugate pair's second vector is the first one's conjugate, so ``W`` holds ``v`` for the first
    and ``Re v``, ``Im v`` for a pair, and the pair's rows of ``V^-1`` are ``(w_1 -+ i w_2) / 2`` from
    rows ``w_1, w_2`` of ``W^-1``. ``W`` has ``V``'s condition number. Scenarios already ``bad`` are left
    alone; an exactly singular ``W`` gives NaN (``modal_start`` then flags the scenario).
    """
    S, N = lam.shape
    W = np.empty((N, N))
    X = np.empty((N, N))
    piv = np.empty(N, np.int64)
    pair = np.empty(N, np.bool_)  # column i is the second of a conjugate pair
    for s in range(S):
        if bad[s]:
            continue
        for i in range(N):
            pair[i] = i > 0 and lam[s, i].imag < 0 and lam[s, i - 1] == lam[s, i].conjugate()
        for i in range(N):
            # a complex eigenvalue without its exact conjugate beside it has no real form (nor does search
            # represent it)
            if lam[s, i].imag != 0 and not pair[i] and not (i + 1 < N and pair[i + 1]):
                bad[s] = True
        if bad[s]:
            continue
        for r in range(N):
            for i in range(N):
                W[r, i] = V[s, r, i - 1].imag if pair[i] else V[s, r, i].real
        singular = False
        for k in range(N):
            p, best = k, abs(W[k, k])
            for r in range(k + 1, N):
                if abs(W[r, k]) > best:
                    p, best = r, abs(W[r, k])
            piv[k] = p
            if best == 0:
                singular = True
                break
            if p != k:
                for c in range(N):
                    W[k, c], W[p, c] = W[p, c], W[k, c]
            inv = 1.0 / W[k, k]
            for r in range(k + 1, N):
                f = W[r, k] * inv
                W[r, k] = f
                for c in range(k + 1, N):
                    W[r, c] -= f * W[k, c]
        if singular:
            for r in range(N):
                for c in range(N):
                    Vinv[s, r, c] = complex(math.nan, math.nan)
            continue
        # W^-1 column by column: P W = L U, so W^-1 e_j solves L U x = P e_j
        for j in range(N):
            for r in range(N):
                X[r, j] = 1.0 if r == j else 0.0
        for k in range(N):
            p = piv[k]
            if p != k:
                for j in range(N):
                    X[k, j], X[p, j] = X[p, j], X[k, j]
        for k in range(N):
            for r in range(k + 1, N):
                f = W[r, k]
                if f != 0:
                    for j in range(N):
                        X[r, j] -= f * X[k, j]
        for k in range(N - 1, -1, -1):
            inv = 1.0 / W[k, k]
            for j in range(N):
                acc = X[k, j]
                for c in range(k + 1, N):
                    acc -= W[k, c] * X[c, j]
                X[k, j] = acc * inv
        for i in range(N):
            if pair[i]:
                for c in range(N):
                    a, b = 0.5 * X[i - 1, c], 0.5 * X[i, c]
                    Vinv[s, i - 1, c] = complex(a, -b)
                    Vinv[s, i, c] = complex(a, b)
            elif not (i + 1 < N and pair[i + 1]):
                for c in range(N):
                    Vinv[s, i, c] = X[i, c]


@njit(types.void(C3, F3, F2, types.float64, C3, C2, B1), cache=True, nogil=True, error_model="numpy")
def modal_start(
    Vinv: NDArray[np.complex128],
    Bn: NDArray[np.float64],
    z0: NDArray[np.float64],
    cond_limit: float,
    beta: NDArray[np.complex128],
    q: NDArray[np.complex128],
    bad: NDArray[np.bool_],
) -> None:  # pragma: no cover - compiled
    """Modal load and initial-state coefficients ``beta = Vinv[:, n:] Bn``, ``q = Vinv z0``.

    A scenario whose Frobenius condition number ``sqrt(N) ||Vinv||_F`` (the eigenvectors have unit
    norm, so ``||V||_F = sqrt(N)``; never below the 2-norm one) is over ``cond_limit`` or not finite
    becomes ``bad``.
    """
    S, N, _ = Vinv.shape
    n, L = Bn.shape[1], Bn.shape[2]
    for s in range(S):
        fro = 0.0
        for i in range(N):
            for j in range(N):
                z = Vinv[s, i, j]
                fro += z.real * z.real + z.imag * z.imag
        cond = math.sqrt(N) * math.sqrt(fro)
        if not (cond <= cond_limit):
            bad[s] = True
        for i in range(N):
            for ld in range(L):
                acc = 0j
                for j in range(n):
                    acc += Vinv[s, i, n + j] * Bn[s, j, ld]
                beta[s, i, ld] = acc
            acc = 0j
            for j in range(N):
                acc += Vinv[s, i, j] * z0[s, j]
            q[s, i] = acc


# numba kernel: every scenario's arrays flat (one call per piece for a whole chunk), its outputs preallocated
@njit(
    types.void(
        C2,
        C3,
        C3,
        C3,
        C2,
        C2,
        C3,
        F2,
        F2,
        F1,
        F1,
        types.boolean,
        types.boolean,
        types.int64[::1],
        types.int64[::1],
        types.int64[::1],
        types.int64[::1],
        C2,
        C3,
        F2,
        F2,
        B1,
    ),
    cache=True,
    nogil=True,
    error_model="numpy",
)
def modal_piece(
    lam: NDArray[np.complex128],
    V: NDArray[np.complex128],
    Vinv: NDArray[np.complex128],
    beta: NDArray[np.complex128],
    q: NDArray[np.complex128],
    nu: NDArray[np.complex128],
    g: NDArray[np.complex128],
    p0: NDArray[np.float64],
    p1: NDArray[np.float64],
    length: NDArray[np.float64],
    scale: NDArray[np.float64],
    poly: bool,
    advance: bool,
    base: NDArray[np.int64],
    power: NDArray[np.int64],
    cst_at: NDArray[np.int64],
    lin_at: NDArray[np.int64],
    mu: NDArray[np.complex128],
    coef: NDArray[np.complex128],
    cst: NDArray[np.float64],
    lin: NDArray[np.float64],
    bad: NDArray[np.bool_],
) -> None:  # pragma: no cover - compiled
    """One load piece of every scenario as exponential sums for :func:`search`, and the state at its end.

    On the piece the load is ``Re(sum_r g[:, r] e^{nu_r t}) + p0 + p1 t``; the state is
    ``z(t) = Re(V (qh e^{lam t} + qr e^{nu t} + a0 + a1 t))`` with ``q`` the modal state at its start.
    Row j of ``coef`` is state row ``base[j]`` times ``mu**power[j]`` term by term (a derivative of the
    velocity rows through ``A V = V diag(lam)``, which keeps the rounding of ``M^-1 K x + M^-1 C v`` out
    of small accelerations); ``cst``/``lin`` pick the polynomial part (``[Re V a0, Re V a1, 0]``).
    Forcing at an eigenvalue (resonance) or a polynomial load on a zero eigenvalue makes a scenario
    ``bad``, and so does a ramp on a piece shorter than ``_SHORT_RAMP / |lam|`` of a mode it loads: the
    ramp's particular solution (``P1 / lam**2``) and the modal response cancel there, and the peaks lose
    ``1e-15 / (|lam| length)**2`` of their scale. With ``advance``, ``q`` becomes the modal state at the
    piece's end.
    """
    S, N = lam.shape
    R = nu.shape[1]
    Ld = beta.shape[2]
    J = base.shape[0]
    qr = np.empty((N, R), np.complex128)
    qh = np.empty(N, np.complex128)
    a0 = np.empty(N, np.complex128)
    a1 = np.empty(N, np.complex128)
    poly_terms = np.empty(2 * N + 1)
    pw = np.empty((4, N + R), np.complex128)
    vq = np.empty((N, R), np.complex128)
    w = np.empty(N, np.complex128)
    zL = np.empty(N)
    for s in range(S):
        if bad[s]:
            continue
        sc = scale[s]
        for i in range(N):
            P0 = 0j
            P1 = 0j
            for ld in range(Ld):
                P0 += beta[s, i, ld] * p0[s, ld]
                P1 += beta[s, i, ld] * p1[s, ld]
            la = lam[s, i]
            if poly:
                if cabs(la) < 1e-9 * sc or (P1 != 0 and cabs(la) * length[s] < _SHORT_RAMP):
                    bad[s] = True
                a1[i] = -P1 / la
                a0[i] = -P0 / la - P1 / (la * la)
            else:
                a1[i] = 0j
                a0[i] = 0j
            tot = 0j
            for r in range(R):
                den = nu[s, r] - la
                if cabs(den) < 1e-6 * sc:
                    bad[s] = True
                acc = 0j
                for ld in range(Ld):
                    acc += beta[s, i, ld] * g[s, ld, r]
                qr[i, r] = acc / den
                tot += qr[i, r]
            qh[i] = q[s, i] - tot - a0[i]
        if bad[s]:
            continue
        for k in range(N):
            mu[s, k] = lam[s, k]
        for r in range(R):
            mu[s, N + r] = nu[s, r]
        for b in range(N):
            z0 = 0j
            z1 = 0j
            for i in range(N):
                z0 += V[s, b, i] * a0[i]
                z1 += V[s, b, i] * a1[i]
            poly_terms[b] = z0.real
            poly_terms[N + b] = z1.real
        poly_terms[2 * N] = 0.0
        # the exponents' powers 0..3 and each state row's load terms, shared by the rows built on them
        for k in range(N):
            m = lam[s, k]
            pw[0, k] = 1.0
            pw[1, k] = m
            pw[2, k] = m * m
            pw[3, k] = m * m * m
        for r in range(R):
            m = nu[s, r]
            pw[0, N + r] = 1.0
            pw[1, N + r] = m
            pw[2, N + r] = m * m
            pw[3, N + r] = m * m * m
        for b in range(N):
            for r in range(R):
                acc = 0j
                for i in range(N):
                    acc += V[s, b, i] * qr[i, r]
                vq[b, r] = acc
        for j in range(J):
            b = base[j]
            p = power[j]
            for k in range(N):
                coef[s, j, k] = V[s, b, k] * qh[k] * pw[p, k]
            for r in range(R):
                coef[s, j, N + r] = vq[b, r] * pw[p, N + r]
            cst[s, j] = poly_terms[cst_at[j]]
            lin[s, j] = poly_terms[lin_at[j]]
        if advance:
            Lp = length[s]
            for i in range(N):
                acc = qh[i] * np.exp(lam[s, i] * Lp) + a0[i] + a1[i] * Lp
                for r in range(R):
                    acc += qr[i, r] * np.exp(nu[s, r] * Lp)
                w[i] = acc
            for b in range(N):
                acc = 0j
                for i in range(N):
                    acc += V[s, b, i] * w[i]
                zL[b] = acc.real
            for i in range(N):
                acc = 0j
                for b in range(N):
                    acc += Vinv[s, i, b] * zL[b]
                q[s, i] = acc
