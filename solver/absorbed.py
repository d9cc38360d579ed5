# SPDX-License-Identifier: BSD-3-Clause
"""The largest value over a run of an integrated power, located between samples: the energy an element absorbs
(the integral of its force times its deformation rate) and the external work (the loads' power).

Each quantity is ``E(t) = E(t_k) + int_{t_k}^t P(z)``, with a power ``P`` that is a sum of products of two linear
functions of the exact state, integrated from a search point. A maximum lies where the power changes sign from +
to -: in a search step where it does so between the ends, or where the power's own derivative changes sign and the
turn dips below zero and back (or rises above zero and back). A step whose bound cannot beat the largest value at
the points is skipped. The turn and the crossing are found by safeguarded secant steps on the state's Taylor
series (``rho * width <= TAYLOR_RADIUS``), and ``E`` there by 12-point Gauss-Legendre quadrature of the same
series, exact to rounding. The steps' refinements and integrals run compiled (:func:`refine_steps`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit, types
from numpy.typing import NDArray

from .extrema import TAYLOR_RADIUS, taylor_degree
from .linalg.types import F1, F2

Array = NDArray[np.float64]
Ints = NDArray[np.int64]
I1 = types.int64[::1]
I2 = types.int64[:, ::1]
_GL_X, _GL_W = np.polynomial.legendre.leggauss(12)

# what :func:`refine_steps` does in a step: the crossing of the power from + to - anywhere in it, the crossing
# before a dip of the power below zero, the crossing after a bump above it, or only the integral over the step
CROSSING, DIP, BUMP, INTEGRAL = 0, 1, 2, 3


@dataclass
class Power:
    """A power per quantity: ``sum over the pairs of quantity q of (a . z)(b . z)``, pairs as rows of ``a``, ``b``."""

    a: Array  # (P, Na)
    b: Array  # (P, Na)
    owner: Array  # (P,) int: the quantity of each pair
    count: int  # quantities


@dataclass
class Span:
    """A stretch of exact solution between search points: ``z(t) = expm(A (t - ts[k])) S[:, k]`` on step k.

    ``E`` holds the quantities at the points, NaN where unknown (integrated from the left).
    """

    A: Array  # (Na, Na)
    ts: Array  # (K,)
    S: Array  # (Na, K)
    E: Array  # (count, K)
    power: Power
    rho: float


@njit(types.float64(F2, F2, types.float64, types.boolean), cache=True, nogil=True, error_model="numpy")
def _power(al: Array, be: Array, tau: float, rate: bool) -> float:  # pragma: no cover - compiled
    """``sum_i al_i(tau) be_i(tau)`` (or its derivative), rows of Taylor coefficients in ``tau`` by Horner's rule."""
    out = 0.0
    for i in range(al.shape[0]):
        x = y = dx = dy = 0.0
        for j in range(al.shape[1] - 1, -1, -1):
            dx, dy = dx * tau + x, dy * tau + y
            x, y = x * tau + al[i, j], y * tau + be[i, j]
        out += dx * y + x * dy if rate else x * y
    return out


@njit(
    types.float64(F2, F2, types.float64, types.float64, types.float64, types.boolean),
    cache=True,
    nogil=True,
    error_model="numpy",
)
def _root(al: Array, be: Array, sign: float, lo: float, hi: float, rate: bool) -> float:  # pragma: no cover
    """The crossing of ``sign`` times the power (or its rate) from > 0 at ``lo`` to <= 0 at ``hi`` (secant steps kept
    inside the bracket, to rounding)."""
    f_lo, f_hi = sign * _power(al, be, lo, rate), sign * _power(al, be, hi, rate)
    for _ in range(200):
        mid = lo - f_lo * (hi - lo) / (f_hi - f_lo) if f_hi != f_lo else 0.5 * (lo + hi)
        if not lo < mid < hi:
            mid = 0.5 * (lo + hi)
        f_mid = sign * _power(al, be, mid, rate)
        if f_mid > 0:
            lo, f_lo = mid, f_mid
        else:
            hi, f_hi = mid, f_mid
        if hi - lo <= 4e-16 * max(abs(hi), 1e-300) or f_mid == 0:
            break
    return hi if f_hi == 0 else 0.5 * (lo + hi)


@njit(types.float64(F2, F2, types.float64), cache=True, nogil=True, error_model="numpy")
def _integral(al: Array, be: Array, tau: float) -> float:  # pragma: no cover - compiled
    """``int_0^tau`` of the power, by Gauss-Legendre."""
    out = 0.0
    for i in range(_GL_X.size):
        out += _GL_W[i] * _power(al, be, 0.5 * tau * (1 + _GL_X[i]), False)
    return 0.5 * tau * out


