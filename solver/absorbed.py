# SPDX-License-Identifier: BSD-3-Clause
"""The largest value over a run of an integrated power, located between samples: the energy an element absorbs
(the integral of its force times its deformation rate) and the external work (the loads' power).

Each quantity is ``E(t) = E(t_k) + int_{t_k}^t P(z)``, with a power ``P`` that is a sum of products of two linear
functions of the exact state, integrated from a search point. A maximum lies where the power changes sign from +
to -: in a search step where it does so between the ends, or where the power's own derivative changes sign and the
turn dips below zero and back (or rises above zero and back). A step whose bound cannot beat the largest value at
the points is skipped. The turn is found by safeguarded secant steps and the crossings, all brackets of a span at
once, by safeguarded Newton steps, both on the state's Taylor series (``rho * width <= TAYLOR_RADIUS``); ``E``
there by 12-point Gauss-Legendre quadrature of the same series, exact to rounding.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np
from numpy.typing import NDArray

from .extrema import TAYLOR_RADIUS, taylor_degree

Array = NDArray[np.float64]
_GL_X, _GL_W = np.polynomial.legendre.leggauss(12)


@dataclass
class Power:
    """A power per quantity: ``sum over the pairs of quantity q of (a . z)(b . z)``, pairs as rows of ``a``, ``b``."""

    a: Array  # (P, Na)
    b: Array  # (P, Na)
    owner: Array  # (P,) int: the quantity of each pair
    count: int  # quantities
    _indicator: Array | None = None  # (count, P): which pairs sum to which quantity

    def at(self, Z: Array) -> Array:
        """The powers at states ``Z`` (len, Na): shape (count, len)."""
        return self._sum((Z @ self.a.T) * (Z @ self.b.T))

    def rate_at(self, Z: Array, A: Array) -> Array:
        """Their time derivatives at states ``Z`` of the system ``z' = A z``."""
        AZ = Z @ A.T
        return self._sum((AZ @ self.a.T) * (Z @ self.b.T) + (Z @ self.a.T) * (AZ @ self.b.T))

    def _sum(self, per_pair: Array) -> Array:
        if self._indicator is None:
            self._indicator = (self.owner[None, :] == np.arange(self.count)[:, None]).astype(float)
        return self._indicator @ per_pair.T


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


class _Series:
    """The Taylor coefficients ``A^j z / j!`` of the state at a span's point (made when first asked), and the
    states a step into it."""

    def __init__(self, span: Span, width: float) -> None:
        self.span = span
        self.degree = taylor_degree(span.rho * width) + 2
        self._terms: dict[int, Array] = {}

    def terms(self, k: int) -> Array:
        """Coefficients at point k, shape (p+1, Na)."""
        if k not in self._terms:
            out = np.empty((self.degree + 1, self.span.A.shape[0]))
            out[0] = self.span.S[:, k]
            for j in range(1, self.degree + 1):
                out[j] = self.span.A @ out[j - 1] / j
            self._terms[k] = out
        return self._terms[k]

    def states(self, k: int, tau: Array) -> Array:
        """States at ``tau`` after point k, shape (len, Na)."""
        return (tau[:, None] ** np.arange(self.degree + 1.0)[None, :]) @ self.terms(k)

    def value(self, q: int, k: int, tau: float, rate: bool = False) -> float:
        """Power q (or its rate) at ``tau`` after point k."""
        Z = self.states(k, np.array([tau]))
        return float((self.span.power.rate_at(Z, self.span.A) if rate else self.span.power.at(Z))[q, 0])

    def integral(self, q: int, k: int, tau: float) -> float:
        """``int_0^tau`` of power q from point k."""
        nodes = 0.5 * tau * (1 + _GL_X)
        return float(0.5 * tau * _GL_W @ self.span.power.at(self.states(k, nodes))[q])


def _root(f: Callable[[float], float], lo: float, hi: float) -> float:
    """The crossing of ``f`` from > 0 at ``lo`` to <= 0 at ``hi`` (secant steps kept inside the bracket, to
    rounding)."""
    f_lo, f_hi = f(lo), f(hi)
    for _ in range(200):
        mid = lo - f_lo * (hi - lo) / (f_hi - f_lo) if f_hi != f_lo else 0.5 * (lo + hi)
        if not lo < mid < hi:
            mid = 0.5 * (lo + hi)
        f_mid = f(mid)
        if f_mid > 0:
            lo, f_lo = mid, f_mid
        else:
            hi, f_hi = mid, f_mid
        if hi - lo <= 4e-16 * max(abs(hi), 1e-300) or f_mid == 0:
            break
    return hi if f_hi == 0 else 0.5 * (lo + hi)


def _fill(span: Span, series: _Series) -> None:
    """Unknown values at the points, integrated from the point before."""
    for k in np.nonzero(np.isnan(span.E).any(axis=0))[0]:
        width = float(span.ts[k] - span.ts[k - 1])
        for q in np.nonzero(np.isnan(span.E[:, k]))[0]:
            span.E[q, k] = span.E[q, k - 1] + (series.integral(int(q), int(k) - 1, width) if width > 0 else 0.0)


def _signed_rate(series: _Series, q: int, k: int, sign: float, tau: float) -> float:
    """``sign`` times the rate of power q at ``tau`` after point k."""
    return sign * series.value(q, k, tau, rate=True)


