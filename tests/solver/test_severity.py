# SPDX-License-Identifier: BSD-3-Clause
"""Crash-severity metrics against hand-derived closed forms and computations independent of the implementation.

Every expected value below is derived in the comments and computed here from its formula (or by an
independent brute-force search written in this file), never copied from the code's output.

Units: HIC takes acceleration in g and time in s; everything else is SI.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import optimize, signal

from solver import (
    ASI_LIMITS,
    CORNER_CONSTANTS,
    G0,
    NEEDS_IMPACT_SPEED,
    SEVERITY_KEYS,
    acceleration_severity_index,
    cfc_filter,
    clip,
    forward_pulse,
    hic,
    hic_reference,
    occupant_load_criterion,
    severity,
)

from ..accuracy import PULSE, SAME, assert_close_to_scale, assert_not_above, assert_not_below

# every filter off: the metrics are then exact functionals of the piecewise-linear interpolant
RAW = {
    "cfc": None,
    "integration_cfc": None,
    "clip_cfc": None,
    "hic_cfc": None,
    "asi_cfc": None,
    "asi_method": "en1317-1998",
}


# ------------------------------------------------------------------------------ independent helpers


def antiderivative(t, a):
    """``C(x) = int_t0^x a`` of the piecewise-linear interpolant, in closed form at arbitrary times.

    Written independently of the solver: a repeated time is a jump (its zero-length cell is skipped).
    """
    t, a = np.asarray(t, float), np.asarray(a, float)
    cells = [(t[k], t[k + 1], a[k], a[k + 1]) for k in range(t.size - 1) if t[k + 1] > t[k]]
    starts = np.array([c[0] for c in cells])
    base = np.concatenate(([0.0], np.cumsum([(t1 - t0) * (a0 + a1) / 2 for t0, t1, a0, a1 in cells])))
    slopes = np.array([(a1 - a0) / (t1 - t0) for t0, t1, a0, a1 in cells])
    left = np.array([c[2] for c in cells])

    def C(x):
        x = np.asarray(x, float)
        k = np.clip(np.searchsorted(starts, x, side="right") - 1, 0, len(cells) - 1)
        s = x - starts[k]
        return base[k] + left[k] * s + 0.5 * slopes[k] * s * s

    return C


def refine(t, a, m):
    """The same interpolant on a grid with every positive-length cell cut into ``m`` (jumps kept)."""
    tt, aa = [t[0]], [a[0]]
    for k in range(len(t) - 1):
        if t[k + 1] > t[k]:
            s = np.arange(1, m + 1) / m
            tt.extend(t[k] + s * (t[k + 1] - t[k]))
            aa.extend(a[k] + s * (a[k + 1] - a[k]))
        else:
            tt.append(t[k + 1])
            aa.append(a[k + 1])
    return np.array(tt), np.array(aa)


def hic_dense(t, a_g, window, m=32):
    """Brute-force HIC lower bound: every pair of points of an m-times refined grid, plus the windows
    of length exactly ``window`` starting or ending at those points (the cap and its corners)."""
    a = np.abs(np.asarray(a_g, float))
    C = antiderivative(t, a)
    tf, _ = refine(np.asarray(t, float), a, m)
    tf = np.unique(tf)
    cf = C(tf)
    best = 0.0
    for i in range(tf.size - 1):
        L = tf[i + 1 :] - tf[i]
        integ = cf[i + 1 :] - cf[i]
        ok = (L <= window) & (integ > 0)
        if ok.any():
            best = max(best, float(np.max(integ[ok] ** 2.5 / L[ok] ** 1.5)))
    s = np.concatenate((tf, tf - window))
    s = s[(s >= tf[0]) & (s + window <= tf[-1])]
    if s.size:
        integ = C(s + window) - C(s)
        best = max(best, float(np.max(np.where(integ > 0, integ, 0.0) ** 2.5 / window**1.5)))
    return best


def hic_of_window(t, a_g, t1, t2):
    C = antiderivative(t, np.abs(a_g))
    integ = float(C(t2) - C(t1))
    return integ**2.5 / (t2 - t1) ** 1.5


def superlevel(t, d, level):
    """(longest connected length, total length) of {d >= level} for the interpolant, cell by cell."""
    runs, run, total = [], 0.0, 0.0
    for k in range(len(t) - 1):
        h, d0, d1 = t[k + 1] - t[k], d[k], d[k + 1]
        if d0 >= level and d1 >= level:
            ell = h
        elif d0 >= level or d1 >= level:
            ell = h * (max(d0, d1) - level) / abs(d1 - d0) if h > 0 else 0.0
        else:
            ell = 0.0
        total += ell
        if d0 >= level:
            run += ell
        else:
            runs.append(run)
            run = ell
        if d1 < level:
            runs.append(run)
            run = 0.0
    runs.append(run)
    return max(runs), total


# ------------------------------------------------------------------------------------------- HIC


def test_square_pulse_hic_is_exactly_500():
    # 100 g for 5 ms: HIC = 0.005 * 100^2.5 = 500, the window is the pulse itself (the jumps are repeated times)
    t = [-0.01, 0.0, 0.0, 0.005, 0.005, 0.03]
    a = [0.0, 0.0, 100.0, 100.0, 0.0, 0.0]
    for window in (0.015, 0.036):
        r = hic(t, a, window=window)
        assert_close_to_scale(r.value, 0.005 * 100.0**2.5, rel=PULSE, what="HIC")
        assert_close_to_scale([r.t1, r.t2], [0.0, 0.005], 0.005, PULSE, what="HIC window")
        assert r.window == window
        assert_close_to_scale(hic_reference(t, a, window=window).value, 500.0, rel=PULSE, what="reference HIC")


def trapezoid_hic(A, T, h):
    """Exact HIC of A on [0, T] with linear ramps of width h on both sides (derived by hand).

    By symmetry the optimal window is [-u, T + u] with u in [0, h]: I = A T + 2 A (u - u^2 / (2 h)),
    L = T + 2 u, and the end condition a(t1) L = 0.6 I with a(t1) = A (1 - u / h).
    """

    def cond(u):
        return A * (1 - u / h) * (T + 2 * u) - 0.6 * (A * T + 2 * A * (u - u * u / (2 * h)))

    u = optimize.brentq(cond, 0.0, h, xtol=1e-16, rtol=1e-15)
    integ, length = A * T + 2 * A * (u - u * u / (2 * h)), T + 2 * u
    return integ**2.5 / length**1.5


@pytest.mark.parametrize("dt", [1e-4, 1e-5, 2e-6])
def test_sampled_square_pulse_converges_to_500(dt):
    A, T = 100.0, 0.005
    k = np.arange(-int(round(0.005 / dt)), int(round(0.02 / dt)) + 1)
    t = k * dt
    a = np.where((k >= 0) & (k <= int(round(T / dt))), A, 0.0)  # one-sample ramps either side
    r = hic(t, a, window=0.015)
    assert_close_to_scale(r.value, trapezoid_hic(A, T, dt), rel=PULSE, what="HIC of the trapezoid")
    # to first order HIC = 500 (1 + 0.4 dt / T): it converges to the exact 500 from above, linearly in dt
    assert 500.0 < r.value <= 500.0 * (1 + 0.45 * dt / T)


def triangle_hic(A, T, window):
    """Symmetric triangle, peak A at T/2, length T (derived by hand).

    The optimal window is centred (a(t1) = a(t2)); with half-width s, I = 2 A s (1 - s / T) and L = 2 s, so
    HIC(L) = A^2.5 L (1 - L / (2 T))^2.5. The end condition a(t1) L = 0.6 I, a(t1) = A (1 - 2 s / T), gives
    1 - 2 x = 0.6 (1 - x) with x = s / T, x = 2/7: L* = 4 T / 7, HIC = A^2.5 (4 T / 7) (5/7)^2.5. When the
    cap binds (4 T / 7 > window), HIC(L) increases up to L* and the answer is HIC(window).
    """
    L = min(4 * T / 7, window)
    return A**2.5 * L * (1 - L / (2 * T)) ** 2.5, L


def brute_force_max(fun, lo, hi, capped_window=None):
    """Independent numerical maximum of a window functional: a grid search, then Nelder-Mead."""
    if capped_window is None:
        g = np.linspace(lo, hi, 301)
        t1, t2 = np.meshgrid(g, g, indexing="ij")
        with np.errstate(all="ignore"):
            vals = np.where(t2 > t1, fun(t1, t2), -np.inf)
        i, j = np.unravel_index(np.argmax(vals), vals.shape)
        res = optimize.minimize(
            lambda p: -fun(p[0], p[1]) if p[1] > p[0] else 0.0,
            [g[i], g[j]],
            method="Nelder-Mead",
            options={"xatol": 1e-13, "fatol": 1e-13, "maxiter": 4000},
        )
        return -res.fun, res.x[1] - res.x[0]
    w = capped_window
    res = optimize.minimize_scalar(
        lambda s: -fun(s, s + w), bounds=(lo, hi - w), method="bounded", options={"xatol": 1e-13}
    )
    return -res.fun, w


def triangle_window_functional(A, T):
    def C(x):  # antiderivative of the triangle, by hand
        x = np.clip(x, 0.0, T)
        up = A / T * x**2
        down = A * T / 2 - A / T * (T - x) ** 2
        return np.where(x <= T / 2, up, down)

    def f(t1, t2):
        return (C(t2) - C(t1)) ** 2.5 / (t2 - t1) ** 1.5

    return f


@pytest.mark.parametrize(("A", "T"), [(80.0, 0.02), (60.0, 0.01), (50.0, 0.05)])
def test_triangle_hic_matches_the_closed_form(A, T):
    for window in (0.015, 0.036):
        expect, L = triangle_hic(A, T, window)
        # the hand derivation, confirmed by an independent numerical maximisation of the window functional
        f = triangle_window_functional(A, T)
        found, found_len = brute_force_max(f, 0.0, T, capped_window=window if 4 * T / 7 > window else None)
        # (the test's own derivation against Nelder-Mead: the optimiser's tolerance, not the product's)
        assert_close_to_scale(found, expect, rel=1e-8, what="derivation against Nelder-Mead")
        assert found_len == pytest.approx(L, rel=1e-5)
        # three samples represent the triangle exactly; so do 2001 (peak on a sample, uniform fast path)
        for n in (3, 2001):
            t = np.linspace(0.0, T, n)
            a = A * (1 - np.abs(2 * t / T - 1))
            r = hic(t, a, window=window)
            assert_close_to_scale(r.value, expect, rel=PULSE, what=f"HIC of the triangle, {n} samples")
            assert r.t2 - r.t1 == pytest.approx(L, rel=1e-9)
            assert (r.t1 + r.t2) / 2 == pytest.approx(T / 2, rel=1e-9)


THETA_STAR = optimize.brentq(lambda th: math.tan(th) / th - 5 / 3, 0.5, 1.5, xtol=1e-15)


def half_sine_hic(A, T, window):
    """Half sine A sin(pi t / T) on [0, T] (derived by hand).

    A centred window of length L = 2 T theta / pi holds I = (2 A T / pi) sin(theta), so
    HIC(theta) = A^2.5 (2 T / pi) sin(theta)^2.5 / theta^1.5, stationary where 2.5 cot(theta) = 1.5 / theta,
    i.e. tan(theta) / theta = 5/3 (theta* = 1.0518...). HIC(theta) increases below theta*, so a binding cap
    gives theta = pi window / (2 T).
    """
    th = min(THETA_STAR, math.pi * window / (2 * T))
    return A**2.5 * (2 * T / math.pi) * math.sin(th) ** 2.5 / th**1.5, 2 * T * th / math.pi


@pytest.mark.parametrize("T", [0.02, 0.05, 0.08])
@pytest.mark.parametrize("window", [0.015, 0.036])
def test_half_sine_hic_matches_the_closed_form(T, window):
    A = 40.0
    expect, L = half_sine_hic(A, T, window)

    def f(t1, t2):  # antiderivative of the half sine, by hand
        return ((A * T / math.pi) * (np.cos(math.pi * t1 / T) - np.cos(math.pi * t2 / T))) ** 2.5 / (t2 - t1) ** 1.5

    found, found_len = brute_force_max(f, 0.0, T, capped_window=window if L >= window else None)
    # (the test's own derivation against Nelder-Mead: the optimiser's tolerance, not the product's)
    assert_close_to_scale(found, expect, rel=1e-8, what="derivation against Nelder-Mead")
    assert found_len == pytest.approx(L, rel=1e-5)
    # the interpolant of n samples differs from the sine by O(n^-2): 8001 samples are well inside 1e-6
    t = np.linspace(0.0, T, 8001)
    r = hic(t, A * np.sin(math.pi * t / T), window=window)
    assert_close_to_scale(r.value, expect, rel=1e-6, what="HIC of the sampled sine (the interpolant's error)")
    assert r.t2 - r.t1 == pytest.approx(L, rel=1e-5)
    assert (r.t1 + r.t2) / 2 == pytest.approx(T / 2, rel=1e-6)


def test_half_sine_hic_on_a_non_uniform_grid():
    A, T, window = 40.0, 0.02, 0.015
    expect, _ = half_sine_hic(A, T, window)
    u = np.linspace(0.0, 1.0, 8001)
    t = T * (u + 0.02 * np.sin(2 * math.pi * 7 * u) / (2 * math.pi * 7))  # smoothly non-uniform, monotone
    r = hic(t, A * np.sin(math.pi * t / T), window=window)
    assert_close_to_scale(r.value, expect, rel=1e-6, what="HIC of the sampled sine (the interpolant's error)")


@pytest.mark.parametrize("A", [20.0, 45.0])
def test_long_square_pulse_the_window_cap_binds(A):
    # A for 60 ms: the mean over any window inside is A, so HIC = A^2.5 * cap
    t = [-0.005, 0.0, 0.0, 0.06, 0.06, 0.08]
    a = [0.0, 0.0, A, A, 0.0, 0.0]
    for window in (0.015, 0.036):
        r = hic(t, a, window=window)
        assert_close_to_scale(r.value, A**2.5 * window, rel=PULSE, what="HIC at the cap")
        assert r.t2 - r.t1 == pytest.approx(window, rel=1e-11)
        assert 0.0 <= r.t1 and r.t2 <= 0.06 + 1e-15
    # sampled uniformly (one-sample ramps) the cap binds too, the window lies on the plateau
    dt = 1e-4
    k = np.arange(-50, 801)
    a = np.where((k >= 0) & (k <= 600), A, 0.0)
    r = hic(k * dt, a, window=0.015)
    assert_close_to_scale(r.value, A**2.5 * 0.015, rel=PULSE, what="HIC at the cap, sampled")


@st.composite
def pl_pulses(draw, min_n=3, max_n=24):
    """Random piecewise-linear pulses in g: uniform, non-uniform, or with a jump (repeated time)."""
    n = draw(st.integers(min_n, max_n))
    kind = draw(st.sampled_from(["uniform", "nonuniform", "jump"]))
    if kind == "uniform":
        t = np.arange(n) * draw(st.floats(2e-4, 4e-3))
    else:
        steps = draw(st.lists(st.floats(2e-4, 4e-3), min_size=n - 1, max_size=n - 1))
        if kind == "jump":
            steps[draw(st.integers(0, n - 2))] = 0.0  # a repeated time
        t = np.concatenate(([0.0], np.cumsum(steps)))
    a = np.array(draw(st.lists(st.floats(-40.0, 150.0), min_size=n, max_size=n)))
    t0 = draw(st.floats(-0.05, 0.05))
    return t + t0, a


@given(pulse=pl_pulses(), window=st.sampled_from([0.005, 0.015, 0.036]))
def test_hic_is_the_exact_maximum_over_all_windows(pulse, window):
    t, a = pulse
    r = hic(t, a, window=window)
    ref = hic_reference(t, a, window=window)
    assert r.value >= 0.0
    assert_not_above(ref.value, r.value, r.value, PULSE, what="reference")  # sample-endpoint windows are a subset
    if r.value == 0.0:  # only when the interpolant vanishes (a value at a jump has no duration)
        assert hic_dense(t, a, window, m=4) == 0.0
        return
    # the window is feasible and attains the value (independent closed-form integral of the interpolant)
    assert t[0] <= r.t1 < r.t2 <= t[-1] and r.t2 - r.t1 <= window * (1 + 1e-9)
    assert_close_to_scale(hic_of_window(t, a, r.t1, r.t2), r.value, rel=PULSE, what="HIC of the window")
    # with the window's ends inserted as samples, the direct sample-window reference recovers it (a cap window
    # may end a few ulps past the reference's own length rule, hence the 1e-10 wider cap)
    if np.all(np.diff(t) > 0):
        tt = np.sort(np.concatenate((t, [r.t1, r.t2])))
        ref_at = hic_reference(tt, np.interp(tt, t, np.abs(a)), window=window * (1 + 1e-10))
        assert_close_to_scale(ref_at.value, r.value, rel=PULSE, what="reference with the window's ends")
    # nothing better exists: a dense brute force never exceeds it and converges to it
    dense = hic_dense(t, a, window, m=32)
    assert_not_above(dense, r.value, r.value, PULSE, what="brute force")
    assert_not_below(dense, r.value, r.value, 3e-3, what="brute force (its convergence, not an accuracy)")


@given(pulse=pl_pulses(), shift=st.floats(-0.2, 0.2), scale=st.floats(0.05, 20.0))
def test_hic_invariants(pulse, shift, scale):
    t, a = pulse
    r = hic(t, a, window=0.015)
    assert_close_to_scale(hic(t + shift, a, window=0.015).value, r.value, rel=PULSE, what="shifted")
    assert_close_to_scale(hic(t, scale * a, window=0.015).value, scale**2.5 * r.value, rel=PULSE, what="scaled")
    assert_close_to_scale(hic(t, -a, window=0.015).value, r.value, rel=SAME, what="sign")  # |a| is used
    assert_not_below(hic(t, a, window=0.036).value, r.value, r.value, PULSE, what="HIC36")  # never below HIC15


def test_hic_rejects_rounding_artefacts_of_near_empty_windows():
    # found by hypothesis: a near-empty window at the 1e-93 sample had an integral and a length that cancelled
    # differently (mean ~1e40 g, HIC 6.8e101). The answer must not depend on where the record starts.
    t = np.array([-2.6855463228915103e-33, 2e-4, *(3.2e-3 + 2e-4 * np.arange(13))])
    a = np.array(
        [
            -2.6855463228915103e-33,
            -4.5615911387338812,
            3e-3,
            20.0,
            58.557701510886517,
            -1.0791087592999118e-93,
            6.1814000725523428,
            -25.874925363068026,
            96.810832644210222,
            2.0364481480969943,
            7.6383067092781474,
            1e-12,
            4.0,
            -2.6687270368436984,
            145.48328247282095,
        ]
    )
    r = hic(t, a, window=0.015)
    assert_close_to_scale(r.value, hic(t + 0.05, a, window=0.015).value, rel=PULSE, what="shifted")
    assert r.value <= np.max(np.abs(a)) ** 2.5 * 0.015
    dense = hic_dense(t, a, 0.015, m=64)
    assert_not_above(dense, r.value, r.value, PULSE, what="brute force")
    assert_not_below(dense, r.value, r.value, 1e-3, what="brute force (its convergence, not an accuracy)")


def test_hic_of_zero_and_of_a_record_shorter_than_the_window():
    z = hic([0.0, 0.01, 0.02], [0.0, 0.0, 0.0])
    assert z.value == 0.0 and z.t1 is None and z.t2 is None
    r = hic([0.0, 0.001], [10.0, 10.0], window=0.015)  # 10 g for 1 ms: 0.001 * 10^2.5
    assert_close_to_scale(r.value, 0.001 * 10**2.5, rel=PULSE, what="HIC of a short record")


# ------------------------------------------------------------------------------------------ clips


def test_clip_of_a_square_pulse():
    t = [-0.01, 0.0, 0.0, 0.005, 0.005, 0.02]
    d = [0.0, 0.0, 300.0, 300.0, 0.0, 0.0]
    r = clip(t, d)
    assert r.continuous == 300.0 and r.cumulative == 300.0 and r.duration == 0.003
    assert_close_to_scale(r.t_start, 0.0, 0.005, PULSE, what="clip window start")


@pytest.mark.parametrize("T", [0.01, 0.03, 0.1])
def test_clip_of_a_half_sine(T):
    # D sin(pi t / T) >= c on a centred interval of length 3 ms: c = D sin(pi (T/2 - 1.5 ms) / T)
    # = D cos(pi 1.5 ms / T); a unimodal pulse has one superlevel interval, so the cumulative clip is the same
    D = 400.0
    t = np.linspace(0.0, T, 6001)
    r = clip(t, D * np.sin(math.pi * t / T))
    expect = D * math.cos(math.pi * 0.0015 / T)
    # 6001 samples of the sine: the interpolant's own error, not an accuracy
    assert_close_to_scale(r.continuous, expect, D, 1e-6, what="continuous clip of the sampled sine")
    assert_close_to_scale(r.cumulative, expect, D, 1e-6, what="cumulative clip of the sampled sine")
    assert r.t_start == pytest.approx(T / 2 - 0.0015, rel=1e-5)


def test_clip_of_a_triangle_is_exact():
    # the width of {d >= c} is T (1 - c / D): 3 ms at c = D (1 - 0.003 / T)
    D, T = 250.0, 0.012
    r = clip([0.0, T / 2, T], [0.0, D, 0.0])
    assert_close_to_scale(r.continuous, D * (1 - 0.003 / T), D, PULSE, what="continuous clip")
    assert_close_to_scale(r.cumulative, D * (1 - 0.003 / T), D, PULSE, what="cumulative clip")
    assert_close_to_scale(r.t_start, T / 2 - 0.0015, T, PULSE, what="clip window start")


def test_continuous_and_cumulative_clips_differ_on_two_peaks():
    # 50 for 2 ms, 10 for 1 ms, 40 for 2 ms: no single interval of 3 ms above 10, so the continuous clip is 10;
    # {d >= 40} lasts 2 + 2 = 4 ms in total and {d >= c} for c > 40 only 2 ms: the cumulative clip is 40
    t = [0.0, 0.0, 0.002, 0.002, 0.003, 0.003, 0.005, 0.005, 0.01]
    d = [0.0, 50.0, 50.0, 10.0, 10.0, 40.0, 40.0, 0.0, 0.0]
    r = clip(t, d)
    assert_close_to_scale(r.continuous, 10.0, 50.0, PULSE, what="continuous clip")
    assert_close_to_scale(r.cumulative, 40.0, 50.0, PULSE, what="cumulative clip")


@given(pulse=pl_pulses(min_n=4), duration=st.sampled_from([0.001, 0.003]))
def test_clip_levels_satisfy_their_definition(pulse, duration):
    t, d = pulse
    if t[-1] - t[0] < duration:
        with pytest.raises(ValueError):
            clip(t, d, duration=duration)
        return
    r = clip(t, d, duration=duration)
    scale = float(np.max(np.abs(d)))
    assert_not_below(r.continuous, d.min(), scale, PULSE, what="continuous clip against the lowest value")
    assert_not_above(r.continuous, r.cumulative, scale, PULSE, what="continuous clip against the cumulative one")
    assert_not_above(r.cumulative, d.max(), scale, PULSE, what="cumulative clip against the highest value")
    span = float(np.ptp(d)) or 1.0
    for level, which in ((r.continuous, 0), (r.cumulative, 1)):
        at = superlevel(t, d, level)[which]
        above = superlevel(t, d, level + 1e-7 * span)[which]
        assert at >= duration * (1 - 1e-9) - 1e-15  # the level is reached for the duration ...
        assert above < duration * (1 + 1e-9)  # ... and no higher level is


# ------------------------------------------------------------------------------------------ OLC


@pytest.mark.parametrize(("A", "v0"), [(200.0, 30.0), (300.0, 35.0), (500.0, 60.0)])
def test_olc_of_a_constant_deceleration(A, v0):
    # vehicle v = v0 - A t, x = v0 t - A t^2 / 2; occupant free until A t1^2 / 2 = 0.065 -> t1 = sqrt(0.13 / A).
    # Then the occupant slows at OLC until v_occ(t2) = v(t2): OLC (t2 - t1) = A t2, with its relative travel
    # A t2^2 / 2 - OLC (t2 - t1)^2 / 2 = A t1 t2 / 2 = 0.065 + 0.235 -> t2 = 0.6 / (A t1), OLC = (60 / 47) A
    t1 = math.sqrt(2 * 0.065 / A)
    t2 = 0.6 / (A * t1)
    assert v0 - A * t2 > 0  # the vehicle is still decelerating at t2
    t = np.linspace(0.0, 0.2, 2001)
    v, x = v0 - A * t, v0 * t - A * t * t / 2
    r = occupant_load_criterion(t, v, x, v0=v0)
    assert r is not None
    assert_close_to_scale(r.value, 60 / 47 * A, rel=PULSE, what="OLC")
    assert r.t1 == pytest.approx(t1, rel=1e-10) and r.t2 == pytest.approx(t2, rel=1e-10)
    s = severity(t, np.full(t.size, -A), impact_speed=v0, **RAW)
    assert_close_to_scale(s["olc"].value, 60 / 47 * A, rel=PULSE, what="OLC through severity")
    assert s["olc"].times == {"t1": pytest.approx(t1, rel=1e-10), "t2": pytest.approx(t2, rel=1e-10)}


def test_olc_of_a_vehicle_that_stops_before_the_occupant_is_restrained():
    # A = 300, v0 = 15.6: the car stops at Tp = v0 / A = 52 ms, before the square-pulse t2 = 96 ms. The occupant
    # meets the car at rest: OLC (t2 - t1) = v0, and its relative travel over [t1, t2] is
    # v0 (t2 - t1) / 2 - (v0^2 / (2 A) - v0 t1 + A t1^2 / 2) = 0.235
    A, v0 = 300.0, 15.6
    tp = v0 / A
    t1 = math.sqrt(2 * 0.065 / A)
    dt21 = 2 / v0 * (0.235 + v0**2 / (2 * A) - v0 * t1 + A * t1**2 / 2)
    assert t1 + dt21 > tp
    t = np.concatenate(([-0.01], np.linspace(0.0, tp, 1001), np.linspace(tp, 0.3, 1001)))
    a = np.concatenate(([0.0], np.full(1001, -A), np.zeros(1001)))
    r = severity(t, a, impact_speed=v0, **RAW)
    assert_close_to_scale(r["olc"].value, v0 / dt21, rel=PULSE, what="OLC")
    assert r["olc"].times["t2"] == pytest.approx(t1 + dt21, rel=1e-10)


def test_olc_is_none_when_the_record_ends_first():
    t = np.linspace(0.0, 0.01, 101)  # the occupant has moved only 200 * 0.01^2 / 2 = 0.01 m
    v, x = 15.0 - 200.0 * t, 15.0 * t - 100.0 * t * t
    assert occupant_load_criterion(t, v, x, v0=15.0) is None


# ------------------------------------------------------------------------------------- kinematics


def test_half_sine_deceleration_kinematics_in_closed_form():
    # d(t) = D sin(pi t / T) on [0, T]: v = v0 - (D T / pi)(1 - cos(pi t / T)), x = v0 t - (D T / pi)(t - (T / pi)
    # sin(pi t / T)). v = 0 at t0 = (T / pi) acos(1 - pi v0 / (D T)); after T, v = v0 - 2 D T / pi < 0 (rebound).
    D, T, v0 = 300.0, 0.08, 12.0
    dv = 2 * D * T / math.pi
    t0 = T / math.pi * math.acos(1 - math.pi * v0 / (D * T))
    crush = v0 * t0 - D * T / math.pi * (t0 - T / math.pi * math.sin(math.pi * t0 / T))
    rebound = dv - v0
    n = 16000
    t = np.concatenate(([-0.01, -0.005], np.linspace(0.0, T, n + 1), np.linspace(T, 0.2, 201)[1:]))
    d = np.where((t >= 0) & (t <= T), D * np.sin(math.pi * np.clip(t, 0.0, T) / T), 0.0)
    r = severity(t, -d, impact_speed=v0, **RAW)
    assert_close_to_scale(r["peak_deceleration"].value, D, rel=PULSE, what="peak (a sample)")
    assert set(r["peak_deceleration"].times) == {"t_peak"}
    assert_close_to_scale(r["peak_deceleration"].times["t_peak"], T / 2, T, PULSE, what="time of the peak")
    # the interpolant of 16,000 samples against the sine: its own O(n^-2) error, not an accuracy
    assert_close_to_scale(r["delta_v"].value, dv, rel=1e-7, what="delta-v")
    assert r["time_of_zero_velocity"].value == pytest.approx(t0, rel=1e-7)
    assert_close_to_scale(r["dynamic_crush"].value, crush, rel=1e-7, what="crush")
    assert r["dynamic_crush"].times == {"t_peak": pytest.approx(t0, rel=1e-7)}
    assert_close_to_scale(r["rebound_velocity"].value, rebound, rel=1e-7, what="rebound")
    assert_close_to_scale(r["coefficient_of_restitution"].value, rebound / v0, rel=1e-7, what="restitution")
    # ESW: the constant deceleration that stops v0 within the dynamic crush
    assert_close_to_scale(r["equivalent_square_wave"].value, v0**2 / (2 * crush), rel=1e-7, what="ESW")


def test_square_wave_is_its_own_equivalent_square_wave():
    # A for T with v0 = A T: the car stops exactly at T after crushing A T^2 / 2; ESW = v0^2 / (2 crush) = A
    A, T = 250.0, 0.06
    v0 = A * T
    t = [-0.01, 0.0, 0.0, T, T, 0.15]
    a = [0.0, 0.0, -A, -A, 0.0, 0.0]
    r = severity(t, a, impact_speed=v0, **RAW)
    assert_close_to_scale(r["dynamic_crush"].value, A * T**2 / 2, rel=PULSE, what="crush")
    assert r["time_of_zero_velocity"].value == pytest.approx(T, rel=1e-9)
    assert_close_to_scale(r["equivalent_square_wave"].value, A, rel=PULSE, what="ESW")
    assert_close_to_scale(r["delta_v"].value, v0, rel=PULSE, what="delta-v")
    assert r["rebound_velocity"].value == 0.0 and r["coefficient_of_restitution"].value == 0.0
    assert r["clip3ms_continuous"].value == A and r["clip3ms_cumulative"].value == A


def test_a_pulse_that_never_stops_the_car():
    t = np.linspace(-0.01, 0.1, 1101)
    r = severity(t, np.where(t >= 0, -50.0, 0.0), impact_speed=15.0, **RAW)  # 50 m/s^2 for 0.1 s: 5 of 15 m/s
    assert_close_to_scale(r["delta_v"].value, 5.0, 15.0, PULSE, what="delta-v, of the impact speed")
    for name in (
        "time_of_zero_velocity",
        "dynamic_crush",
        "rebound_velocity",
        "coefficient_of_restitution",
        "equivalent_square_wave",
    ):
        assert r[name].value is None, name


def exact_kinematics(t, a, v0):
    """v and x of the interpolant as polynomials per cell (numpy.polynomial), and the exact max of x."""
    P = np.polynomial.Polynomial
    v_start, x_start = v0, 0.0
    best_x, best_t, min_v = 0.0, float(t[0]), v0
    for k in range(len(t) - 1):
        h = t[k + 1] - t[k]
        if h == 0:
            continue
        acc = P([a[k], (a[k + 1] - a[k]) / h])  # in s = time since t[k]
        vel = acc.integ(k=v_start)
        pos = vel.integ(k=x_start)

        def roots_in(poly, h=h):
            c = poly.coef.copy()  # drop leading terms negligible on [0, h] (subnormal inputs)
            while c.size > 1 and abs(c[-1]) * h ** (c.size - 1) <= 1e-15 * np.sum(np.abs(c) * h ** np.arange(c.size)):
                c = c[:-1]
            roots = np.polynomial.Polynomial(c).roots() if c.size > 1 else []
            return [r.real for r in roots if abs(r.imag) < 1e-12 and 0 <= r.real <= h]

        for s in [0.0, h, *roots_in(vel)]:
            if pos(s) > best_x:
                best_x, best_t = float(pos(s)), float(t[k] + s)
        min_v = min(min_v, *(float(vel(s)) for s in [0.0, h, *roots_in(acc)]))
        v_start, x_start = float(vel(h)), float(pos(h))
    return best_x, best_t, min_v


@given(pulse=pl_pulses(min_n=4), v0=st.floats(1.0, 20.0))
def test_integration_recovers_the_crush_of_random_piecewise_linear_pulses(pulse, v0):
    t, a = pulse
    t = t - t[0]  # t = 0 is first contact
    a = -np.abs(a) * G0 * 0.2  # a decelerating pulse in m/s^2
    t, a = np.append(t, t[-1] + 0.05), np.append(a, a[-1])  # long enough for the 50 ms ASI average
    r = severity(t, a, impact_speed=v0, **RAW)
    crush, t_crush, vmin = exact_kinematics(t, a, v0)
    assert_close_to_scale(r["delta_v"].value, v0 - vmin, v0, PULSE, what="delta-v, of the impact speed")
    if r["time_of_zero_velocity"].value is None:
        assert_not_below(vmin, 0.0, v0, PULSE, what="the lowest velocity, when it never stops")
    else:
        assert_close_to_scale(r["dynamic_crush"].value, crush, rel=PULSE, what="crush")
        assert r["dynamic_crush"].times["t_peak"] == pytest.approx(t_crush, rel=1e-6, abs=1e-9)
        assert_close_to_scale(r["equivalent_square_wave"].value, v0**2 / (2 * crush), rel=PULSE, what="ESW")


# ------------------------------------------------------------------------------------------- ASI


@pytest.mark.parametrize("method", ["en1317-2010", "en1317-1998"])
def test_asi_of_a_constant_acceleration(method):
    # 6 g throughout: every filter leaves a constant as it is, so ASI = 6 g / 12 g = 0.5 (class A)
    t = np.arange(-500, 3000) * 1e-4
    r = severity(t, np.full(t.size, -6 * G0), impact_speed=10.0, asi_method=method)
    assert_close_to_scale(r["asi"].value, 0.5, rel=PULSE, what="ASI")
    assert r["asi"].extra["class"] == "A" and r["asi"].extra["limit"] == 12 * G0 and r["asi"].cfc == 180


def test_asi_1998_moving_average_closed_forms():
    # plateau 8 g for 0.2 s: every 50 ms window inside averages 8 g
    t = [-0.01, 0.0, 0.0, 0.2, 0.2, 0.3]
    a = [0.0, 0.0, -8 * G0, -8 * G0, 0.0, 0.0]
    r = severity(t, a, impact_speed=30.0, **RAW)
    assert_close_to_scale(r["asi"].value, 8 / 12, rel=PULSE, what="ASI of the plateau")
    assert_close_to_scale(r["asi"].times["t_end"] - r["asi"].times["t_start"], 0.05, rel=PULSE, what="window")
    # half sine D sin(pi t / T), T > 50 ms: the centred window holds (2 D T / pi) sin(pi 0.05 / (2 T))
    D, delta = 300.0, 0.05
    for T in (0.08, 0.12):
        t = np.concatenate(([-0.01], np.linspace(0.0, T, 20001), [0.3]))
        a = -D * np.sin(math.pi * np.clip(t, 0.0, T) / T)
        r = acceleration_severity_index(t, a, average=delta)
        expect = 2 * D * T / math.pi * math.sin(math.pi * delta / (2 * T)) / delta / ASI_LIMITS["x"]
        # 20,001 samples of the sine: the interpolant's own error, not an accuracy
        assert_close_to_scale(r.value, expect, rel=1e-7, what="ASI of the sampled sine")
        assert r.time == pytest.approx(T / 2 - delta / 2, rel=1e-6)
    # shorter than the window: the whole pulse fits, (2 D T / pi) / delta
    T = 0.03
    t = np.concatenate(([-0.01], np.linspace(0.0, T, 20001), [0.3]))
    r = acceleration_severity_index(t, -D * np.sin(math.pi * np.clip(t, 0.0, T) / T), average=delta)
    assert_close_to_scale(
        r.value,
        2 * D * T / math.pi / delta / ASI_LIMITS["x"],
        rel=1e-7,
        what="ASI of the sampled sine (the interpolant's error)",
    )


@pytest.mark.parametrize("constants", sorted(CORNER_CONSTANTS))
def test_asi_2010_matches_an_independent_filter_chain(constants):
    # CFC 180 (two-pole Butterworth at 180 * k Hz, both ways) then 13 Hz (two-pole, both ways), designed by
    # scipy.signal.butter (bilinear, pre-warped) instead of the J211 recursion; ends: odd reflection of
    # 10 ms and 0.5 s (at most the record)
    dt = 1e-4
    t = np.arange(-500, 3000) * dt
    rng = np.random.default_rng(5)
    a = np.where((t >= 0) & (t <= 0.08), -300 * np.sin(math.pi * np.clip(t, 0, 0.08) / 0.08), 0.0)
    a = a + rng.normal(0, 5.0, t.size)
    fs = 1 / dt
    k = {"j211": 2.0775, "iso6487": 1.25 * 5 / 3}[constants]  # SAE J211-1 Appendix C / ISO 6487
    b1, a1 = signal.butter(2, 180 * k, fs=fs)
    y = signal.filtfilt(b1, a1, a, padtype="odd", padlen=100)
    b2, a2 = signal.butter(2, 13.0, fs=fs)
    z = signal.filtfilt(b2, a2, y, padtype="odd", padlen=min(5000, t.size - 1))
    expect = np.max(np.abs(z[t >= 0])) / (12 * G0)
    r = severity(t, a, impact_speed=12.0, constants=constants)
    assert_close_to_scale(r["asi"].value, expect, rel=PULSE, what="ASI against scipy's filter chain")
    assert r["asi"].extra["method"] == "en1317-2010"


def test_asi_classes_and_limits():
    assert ASI_LIMITS == {"x": 12 * G0, "y": 9 * G0, "z": 10 * G0}
    for level, cls in ((0.99, "A"), (1.0, "A"), (1.3, "B"), (1.4, "B"), (1.8, "C"), (1.95, None)):
        r = acceleration_severity_index([0.0, 0.1], [-level, -level], limit=1.0, average=None)
        assert r.value == level and r.class_ == cls
    r = acceleration_severity_index([0.0, 0.1], [4.5 * G0, 4.5 * G0], limit=ASI_LIMITS["y"], average=None)
    assert_close_to_scale(r.value, 0.5, rel=PULSE, what="ASI, y")


# ---------------------------------------------------------------------------- filters and results


def spiky_pulse():
    dt = 1e-4
    t = np.arange(-500, 2000) * dt
    rng = np.random.default_rng(11)
    a = np.where((t >= 0) & (t <= 0.09), -350 * np.sin(math.pi * np.clip(t, 0, 0.09) / 0.09), 0.0)
    return t, a + rng.normal(0, 40.0, t.size), dt


def test_each_metric_records_and_uses_its_cfc():
    t, a, dt = spiky_pulse()
    r = severity(t, a, impact_speed=13.0)
    expected = {
        "peak_deceleration": 60,
        "clip3ms_continuous": 180,
        "clip3ms_cumulative": 180,
        "hic15": 1000,
        "hic36": 1000,
        "asi": 180,
    }
    expected |= dict.fromkeys(
        (
            "delta_v",
            "delta_v_end",
            "time_of_zero_velocity",
            "dynamic_crush",
            "rebound_velocity",
            "coefficient_of_restitution",
            "equivalent_square_wave",
            "olc",
        ),
        180,
    )
    assert {k: m.cfc for k, m in r.metrics.items()} == expected
    after = t >= 0
    for cfc in (60, 600):
        peak = severity(t, a, impact_speed=13.0, cfc=cfc)["peak_deceleration"]
        assert peak.cfc == cfc
        assert_close_to_scale(peak.value, np.max(-cfc_filter(a, dt, cfc)[after]), rel=SAME, what=f"CFC {cfc} peak")
    unfiltered = severity(t, a, impact_speed=13.0, **RAW)
    assert all(m.cfc is None for m in unfiltered.metrics.values())
    assert_close_to_scale(unfiltered["peak_deceleration"].value, np.max(-a[after]), rel=SAME, what="raw peak")
    assert unfiltered["peak_deceleration"].value > r["peak_deceleration"].value  # the noise is filtered out
    h = severity(t, a, impact_speed=13.0, hic_cfc=None)["hic15"]
    assert h.cfc is None
    assert_close_to_scale(h.value, hic(t[after], a[after] / G0, window=0.015).value, rel=SAME, what="HIC15")
    # five distinct classes: every metric is computed from, and records, its own
    cfcs = {"cfc": 1000, "integration_cfc": 60, "clip_cfc": 600, "hic_cfc": 180, "asi_cfc": 60}
    r = severity(t, a, impact_speed=13.0, asi_method="en1317-1998", **cfcs)
    f = {c: cfc_filter(a, dt, c)[after] for c in set(cfcs.values())}
    tz = t[after]
    assert r["peak_deceleration"].cfc == 1000
    assert_close_to_scale(r["peak_deceleration"].value, np.max(-f[1000]), rel=SAME, what="peak at CFC 1000")
    cl = clip(tz, -f[600])
    assert r["clip3ms_continuous"].cfc == 600 and r["clip3ms_cumulative"].cfc == 600
    assert_close_to_scale(r["clip3ms_continuous"].value, cl.continuous, rel=SAME, what="continuous clip")
    assert_close_to_scale(r["clip3ms_cumulative"].value, cl.cumulative, rel=SAME, what="cumulative clip")
    assert r["hic36"].cfc == 180
    assert_close_to_scale(r["hic36"].value, hic(tz, f[180] / G0, window=0.036).value, rel=SAME, what="HIC36")
    crush, _, _ = exact_kinematics(tz, f[60], 13.0)
    assert r["dynamic_crush"].cfc == 60
    assert_close_to_scale(r["dynamic_crush"].value, crush, rel=PULSE, what="crush at CFC 60")
    asi = acceleration_severity_index(tz, f[60], average=0.05)
    assert r["asi"].cfc == 60
    assert_close_to_scale(r["asi"].value, asi.value, rel=SAME, what="ASI at CFC 60")


def test_severity_result_structure():
    t, a, _ = spiky_pulse()
    r = severity(t, a, impact_speed=13.0, constants="iso6487")
    d = r.as_dict()
    assert set(d) == {"impact_speed", "constants", "metrics"}
    assert d["impact_speed"] == 13.0 and d["constants"] == "iso6487"
    assert list(d["metrics"]) == list(SEVERITY_KEYS)
    units = {
        "peak_deceleration": "m/s^2",
        "delta_v": "m/s",
        "delta_v_end": "m/s",
        "time_of_zero_velocity": "s",
        "dynamic_crush": "m",
        "rebound_velocity": "m/s",
        "coefficient_of_restitution": "1",
        "equivalent_square_wave": "m/s^2",
        "olc": "m/s^2",
        "clip3ms_continuous": "m/s^2",
        "clip3ms_cumulative": "m/s^2",
        "hic15": "1",
        "hic36": "1",
        "asi": "1",
    }
    for name, m in d["metrics"].items():
        assert set(m) == {"name", "value", "unit", "cfc", "times", "extra", "reason"}
        assert m["name"] == name and m["unit"] == units[name]
        assert m["value"] is None or isinstance(m["value"], float)
    assert d["metrics"]["hic15"]["extra"]["window"] == 0.015 and d["metrics"]["hic36"]["extra"]["window"] == 0.036
    assert d["metrics"]["hic15"]["times"]["t_end"] - d["metrics"]["hic15"]["times"]["t_start"] <= 0.015 * (1 + 1e-9)
    assert r["dynamic_crush"] is r.metrics["dynamic_crush"]
    json.dumps(d)  # JSON-ready


def test_forward_pulse_maps_the_solver_convention():
    a, v0 = forward_pulse(np.array([0.0, 300.0, 100.0]), np.array([-15.6, -15.0, -14.0]))
    assert a.tolist() == [-0.0, -300.0, -100.0] and v0 == 15.6


# ------------------------------------------------------------------------------------------- errors

GOOD_T = [-0.001, 0.0, 0.001, 0.002, 0.003, 0.004]
GOOD_A = [0.0, -1.0, -2.0, -2.0, -1.0, 0.0]


@pytest.mark.parametrize(
    ("t", "a", "match"),
    [
        ([-0.001, 0.0, 0.002, 0.001, 0.003, 0.004], GOOD_A, "non-decreasing"),
        (GOOD_T, [0.0, -1.0, math.nan, -2.0, -1.0, 0.0], "finite"),
        (GOOD_T, [0.0, -1.0, math.inf, -2.0, -1.0, 0.0], "finite"),
        (GOOD_T, GOOD_A[:-1], "same length"),
        ([0.0], [1.0], "at least 2"),
        ([-0.001, 0.0, 0.001, 0.002], [0.0, -1.0, -1.0, 0.0], "3 ms"),
        ([0.001, 0.002, 0.003, 0.004, 0.005], [0.0] * 5, "t = 0"),
    ],
)
def test_bad_input_raises_value_error(t, a, match):
    with pytest.raises(ValueError, match=match):
        severity(t, a, impact_speed=1.0, **RAW)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"impact_speed": -1.0}, "impact_speed"),
        ({"impact_speed": math.nan}, "impact_speed"),
        ({"impact_speed": 1.0, "cfc": 6000}, "Nyquist"),
        ({"impact_speed": 1.0, "cfc": -60}, "cfc"),
        ({"impact_speed": 1.0, "constants": "sae"}, "constants"),
        ({"impact_speed": 1.0, "padding": "wrap"}, "padding"),
        ({"impact_speed": 1.0, "asi_method": "en1317-2020"}, "asi_method"),
    ],
)
def test_bad_options_raise_value_error(kwargs, match):
    t = np.arange(-10, 100) * 1e-4
    with pytest.raises(ValueError, match=match):
        severity(t, np.zeros(t.size), **kwargs)


def test_hic_of_a_vanishing_pulse_is_its_closed_form_or_zero():
    # a constant level a for longer than the window: HIC = window a^2.5, until that is below the smallest float
    t = np.linspace(0.0, 0.1, 101)
    assert_close_to_scale(hic(t, np.full(t.size, 1e-100), window=0.015).value, 0.015e-250, rel=PULSE, what="HIC")
    assert hic(t, np.full(t.size, 1e-250), window=0.015).value == 0.0


def test_a_record_without_impact_speed_omits_what_needs_one():
    # a push of A for T then free motion: delta-v is A T, reached at T and kept to the end
    A, T = 80.0, 0.04
    t = np.concatenate(([-0.01, 0.0], np.linspace(0.0, T, 401), np.linspace(T, 0.1, 61)))  # jumps at 0 and T
    a = np.concatenate(([0.0, 0.0], np.full(401, -A), np.zeros(61)))
    r = severity(t, a, impact_speed=None, **RAW)
    assert r.impact_speed is None and r.as_dict()["impact_speed"] is None
    assert set(r.metrics) == set(SEVERITY_KEYS) - NEEDS_IMPACT_SPEED
    assert NEEDS_IMPACT_SPEED >= {"time_of_zero_velocity", "dynamic_crush", "olc", "coefficient_of_restitution"}
    assert_close_to_scale(r["delta_v"].value, A * T, rel=PULSE, what="delta-v of the push")
    assert_close_to_scale(r["delta_v_end"].value, A * T, rel=PULSE, what="delta-v to the end")
    assert r["delta_v_end"].times == {"t_end": 0.1}


def test_delta_v_to_the_end_differs_from_the_largest_change():
    # stop from v0 in A for T, then pushed back by B for S: largest loss v0... at the end v0 - A T + B S
    v0, A, T, B, S = 15.0, 200.0, 0.1, 50.0, 0.04
    t = np.concatenate(([-0.01, 0.0], np.linspace(0.0, T, 1001), np.linspace(T, T + S, 401), [T + S, 0.2]))
    a = np.concatenate(([0.0, 0.0], np.full(1001, -A), np.full(401, B), [0.0, 0.0]))  # jumps at 0, T, T + S
    r = severity(t, a, impact_speed=v0, **RAW)
    assert_close_to_scale(r["delta_v"].value, A * T, v0, PULSE, what="largest change")
    assert r["delta_v"].times["t_peak"] == pytest.approx(T, rel=1e-9)
    assert_close_to_scale(r["delta_v_end"].value, A * T - B * S, v0, PULSE, what="change to the end")
    assert r["delta_v_end"].times == {"t_end": 0.2}


def test_asi_on_a_grid_too_coarse_for_its_filter():
    # 40 ms samples: the 13 Hz filter needs 13 Hz below its Nyquist limit (dt < 38 ms)
    t = np.arange(-1, 11) * 0.04
    a = np.where(t >= 0, -5 * G0, 0.0)
    auto = severity(t, a, impact_speed=10.0, **(RAW | {"asi_method": "auto"}))
    assert auto["asi"].extra["method"] == "en1317-1998" and "coarse" in auto["asi"].extra["method_choice"]
    assert_close_to_scale(auto["asi"].value, 5 / 12, rel=PULSE, what="ASI by the moving average")
    forced = severity(t, a, impact_speed=10.0, **(RAW | {"asi_method": "en1317-2010"}))
    assert forced["asi"].value is None and "en1317-2010 cannot be applied" in str(forced["asi"].reason)
    assert forced["asi"].extra["method_choice"] == "requested"
    # shorter than the 50 ms average: no ASI, with the reason
    t = np.linspace(-0.005, 0.03, 36)
    short = severity(t, np.where(t >= 0, -G0, 0.0), impact_speed=2.0, **RAW)
    assert short["asi"].value is None and "average" in str(short["asi"].reason)
    assert short["asi"].extra["method_choice"] == "requested" and short["asi"].times == {}


def test_auto_asi_follows_the_grid():
    t = np.arange(-500, 3000) * 1e-4
    a = np.where(t >= 0, -3 * G0, 0.0)
    assert severity(t, a, impact_speed=8.0)["asi"].extra["method"] == "en1317-2010"
    ragged = np.concatenate((t[:1000], t[1000::2]))
    r = severity(ragged, np.where(ragged >= 0, -3 * G0, 0.0), impact_speed=8.0, **RAW | {"asi_method": "auto"})
    assert r["asi"].extra["method"] == "en1317-1998" and "not uniformly sampled" in r["asi"].extra["method_choice"]


def test_filtering_needs_a_uniform_grid():
    t = np.concatenate((np.arange(-10, 50) * 1e-4, 0.005 + np.arange(1, 300) * 2e-4))
    with pytest.raises(ValueError, match="uniformly sampled"):
        severity(t, np.zeros(t.size), impact_speed=1.0)
    severity(t, np.zeros(t.size), impact_speed=1.0, **RAW)  # unfiltered, any grid


@pytest.mark.parametrize(
    ("fn", "args", "kwargs"),
    [
        (hic, ([0.0, 0.002, 0.001], [1.0, 2.0, 3.0]), {}),
        (hic, ([0.0, 0.001], [1.0, math.nan]), {}),
        (hic, ([0.0, 0.001, 0.002], [1.0, 2.0]), {}),
        (hic, ([0.0, 0.001], [1.0, 2.0]), {"window": 0.0}),
        (hic_reference, ([0.0, 0.002, 0.001], [1.0, 2.0, 3.0]), {}),
        (clip, ([0.0, 0.001, 0.002], [1.0, 2.0, 3.0]), {}),  # shorter than 3 ms
        (clip, ([0.0, 0.01], [1.0, 2.0]), {"duration": -1.0}),
        (acceleration_severity_index, ([0.0, 0.01], [1.0, 2.0]), {}),  # shorter than 50 ms
        (acceleration_severity_index, ([0.0, 0.1], [1.0, 2.0]), {"limit": 0.0}),
        (occupant_load_criterion, ([0.0, 0.1], [1.0, 0.0], [0.0]), {"v0": 1.0}),
    ],
)
def test_bad_input_to_each_metric_raises_value_error(fn, args, kwargs):
    with pytest.raises(ValueError):
        fn(*args, **kwargs)