@njit(types.void(F2, F1, F2, F2, types.int64, F2, F2), cache=True, nogil=True, error_model="numpy")
def _coefficients(
    A: Array, z: Array, a: Array, b: Array, q: int, al: Array, be: Array
) -> None:  # pragma: no cover - compiled
    """Rows ``a . A^j z / j!`` and ``b . A^j z / j!`` (j <= p) of the pairs of quantity ``q`` (``a[:, 0]`` holds
    the owners, ``a[:, 1:]`` the rows); ``al``, ``be`` are (pairs of q, p + 1)."""
    na, p = A.shape[0], al.shape[1] - 1
    w = z.copy()
    nxt = np.empty(na)
    for j in range(p + 1):
        if j:
            for i in range(na):
                acc = 0.0
                for m in range(na):
                    acc += A[i, m] * w[m]
                nxt[i] = acc / j
            w[:] = nxt
        r = 0
        for i in range(a.shape[0]):
            if a[i, 0] == q:
                x = y = 0.0
                for m in range(na):
                    x += a[i, m + 1] * w[m]
                    y += b[i, m + 1] * w[m]
                al[r, j], be[r, j] = x, y
                r += 1


@njit(types.void(F2, F2, F2, F2, I2, F1, types.int64, F2), cache=True, nogil=True, error_model="numpy")
def refine_steps(
    A: Array, S: Array, a: Array, b: Array, items: Ints, widths: Array, p: int, out: Array
) -> None:  # pragma: no cover - compiled
    """Per item i (quantity ``q``, point ``k``, kind: the columns of ``items``): in the step of width ``widths[i]``
    from point k, the crossing of q's power that the kind asks (NaN where a dip or bump does not cross zero; the
    width for ``INTEGRAL``) into ``out[0, i]`` and the power's integral up to it into ``out[1, i]``, on the
    degree-``p`` Taylor series. ``a``, ``b`` as in :func:`_coefficients`."""
    for i in range(items.shape[1]):
        q, k, kind = items[0, i], items[1, i], items[2, i]
        pairs = 0
        for r in range(a.shape[0]):
            pairs += a[r, 0] == q
        al, be = np.empty((pairs, p + 1)), np.empty((pairs, p + 1))
        _coefficients(A, np.ascontiguousarray(S[:, k]), a, b, q, al, be)
        w, t = widths[i], math.nan
        if kind == CROSSING:
            t = _root(al, be, 1.0, 0.0, w, False)
        elif kind == DIP:
            turn = _root(al, be, -1.0, 0.0, w, True)
            if _power(al, be, turn, False) <= 0:
                t = _root(al, be, 1.0, 0.0, turn, False)
        elif kind == BUMP:
            turn = _root(al, be, 1.0, 0.0, w, True)
            if _power(al, be, turn, False) > 0:
                t = _root(al, be, 1.0, turn, w, False)
        else:
            t = w
        out[0, i] = t
        out[1, i] = _integral(al, be, t) if t == t else math.nan


def _tagged(power: Power) -> tuple[Array, Array]:
    """The power's rows with their owners in front (the layout of :func:`refine_steps`)."""
    owner = power.owner.astype(float)[:, None]
    return np.ascontiguousarray(np.hstack([owner, power.a])), np.ascontiguousarray(np.hstack([owner, power.b]))


def _refine(span: Span, p: int, qs: Ints, ks: Ints, kinds: Ints, widths: Array) -> tuple[Array, Array]:
    """:func:`refine_steps` on a span: (crossing times after their points, integrals up to them)."""
    a, b = _tagged(span.power)
    out = np.empty((2, qs.size))
    refine_steps(
        np.ascontiguousarray(span.A, dtype=float),
        np.ascontiguousarray(span.S, dtype=float),
        a,
        b,
        np.ascontiguousarray(np.vstack([qs, ks, kinds]), dtype=np.int64),
        np.ascontiguousarray(widths, dtype=float),
        p,
        out,
    )
    return out[0], out[1]


def _fill(span: Span, p: int) -> None:
    """Unknown values at the points, integrated from the point before."""
    qs, ks = np.nonzero(np.isnan(span.E[:, 1:]))
    if qs.size == 0:
        return
    widths = np.diff(span.ts)[ks]
    _, ints = _refine(span, p, qs, ks, np.full(qs.size, INTEGRAL), widths)
    ints[widths <= 0] = 0.0
    step = np.zeros_like(span.E)
    step[qs, ks + 1] = ints
    # a run of unknown points sums its steps from the last known one
    for k in np.unique(ks + 1):
        unknown = np.isnan(span.E[:, k])
        span.E[unknown, k] = span.E[unknown, k - 1] + step[unknown, k]