def _brackets(span: Span, series: _Series, best: Array) -> list[tuple[int, int, float, float]]:
    """(quantity, step, lo, hi) around every + to - crossing of a power inside a step that could beat ``best``."""
    Z = span.S.T
    p, dp = span.power.at(Z), span.power.rate_at(Z, span.A)
    widths = np.diff(span.ts)
    bound = span.E[:, :-1] + widths * np.maximum(np.abs(p[:, :-1]), np.abs(p[:, 1:]))
    live = (bound > best[:, None]) & (widths > 0)
    crossing = live & (p[:, :-1] > 0) & (p[:, 1:] <= 0)
    out = [(int(q), int(k), 0.0, float(widths[k])) for q, k in zip(*np.nonzero(crossing), strict=True)]
    # a power of one sign at both ends whose derivative changes sign inside may cross zero twice: a dip below
    # zero and back (the maximum at the first crossing) or a bump above it (the maximum at the second)
    dip = live & (p[:, :-1] > 0) & (p[:, 1:] > 0) & (dp[:, :-1] < 0) & (dp[:, 1:] > 0)
    bump = live & (p[:, :-1] <= 0) & (p[:, 1:] <= 0) & (dp[:, :-1] > 0) & (dp[:, 1:] < 0)
    for q, k in zip(*np.nonzero(dip | bump), strict=True):
        q, k = int(q), int(k)
        sign = -1.0 if dip[q, k] else 1.0
        turn = _root(partial(_signed_rate, series, q, k, sign), 0.0, float(widths[k]))
        value = series.value(q, k, turn)
        if dip[q, k] and value <= 0:
            out.append((q, k, 0.0, turn))
        elif bump[q, k] and value > 0:
            out.append((q, k, turn, float(widths[k])))
    return out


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
        series = _Series(span, width)
        _fill(span, series)
        k = np.argmax(span.E, axis=1)
        top = span.E[np.arange(nq), k]
        upd = top > best
        best[upd], when[upd] = top[upd], span.ts[k][upd]
        if span.rho * width > TAYLOR_RADIUS:
            continue
        found = _brackets(span, series, best)
        for c0 in range(0, len(found), _CHUNK):
            q, kk, lo, hi = (np.array(c) for c in zip(*found[c0 : c0 + _CHUNK], strict=True))
            batch = _Batch(span, series.degree, kk.astype(np.intp))
            tau = batch.crossings(q.astype(np.intp), lo.astype(float), hi.astype(float))
            values = span.E[q, kk] + batch.integrals(q.astype(np.intp), tau)
            for qq, k1, t1, v in zip(q, kk, tau, values, strict=True):
                if v > best[qq]:
                    best[qq], when[qq] = v, float(span.ts[k1] + t1)
    return best, when


_CHUNK = 4096  # brackets refined at once


class _Batch:
    """The Taylor series of the state at many points of a span at once, for brackets refined together."""

    def __init__(self, span: Span, degree: int, points: NDArray[np.intp]) -> None:
        self.span = span
        T = np.empty((degree + 1, span.A.shape[0], points.size))
        T[0] = span.S[:, points]
        for j in range(1, degree + 1):
            T[j] = span.A @ T[j - 1] / j
        self.T = T  # (p+1, Na, B)
        self.powers = np.arange(degree + 1.0)

    def states(self, tau: Array) -> Array:
        """States ``tau`` (B, m) after each point, by Horner's rule: shape (B, m, Na)."""
        Z = np.broadcast_to(self.T[-1][:, :, None], (*self.T.shape[1:], tau.shape[1])).copy()
        for j in range(self.T.shape[0] - 2, -1, -1):
            Z *= tau[None]
            Z += self.T[j][:, :, None]
        return Z.transpose(1, 2, 0)

    def crossings(self, q: NDArray[np.intp], lo: Array, hi: Array) -> Array:
        """Where power ``q[b]`` crosses from > 0 at ``lo`` to <= 0 at ``hi``: safeguarded Newton, to rounding."""
        tau = 0.5 * (lo + hi)
        power, cols = self.span.power, np.arange(q.size)
        for _ in range(100):
            Z = self.states(tau[:, None])[:, 0, :]
            f, df = power.at(Z)[q, cols], power.rate_at(Z, self.span.A)[q, cols]
            pos = f > 0
            lo, hi = np.where(pos, tau, lo), np.where(pos, hi, tau)
            with np.errstate(divide="ignore", invalid="ignore"):
                new = tau - f / df
            new = np.where((df != 0) & (lo <= new) & (new <= hi), new, 0.5 * (lo + hi))
            done = (np.abs(new - tau) <= 4e-16 * np.maximum(np.abs(hi), 1e-300)) | (f == 0)
            tau = np.where(f == 0, tau, new)
            if done.all():
                break
        return tau

    def integrals(self, q: NDArray[np.intp], tau: Array) -> Array:
        """``int_0^tau[b]`` of power ``q[b]`` from each point (12-point Gauss-Legendre)."""
        nodes = 0.5 * tau[:, None] * (1 + _GL_X[None, :])  # (B, 12)
        Z = self.states(nodes)  # (B, 12, Na)
        P = self.span.power.at(Z.reshape(-1, Z.shape[-1])).reshape(-1, tau.size, _GL_X.size)
        return 0.5 * tau * (P[q, np.arange(q.size)] @ _GL_W)


def values_at(spans: Sequence[Span], t: float) -> Array:
    """Every quantity at time ``t`` (after :func:`largest` has filled the spans' points)."""
    for span in spans:
        if span.ts[0] <= t <= span.ts[-1]:
            k = min(int(np.searchsorted(span.ts, t, side="right")) - 1, span.ts.size - 1)
            tau = float(t - span.ts[k])
            if tau == 0.0:
                return span.E[:, k].copy()
            series = _Series(span, tau)
            return np.array([span.E[q, k] + series.integral(q, k, tau) for q in range(span.E.shape[0])])
    raise ValueError(f"time {t} is outside the spans")
