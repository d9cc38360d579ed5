# SPDX-License-Identifier: BSD-3-Clause
"""Independent closed-form response of a single-degree-of-freedom oscillator to piecewise pulses.

Particular solution plus homogeneous solution from the characteristic roots, segment by segment;
nothing here shares code with the solver.
"""

from __future__ import annotations

import cmath
import math

import numpy as np


def _roots(m: float, c: float, k: float) -> tuple[complex, complex, bool]:
    disc = c * c - 4 * m * k
    if disc == 0.0:
        r = -c / (2 * m)
        return complex(r), complex(r), True
    sq = cmath.sqrt(disc)
    return (-c + sq) / (2 * m), (-c - sq) / (2 * m), False


def _homogeneous(m: float, c: float, k: float, x0: float, v0: float, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r1, r2, double = _roots(m, c, k)
    if double:
        r = r1.real
        b = v0 - r * x0
        e = np.exp(r * s)
        return (x0 + b * s) * e, (b + r * (x0 + b * s)) * e
    a = (v0 - r2 * x0) / (r1 - r2)
    b = x0 - a
    e1, e2 = np.exp(r1 * s), np.exp(r2 * s)
    return (a * e1 + b * e2).real, (a * r1 * e1 + b * r2 * e2).real


def _particular(m: float, c: float, k: float, seg: tuple, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Particular solution for one segment's force, in local time s."""
    kind = seg[0]
    if kind == "poly":  # F = a + b s
        _, a, b = seg
        x = (a + b * s) / k - c * b / k**2
        return x, np.full_like(s, b / k)
    _, a, b, w = seg  # F = a sin(w s) + b cos(w s) = Re((b - i a) e^{iws})
    H = 1.0 / (k - m * w * w + 1j * c * w)
    amp = (b - 1j * a) * H
    e = np.exp(1j * w * s)
    return (amp * e).real, (1j * w * amp * e).real


def segments(kind: str, F: float, T: float) -> list[tuple[float, float, list[tuple]]]:
    """Pulse as (start, end, [terms]) in local time, matching the solver's definitions."""
    if kind == "half_sine":
        return [(0.0, T, [("sin", F, 0.0, math.pi / T)])]
    if kind == "haversine":
        return [(0.0, T, [("poly", F / 2, 0.0), ("sin", 0.0, -F / 2, 2 * math.pi / T)])]
    if kind == "triangular":
        return [(0.0, T / 2, [("poly", 0.0, 2 * F / T)]), (T / 2, T, [("poly", F, -2 * F / T)])]
    if kind == "rectangular":
        return [(0.0, T, [("poly", F, 0.0)])]
    raise ValueError(kind)


def tabulated_segments(times: list[float], forces: list[float]) -> list[tuple[float, float, list[tuple]]]:
    out = []
    for i in range(len(times) - 1):
        slope = (forces[i + 1] - forces[i]) / (times[i + 1] - times[i])
        out.append((times[i], times[i + 1], [("poly", forces[i], slope)]))
    return out


def sdof_response(
    m: float, c: float, k: float, segs: list, t: np.ndarray, x0: float = 0.0, v0: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Displacement and velocity of ``m x'' + c x' + k x = F(t)`` at times ``t``."""
    x_out, v_out = np.zeros_like(t), np.zeros_like(t)
    edges = sorted({0.0, *[s0 for s0, _, _ in segs], *[s1 for _, s1, _ in segs]})
    edges.append(math.inf)
    x, v = x0, v0
    for a, b in zip(edges[:-1], edges[1:], strict=False):
        terms = next((tm for s0, s1, tm in segs if s0 <= a < s1), [])

        def solve(s, terms=terms, x=x, v=v):
            xp, vp = np.zeros_like(s), np.zeros_like(s)
            xp0, vp0 = 0.0, 0.0
            for tm in terms:
                px, pv = _particular(m, c, k, tm, s)
                qx, qv = _particular(m, c, k, tm, np.zeros(1))
                xp, vp = xp + px, vp + pv
                xp0, vp0 = xp0 + qx[0], vp0 + qv[0]
            hx, hv = _homogeneous(m, c, k, x - xp0, v - vp0, s)
            return xp + hx, vp + hv

        mask = (t >= a) & (t < b)
        if mask.any():
            xs, vs = solve(t[mask] - a)
            x_out[mask], v_out[mask] = xs, vs
        if math.isfinite(b):
            xe, ve = solve(np.array([b - a]))
            x, v = float(xe[0]), float(ve[0])
    return x_out, v_out