@njit(types.UniTuple(I1, 3)(F2, I1, F1, F2, F1), cache=True, nogil=True, error_model="numpy")
def step_candidates(
    Y: Array, owner: Ints, ts: Array, E: Array, best: Array
) -> tuple[Ints, Ints, Ints]:  # pragma: no cover - compiled
    """(quantities, steps, kinds) of every + to - crossing of a power inside a step whose bound could beat ``best``:
    the crossings, then the dips and bumps, each by quantity and step. Row k of ``Y`` holds, at point k, the
    pairs' ``a . z``, ``b . z``, ``a . A z`` and ``b . A z`` one after the other (pair i of quantity ``owner[i]``)."""
    K, P = Y.shape[0], owner.size
    nq = E.shape[0]
    pw, dpw = np.zeros((nq, K)), np.zeros((nq, K))
    for k in range(K):
        for r in range(P):
            x, y, dx, dy = Y[k, r], Y[k, P + r], Y[k, 2 * P + r], Y[k, 3 * P + r]
            pw[owner[r], k] += x * y
            dpw[owner[r], k] += dx * y + x * dy
    out = np.empty((3, 2 * nq * K), np.int64)
    n = 0
    for dips in (False, True):
        for q in range(nq):
            for k in range(K - 1):
                w = ts[k + 1] - ts[k]
                p0, p1 = pw[q, k], pw[q, k + 1]
                if not (w > 0 and E[q, k] + w * max(abs(p0), abs(p1)) > best[q]):
                    continue
                kind = -1
                if not dips:
                    kind = CROSSING if p0 > 0 and p1 <= 0 else -1
                # a power of one sign at both ends whose derivative changes sign inside may cross zero twice: a dip
                # below zero and back (the maximum at the first crossing) or a bump above it (at the second)
                elif p0 > 0 and p1 > 0 and dpw[q, k] < 0 and dpw[q, k + 1] > 0:
                    kind = DIP
                elif p0 <= 0 and p1 <= 0 and dpw[q, k] > 0 and dpw[q, k + 1] < 0:
                    kind = BUMP
                if kind >= 0:
                    out[0, n], out[1, n], out[2, n] = q, k, kind
                    n += 1
    return out[0, :n].copy(), out[1, :n].copy(), out[2, :n].copy()


def largest(spans: Sequence[Span]) -> tuple[Array, Array]:
    """The largest value of every quantity over the spans and its time: (values, times).

    A span's first point must be known, or carried from the end of the span before (the quantities are
    continuous). A span whose steps are too wide for the Taylor series (a search grid at its size cap) keeps the
    largest value at its points.
    """
    nq = spans[0].E.shape[0]
    best, when = np.full(nq, -np.inf), np.zeros(nq)
    previous: Span | None = None
    for span in spans:
        if previous is not None:
            unknown = np.isnan(span.E[:, 0])
            span.E[unknown, 0] = previous.E[unknown, -1]
        previous = span
        width = float(np.diff(span.ts).max(initial=0.0))
        p = taylor_degree(span.rho * width) + 2
        _fill(span, p)
        k = np.argmax(span.E, axis=1)
        top = span.E[np.arange(nq), k]
        upd = top > best
        best[upd], when[upd] = top[upd], span.ts[k][upd]
        if span.rho * width > TAYLOR_RADIUS:
            continue
        pw = span.power
        rows = np.vstack([pw.a, pw.b, pw.a @ span.A, pw.b @ span.A])
        qs, ks, kinds = step_candidates(
            np.ascontiguousarray(span.S.T @ rows.T),
            np.ascontiguousarray(pw.owner, dtype=np.int64),
            np.ascontiguousarray(span.ts, dtype=float),
            np.ascontiguousarray(span.E, dtype=float),
            best,
        )
        if qs.size == 0:
            continue
        tau, ints = _refine(span, p, qs, ks, kinds, np.diff(span.ts)[ks])
        for q, kk, t, integral in zip(qs, ks, tau, ints, strict=True):
            value = span.E[q, kk] + integral
            if t == t and value > best[q]:
                best[q], when[q] = value, float(span.ts[kk] + t)
    return best, when


def values_at(spans: Sequence[Span], t: float) -> Array:
    """Every quantity at time ``t`` (after :func:`largest` has filled the spans' points)."""
    for span in spans:
        if span.ts[0] <= t <= span.ts[-1]:
            k = min(int(np.searchsorted(span.ts, t, side="right")) - 1, span.ts.size - 1)
            tau = float(t - span.ts[k])
            if tau == 0.0:
                return span.E[:, k].copy()
            nq = span.E.shape[0]
            qs = np.arange(nq)
            _, ints = _refine(
                span, taylor_degree(span.rho * tau) + 2, qs, np.full(nq, k), np.full(nq, INTEGRAL), np.full(nq, tau)
            )
            return np.asarray(span.E[:, k] + ints)
    raise ValueError(f"time {t} is outside the spans")
