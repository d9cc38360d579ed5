# SPDX-License-Identifier: BSD-3-Clause
"""Eigenvalues of small dense real matrices (numba kernels, compiled once and cached on disk).

Written from Golub & Van Loan, *Matrix Computations* (4th ed.): Householder reduction to upper Hessenberg
form (Alg. 7.4.2), then the Francis double-shift QR step (Alg. 7.5.1) on the unreduced trailing block,
deflating where a subdiagonal entry is negligible, solving 2 x 2 diagonal blocks in closed form and taking
the exceptional shift of Martin, Peters & Wilkinson (1970) after every ten steps without a deflation.
Balancing is by powers of two, as in Parlett & Reinsch (1969) and the method LAPACK's ``dgebal`` documents.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numpy.typing import NDArray

from .types import F1, F2

Array = NDArray[np.float64]


_UNIT_ROUNDOFF = 2.0**-53
_STEPS_PER_EIGENVALUE = 30  # QR steps allowed per eigenvalue, pooled over the matrix
_EXCEPTIONAL_EVERY = 10  # steps without a deflation after which the shift is an exceptional one
_BALANCE_GAIN = 0.95  # a scaling is taken only where it cuts a row and column's norm sum by 5 %
_BALANCE_SWEEPS = 100
_MAX_SCALING = 2.0**499  # about 1.6e150


@njit(types.float64(types.float64, types.float64), cache=True, nogil=True, error_model="numpy")
def _scaling(col: float, row: float) -> float:  # pragma: no cover - compiled
    """The power of two ``f`` (``2**-499 <= f <= 2**499``) that brings ``(row / f) / (col f)`` into ``(1/2, 2]``."""
    f = 1.0
    while 2.0 * col * f * f < row and f < _MAX_SCALING:
        f *= 2.0
    while col * f * f >= 2.0 * row and f > 1.0 / _MAX_SCALING:
        f *= 0.5
    return f


@njit(types.void(F2, F1), cache=True, nogil=True, error_model="numpy")
def _balance_in_place(B: Array, d: Array) -> None:  # pragma: no cover - compiled
    """``B <- D^-1 B D`` for the power-of-two diagonal ``D`` that evens out ``B``'s row and column norms.

    Sweeps over the indices until none changes: index ``i``'s off-diagonal column and row 2-norms ``c``
    and ``r`` become ``c f`` and ``r / f`` with ``f`` the power of two closest to ``sqrt(r / c)``, where
    that cuts ``c + r`` by 5 % or more. ``d`` is multiplied by the diagonal applied. Powers of two make the
    similarity exact; a zero or non-finite row or column is left alone.
    """
    n = B.shape[0]
    for _sweep in range(_BALANCE_SWEEPS):
        changed = False
        for i in range(n):
            col = 0.0
            row = 0.0
            for j in range(n):
                if j != i:
                    col += B[j, i] * B[j, i]
                    row += B[i, j] * B[i, j]
            col, row = math.sqrt(col), math.sqrt(row)
            if not (0.0 < col < math.inf and 0.0 < row < math.inf):
                continue
            f = _scaling(col, row)
            g = 1.0 / f
            if col * f + row * g >= _BALANCE_GAIN * (col + row):
                continue
            d[i] *= f
            for j in range(n):
                B[i, j] *= g
                B[j, i] *= f
            changed = True
        if not changed:
            return


@njit(types.Tuple((F2, F1))(types.float64[:, :]), cache=True, nogil=True, error_model="numpy")
def balance(A: Array) -> tuple[Array, Array]:  # pragma: no cover - compiled
    """``(D^-1 A D, diag D)`` with ``D`` a diagonal of powers of two evening out row and column norms.

    An exact similarity (Parlett & Reinsch; LAPACK ``gebal`` without its permutations): eigenvalues of the
    balanced matrix, and its exponential scaled back, lose far fewer digits where the units of the states
    differ by many orders of magnitude.
    """
    n = A.shape[0]
    B = np.empty((n, n))
    B[:, :] = A
    d = np.ones(n)
    _balance_in_place(B, d)
    return B, d


@njit(types.void(F2, F1), cache=True, nogil=True, error_model="numpy")
def _hessenberg(H: Array, v: Array) -> None:  # pragma: no cover - compiled
    """Reduce ``H`` to upper Hessenberg form in place by Householder similarities (G & VL Alg. 7.4.2).

    Column ``k``'s entries below the subdiagonal are reflected onto the subdiagonal by ``P = I - beta v v^T``
    (``v[k + 1] = 1``, ``v[:k + 1]`` unused), applied as ``H <- P H P``; ``v`` (length n) is scratch.
    """
    n = H.shape[0]
    for k in range(n - 2):
        tail = 0.0
        for i in range(k + 2, n):
            tail += H[i, k] * H[i, k]
        if tail == 0.0:
            continue
        x0 = H[k + 1, k]
        alpha = -math.copysign(math.sqrt(x0 * x0 + tail), x0)
        u = x0 - alpha
        beta = -u / alpha  # 2 / (v^T v) for v = (x - alpha e_1) / u
        iu = 1.0 / u
        v[k + 1] = 1.0
        for i in range(k + 2, n):
            v[i] = H[i, k] * iu
            H[i, k] = 0.0
        H[k + 1, k] = alpha
        for j in range(k + 1, n):  # from the left, on rows k+1..
            s = 0.0
            for i in range(k + 1, n):
                s += v[i] * H[i, j]
            s *= beta
            for i in range(k + 1, n):
                H[i, j] -= s * v[i]
        for i in range(n):  # from the right, on columns k+1..
            s = 0.0
            for j in range(k + 1, n):
                s += H[i, j] * v[j]
            s *= beta
            for j in range(k + 1, n):
                H[i, j] -= s * v[j]


@njit(
    types.UniTuple(types.float64, 4)(types.float64, types.float64, types.float64),
    cache=True,
    nogil=True,
    error_model="numpy",
)
def _reflector(x: float, y: float, z: float) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """``(beta, v1, v2, alpha)`` with ``(I - beta v v^T) (x, y, z) = (alpha, 0, 0)`` for ``v = (1, v1, v2)``.

    ``beta = 0`` (no reflection) where ``y = z = 0``.
    """
    if y == 0.0 and z == 0.0:
        return 0.0, 0.0, 0.0, x
    alpha = -math.copysign(math.sqrt(x * x + y * y + z * z), x)
    u = x - alpha
    iu = 1.0 / u
    return -u / alpha, y * iu, z * iu, alpha


@njit(
    types.void(F2, types.int64, types.int64, types.float64, types.float64), cache=True, nogil=True, error_model="numpy"
)
def _francis_step(H: Array, lo: int, hi: int, tr: float, det: float) -> None:  # pragma: no cover - compiled
    """One implicit double-shift QR step (G & VL Alg. 7.5.1) on the unreduced block ``H[lo:hi+1, lo:hi+1]``.

    The shifts are the roots of ``z^2 - tr z + det``. The first column of ``(H - a I)(H - b I)`` fixes the
    first reflector; the bulge it makes is chased down the block by 3 x 3 reflectors and a last 2 x 2 one.
    Only the block is updated (the eigenvalues need no more), and the entries each reflector annihilates
    are set to zero rather than computed.
    """
    h00, h10 = H[lo, lo], H[lo + 1, lo]
    x = h00 * (h00 - tr) + H[lo, lo + 1] * h10 + det
    y = h10 * (h00 + H[lo + 1, lo + 1] - tr)
    z = h10 * H[lo + 2, lo + 1]
    scale = abs(x) + abs(y) + abs(z)
    if scale > 0.0:  # quadratic in the entries: keep its squares in range
        x, y, z = x / scale, y / scale, z / scale
    for k in range(lo, hi - 1):
        beta, v1, v2, alpha = _reflector(x, y, z)
        if k > lo:
            H[k, k - 1] = alpha
            H[k + 1, k - 1] = 0.0
            H[k + 2, k - 1] = 0.0
        if beta != 0.0:
            b1, b2 = beta * v1, beta * v2
            for j in range(k, hi + 1):
                s = H[k, j] + v1 * H[k + 1, j] + v2 * H[k + 2, j]
                H[k, j] -= beta * s
                H[k + 1, j] -= b1 * s
                H[k + 2, j] -= b2 * s
            for i in range(lo, min(k + 3, hi) + 1):
                s = H[i, k] + v1 * H[i, k + 1] + v2 * H[i, k + 2]
                H[i, k] -= beta * s
                H[i, k + 1] -= b1 * s
                H[i, k + 2] -= b2 * s
        x, y = H[k + 1, k], H[k + 2, k]
        if k + 3 <= hi:
            z = H[k + 3, k]
    k = hi - 1
    beta, v1, _v2, alpha = _reflector(x, y, 0.0)
    H[k, k - 1] = alpha
    H[hi, k - 1] = 0.0
    if beta != 0.0:
        b1 = beta * v1
        for j in range(k, hi + 1):
            s = H[k, j] + v1 * H[hi, j]
            H[k, j] -= beta * s
            H[hi, j] -= b1 * s
        for i in range(lo, hi + 1):
            s = H[i, k] + v1 * H[i, hi]
            H[i, k] -= beta * s
            H[i, hi] -= b1 * s


@njit(types.void(F2, types.int64, F1, F1), cache=True, nogil=True, error_model="numpy")
def _block_eigenvalues(H: Array, k: int, wr: Array, wi: Array) -> None:  # pragma: no cover - compiled
    """Eigenvalues of the 2 x 2 block ``H[k:k+2, k:k+2]`` into ``wr[k:k+2]``, ``wi[k:k+2]``.

    ``lam = d + m`` with ``m^2 - 2 p m - b c = 0``, ``p = (a - d) / 2``: a real pair takes the root of
    larger magnitude and the other from the product ``-b c`` (no cancellation); a complex pair is stored
    as exact conjugates, the positive imaginary part first.
    """
    a, b, c, d = H[k, k], H[k, k + 1], H[k + 1, k], H[k + 1, k + 1]
    p = 0.5 * (a - d)
    disc = p * p + b * c
    if disc >= 0.0:
        m = p + math.copysign(math.sqrt(disc), p)
        wr[k] = d + m
        wr[k + 1] = d - b * c / m if m != 0.0 else d
        wi[k] = wi[k + 1] = 0.0
    else:
        wr[k] = wr[k + 1] = 0.5 * (a + d)
        wi[k] = math.sqrt(-disc)
        wi[k + 1] = -wi[k]


@njit(types.int64(F2, types.int64, types.float64), cache=True, nogil=True, error_model="numpy")
def _split(H: Array, hi: int, norm: float) -> int:  # pragma: no cover - compiled
    """Top ``lo`` of the unreduced block ending at ``hi``: the last ``k <= hi`` whose subdiagonal entry is
    negligible (set to zero), else 0. Negligible is ``|h[k, k-1]| <= u (|h[k-1, k-1]| + |h[k, k]|)``,
    with ``norm`` in place of a zero sum."""
    for k in range(hi, 0, -1):
        near = abs(H[k - 1, k - 1]) + abs(H[k, k])
        if near == 0.0:
            near = norm
        if abs(H[k, k - 1]) <= _UNIT_ROUNDOFF * near:
            H[k, k - 1] = 0.0
            return k
    return 0


@njit(types.boolean(F2, F1, F1), cache=True, nogil=True, error_model="numpy")
def _hessenberg_qr(H: Array, wr: Array, wi: Array) -> bool:  # pragma: no cover - compiled
    """Eigenvalues of the upper Hessenberg ``H`` (destroyed) into ``wr`` and ``wi`` by Francis steps.

    Each eigenvalue, or 2 x 2 block of two, is stored where it deflates at the bottom of the active block.
    The shifts are the trailing 2 x 2 block's eigenvalues; every tenth step without a deflation takes
    instead the exceptional pair ``h + s (3 +- i sqrt 7) / 4`` (``h`` the last diagonal entry, ``s`` the
    last two subdiagonals' magnitudes). False, with the eigenvalues not found left as they were, once the
    steps exceed 30 per eigenvalue (``30 n`` in all, however they fall).
    """
    n = H.shape[0]
    norm = 0.0
    for i in range(n):
        for j in range(max(i - 1, 0), n):
            norm += abs(H[i, j])
    budget = _STEPS_PER_EIGENVALUE * n
    since = 0
    hi = n - 1
    while hi >= 0:
        lo = _split(H, hi, norm)
        if lo == hi:
            wr[hi], wi[hi] = H[hi, hi], 0.0
            hi -= 1
            since = 0
        elif lo == hi - 1:
            _block_eigenvalues(H, lo, wr, wi)
            hi -= 2
            since = 0
        elif budget == 0:
            return False
        else:
            budget -= 1
            since += 1
            p, q = H[hi - 1, hi - 1], H[hi, hi]
            if since % _EXCEPTIONAL_EVERY == 0:
                s = abs(H[hi, hi - 1]) + abs(H[hi - 1, hi - 2])
                tr, det = 2.0 * q + 1.5 * s, q * q + 1.5 * q * s + s * s
            else:
                tr, det = p + q, p * q - H[hi - 1, hi] * H[hi, hi - 1]
            _francis_step(H, lo, hi, tr, det)
    return True


@njit(
    types.void(types.float64[:, :, :], types.complex128[:, :], types.boolean[:]),
    cache=True,
    nogil=True,
    error_model="numpy",
)
def eigenvalues(A: Array, lam: NDArray[np.complex128], bad: NDArray[np.bool_]) -> None:  # pragma: no cover - compiled
    """Eigenvalues of each ``A[s]`` into ``lam[s]``; ``bad[s] = True`` where they are not all found.

    Balancing (``balance``), Householder reduction to Hessenberg form and Francis double-shift QR. A complex
    conjugate pair is stored adjacently as exact conjugates, the positive imaginary part first. A matrix
    with a non-finite entry, or whose QR iteration does not converge, is flagged, with NaN for the
    eigenvalues not found. ``bad`` is only ever set, never cleared.
    """
    S, N, _ = A.shape
    H = np.empty((N, N))
    d = np.empty(N)
    v = np.empty(N)
    wr = np.empty(N)
    wi = np.empty(N)
    for s in range(S):
        ok = True
        for i in range(N):
            for j in range(N):
                H[i, j] = A[s, i, j]
                ok = ok and math.isfinite(H[i, j])
        wr[:] = math.nan
        wi[:] = math.nan
        if ok:
            d[:] = 1.0
            _balance_in_place(H, d)
            _hessenberg(H, v)
            ok = _hessenberg_qr(H, wr, wi)
        if not ok:
            bad[s] = True
        for i in range(N):
            lam[s, i] = complex(wr[i], wi[i])
