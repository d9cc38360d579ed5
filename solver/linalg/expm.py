# SPDX-License-Identifier: BSD-3-Clause
"""Matrix exponentials (Pade [13/13], an exosystem's in closed form), propagation by repeated squaring and Van Loan's
integrals."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numpy.typing import NDArray

from .eigen import balance
from .types import F2, F3


@njit(types.void(F2, F2), cache=True, nogil=True)
def doubling(step: NDArray[np.float64], out: NDArray[np.float64]) -> None:  # pragma: no cover - compiled
    """Fill rows ``out[k] = out[0] @ step**k`` in O(log k) matrix products (``step`` is the transposed propagator)."""
    count = out.shape[0]
    filled = 1
    Q = step.copy()
    while filled < count:
        k = min(filled, count - filled)
        np.dot(out[:k], Q, out[filled : filled + k])
        filled += k
        if filled < count:
            Q = np.dot(Q, Q)


_PADE13 = (
    64764752532480000.0,
    32382376266240000.0,
    7771770303897600.0,
    1187353796428800.0,
    129060195264000.0,
    10559470521600.0,
    670442572800.0,
    33522128640.0,
    1323241920.0,
    40840800.0,
    960960.0,
    16380.0,
    182.0,
    1.0,
)


_THETA13 = 5.371920351148152


@njit(types.float64(F2), cache=True, nogil=True)
def _norm1(A: NDArray[np.float64]) -> float:  # pragma: no cover - compiled
    """Largest column sum of absolute values."""
    out = 0.0
    for j in range(A.shape[1]):
        col = 0.0
        for i in range(A.shape[0]):
            col += abs(A[i, j])
        out = max(out, col)
    return out


@njit(F2(F2), cache=True, nogil=True)
def expm(A: NDArray[np.float64]) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """Matrix exponential: Pade [13/13] with scaling and squaring (Higham 2005).

    Degree 13 after scaling to 1-norm <= theta_13 has a backward error below the unit roundoff for
    every matrix; Higham's lower degrees for small norms only save time.
    """
    n = A.shape[0]
    norm = _norm1(A)
    if not math.isfinite(norm):
        return np.full((n, n), np.nan)
    s = max(int(math.ceil(math.log2(norm / _THETA13))), 0) if norm > _THETA13 else 0
    X = A * (0.5**s)
    b = _PADE13
    eye = np.eye(n)
    X2 = np.dot(X, X)
    X4 = np.dot(X2, X2)
    X6 = np.dot(X4, X2)
    U = np.dot(X, np.dot(X6, b[13] * X6 + b[11] * X4 + b[9] * X2) + b[7] * X6 + b[5] * X4 + b[3] * X2 + b[1] * eye)
    V = np.dot(X6, b[12] * X6 + b[10] * X4 + b[8] * X2) + b[6] * X6 + b[4] * X4 + b[2] * X2 + b[0] * eye
    R = np.ascontiguousarray(np.linalg.solve(V - U, V + U))
    for _ in range(s):
        R = np.dot(R, R)
    return R


@njit(F2(F2, types.float64), cache=True, nogil=True)
def exo_exp(S: NDArray[np.float64], tau: float) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """``expm(S tau)`` of an exosystem: 2x2 blocks ``[[0, a], [b, 0]]`` (a ramp or a rotation), in closed form."""
    q = S.shape[0]
    out = np.zeros((q, q))
    for i in range(0, q, 2):
        a, b = S[i, i + 1], S[i + 1, i]
        if a * b < 0:
            w = math.sqrt(-a * b)
            c, s = math.cos(w * tau), math.sin(w * tau)
            out[i, i], out[i, i + 1], out[i + 1, i], out[i + 1, i + 1] = c, a * s / w, b * s / w, c
        else:
            out[i, i], out[i, i + 1], out[i + 1, i], out[i + 1, i + 1] = 1.0, a * tau, b * tau, 1.0
    return out


@njit(types.float64[:, :, :, ::1](F2, F3, types.float64), cache=True, nogil=True)
def van_loan_blocks(
    A: NDArray[np.float64], Q: NDArray[np.float64], tau: float
) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """The blocks ``E[n:, n:]`` and ``E[:n, n:]`` of ``E = expm([[-A^T, Q[m]], [0, A]] tau)`` for every m: Van Loan's
    integral is ``int_0^tau expm(A s).T Q[m] expm(A s) ds = E[n:, n:].T E[:n, n:]``.

    Each exponential is taken through an exact balancing similarity: the blocks pair ``-A^T`` with ``A``, whose
    scales differ most (at h = 3.7 ms on the paper's model: 4e-14 of the integral instead of 2e-10 unbalanced).
    """
    n = A.shape[0]
    out = np.empty((Q.shape[0], 2, n, n))
    H = np.zeros((2 * n, 2 * n))
    for m in range(Q.shape[0]):
        H[:n, :n] = -A.T * tau
        H[:n, n:] = Q[m] * tau
        H[n:, n:] = A * tau
        B, d = balance(H)
        E = expm(B)
        for i in range(n):
            for j in range(n):
                out[m, 0, i, j] = d[n + i] * E[n + i, n + j] / d[n + j]
                out[m, 1, i, j] = d[i] * E[i, n + j] / d[n + j]
    return out
