# SPDX-License-Identifier: BSD-3-Clause
"""Eigenvalues of small dense matrices: balancing, Hessenberg reduction and double-shift QR (compiled)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numpy.typing import NDArray

from .types import B1, C2, F1, F2, F3


@njit(types.Tuple((F2, F1))(F2), cache=True, nogil=True)
def balance(A: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:  # pragma: no cover - compiled
    """``(D^-1 A D, diag D)`` with D a diagonal of powers of two evening out row and column norms (LAPACK gebal).

    An exact similarity: the exponential of the balanced matrix, scaled back, is that of A with far
    fewer digits lost where the units of the states differ by many orders of magnitude.
    """
    n = A.shape[0]
    B = A.copy()
    d = np.ones(n)
    for _sweep in range(100):
        done = True
        for i in range(n):
            c = 0.0
            r = 0.0
            for j in range(n):
                if j != i:
                    c += B[j, i] * B[j, i]
                    r += B[i, j] * B[i, j]
            c, r = math.sqrt(c), math.sqrt(r)
            if c == 0.0 or r == 0.0:
                continue
            f = 1.0
            s = c + r
            g = r / 2.0
            while c < g and f < 1e150:
                f *= 2.0
                c *= 2.0
                r /= 2.0
                g /= 2.0
            g = c / 2.0
            while g >= r and f > 1e-150:
                f /= 2.0
                c /= 2.0
                g /= 2.0
                r *= 2.0
            if c + r >= 0.95 * s:
                continue
            d[i] *= f
            done = False
            for j in range(n):
                B[i, j] /= f
                B[j, i] *= f
        if done:
            break
    return B, d


# Numerical Recipes' hqr as one compiled loop (its deflation and shifts share state across iterations)
@njit(types.boolean(F2, types.float64[::1], types.float64[::1]), cache=True, nogil=True, error_model="numpy")
def _hqr(
    a: NDArray[np.float64], wr: NDArray[np.float64], wi: NDArray[np.float64]
) -> bool:  # pragma: no cover - compiled
    """Eigenvalues of the upper Hessenberg matrix ``a[1:, 1:]`` (1-based, destroyed) into ``wr``/``wi`` by the
    Francis double-shift QR algorithm (Numerical Recipes ``hqr``, exceptional shifts after 10 and 20
    iterations); a complex pair is stored with its positive imaginary part first. False if an
    eigenvalue took more than 30 iterations."""
    n = a.shape[0] - 1
    anorm = 0.0
    for i in range(1, n + 1):
        for j in range(max(i - 1, 1), n + 1):
            anorm += abs(a[i, j])
    nn = n
    t = 0.0
    p = q = r = x = y = z = w = 0.0
    while nn >= 1:
        its = 0
        while True:
            l = 1  # noqa: E741
            for ll in range(nn, 1, -1):
                s = abs(a[ll - 1, ll - 1]) + abs(a[ll, ll])
                if s == 0.0:
                    s = anorm
                if abs(a[ll, ll - 1]) + s == s:
                    a[ll, ll - 1] = 0.0
                    l = ll  # noqa: E741
                    break
            x = a[nn, nn]
            if l == nn:
                wr[nn] = x + t
                wi[nn] = 0.0
                nn -= 1
                break
            y = a[nn - 1, nn - 1]
            w = a[nn, nn - 1] * a[nn - 1, nn]
            if l == nn - 1:
                p = 0.5 * (y - x)
                q = p * p + w
                z = math.sqrt(abs(q))
                x += t
                if q >= 0.0:
                    z = p + math.copysign(z, p)
                    wr[nn - 1] = wr[nn] = x + z
                    if z != 0.0:
                        wr[nn] = x - w / z
                    wi[nn - 1] = wi[nn] = 0.0
                else:
                    wr[nn - 1] = wr[nn] = x + p
                    wi[nn - 1] = z
                    wi[nn] = -z
                nn -= 2
                break
            if its == 30:
                return False
            if its == 10 or its == 20:
                t += x
                for i in range(1, nn + 1):
                    a[i, i] -= x
                s = abs(a[nn, nn - 1]) + abs(a[nn - 1, nn - 2])
                x = y = 0.75 * s
                w = -0.4375 * s * s
            its += 1
            m = nn - 2
            while m >= l:
                z = a[m, m]
                r = x - z
                s = y - z
                p = (r * s - w) / a[m + 1, m] + a[m, m + 1]
                q = a[m + 1, m + 1] - z - r - s
                r = a[m + 2, m + 1]
                s = abs(p) + abs(q) + abs(r)
                p /= s
                q /= s
                r /= s
                if m == l:
                    break
                u = abs(a[m, m - 1]) * (abs(q) + abs(r))
                v = abs(p) * (abs(a[m - 1, m - 1]) + abs(z) + abs(a[m + 1, m + 1]))
                if u + v == v:
                    break
                m -= 1
            for i in range(m + 2, nn + 1):
                a[i, i - 2] = 0.0
                if i != m + 2:
                    a[i, i - 3] = 0.0
            for k in range(m, nn):
                if k != m:
                    p = a[k, k - 1]
                    q = a[k + 1, k - 1]
                    r = 0.0
                    if k != nn - 1:
                        r = a[k + 2, k - 1]
                    x = abs(p) + abs(q) + abs(r)
                    if x != 0.0:
                        p /= x
                        q /= x
                        r /= x
                s = math.copysign(math.sqrt(p * p + q * q + r * r), p)
                if s != 0.0:
                    if k == m:
                        if l != m:
                            a[k, k - 1] = -a[k, k - 1]
                    else:
                        a[k, k - 1] = -s * x
                    p += s
                    x = p / s
                    y = q / s
                    z = r / s
                    q /= p
                    r /= p
                    for j in range(k, nn + 1):
                        p = a[k, j] + q * a[k + 1, j]
                        if k != nn - 1:
                            p += r * a[k + 2, j]
                            a[k + 2, j] -= p * z
                        a[k + 1, j] -= p * y
                        a[k, j] -= p * x
                    mmin = nn if nn < k + 3 else k + 3
                    for i in range(l, mmin + 1):
                        p = x * a[i, k] + y * a[i, k + 1]
                        if k != nn - 1:
                            p += z * a[i, k + 2]
                            a[i, k + 2] -= p * r
                        a[i, k + 1] -= p * q
                        a[i, k] -= p
            if l >= nn - 1:
                break
    return True


@njit(types.void(F3, C2, B1), cache=True, nogil=True, error_model="numpy")
def eigenvalues(
    A: NDArray[np.float64], lam: NDArray[np.complex128], bad: NDArray[np.bool_]
) -> None:  # pragma: no cover - compiled
    """Eigenvalues of each ``A[s]``: balancing (``balance``), reduction to Hessenberg form by stabilised
    elementary similarities (Numerical Recipes ``elmhes``) and double-shift QR (``_hqr``); ``bad[s]`` where
    the QR iteration does not converge. For the 8 x 8 matrices of a four-body model this is about a
    third of the time of LAPACK's ``geev`` without vectors, most of which is call overhead."""
    S, N, _ = A.shape
    a = np.zeros((N + 1, N + 1))
    wr = np.zeros(N + 1)
    wi = np.zeros(N + 1)
    for s in range(S):
        B, _d = balance(np.ascontiguousarray(A[s]))
        for i in range(N):
            for j in range(N):
                a[i + 1, j + 1] = B[i, j]
        for m in range(2, N):
            x = 0.0
            i = m
            for j in range(m, N + 1):
                if abs(a[j, m - 1]) > abs(x):
                    x = a[j, m - 1]
                    i = j
            if i != m:
                for j in range(m - 1, N + 1):
                    a[i, j], a[m, j] = a[m, j], a[i, j]
                for j in range(1, N + 1):
                    a[j, i], a[j, m] = a[j, m], a[j, i]
            if x != 0.0:
                for i in range(m + 1, N + 1):
                    y = a[i, m - 1]
                    if y != 0.0:
                        y /= x
                        a[i, m - 1] = y
                        for j in range(m, N + 1):
                            a[i, j] -= y * a[m, j]
                        for j in range(1, N + 1):
                            a[j, m] += y * a[j, i]
        if not _hqr(a, wr, wi):
            bad[s] = True
        for i in range(N):
            lam[s, i] = complex(wr[i + 1], wi[i + 1])
