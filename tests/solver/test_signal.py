# SPDX-License-Identifier: BSD-3-Clause
"""CFC filtering against the SAE J211-1 / ISO 6487 definition, bias removal, time zero and exact integration."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from solver import (
    CFC_CLASSES,
    CORNER_CONSTANTS,
    cfc_coefficients,
    cfc_filter,
    detect_time_zero,
    integrate,
    remove_bias,
)

from ..accuracy import PULSE, SAME, assert_close_to_scale

CONSTANTS = sorted(CORNER_CONSTANTS)
# J211-1 / ISO 6487 frequency-response corridor per class: F_H = CFC, F_N, and the stop-band floor g [dB]
CORRIDOR = {
    60: (60.0, 100.0, -30.0),
    180: (180.0, 300.0, -30.0),
    600: (600.0, 1000.0, -40.0),
    1000: (1000.0, 1650.0, -40.0),
}
RATES = (1e-5, 1e-4)  # 100 kHz and the NHTSA 10 kHz


def j211_definition(cfc, dt, k):
    """SAE J211-1 Appendix C, written out independently of the implementation."""
    wd = 2 * math.pi * cfc * k
    wa = math.sin(wd * dt / 2) / math.cos(wd * dt / 2)
    den = 1 + math.sqrt(2) * wa + wa**2
    a0 = wa**2 / den
    b1 = -2 * (wa**2 - 1) / den
    b2 = (-1 + math.sqrt(2) * wa - wa**2) / den
    return a0, 2 * a0, a0, b1, b2


def two_pass_gain_db(cfc, dt, constants, f):
    b, a = cfc_coefficients(cfc, dt, constants)
    _, h = signal.freqz(b, a, worN=np.asarray(f, dtype=float), fs=1 / dt)
    h2 = h * np.conj(h)  # forward then backward: H(f) H*(f)
    assert np.all(np.abs(h2.imag) <= 1e-15) and np.all(h2.real > 0)
    return 20 * np.log10(h2.real)


def measured_gain(cfc, dt, constants, f):
    """Amplitude ratio of a filtered 0.4 s sinusoid, fitted on its middle half."""
    t = np.arange(int(round(0.4 / dt))) * dt
    x = np.sin(2 * math.pi * f * t + 0.3)
    y = cfc_filter(x, dt, cfc, constants=constants)
    mid = slice(t.size // 4, 3 * t.size // 4)
    basis = np.column_stack([np.sin(2 * math.pi * f * t[mid]), np.cos(2 * math.pi * f * t[mid])])
    (cs, cc), *_ = np.linalg.lstsq(basis, y[mid], rcond=None)
    (xs, xc), *_ = np.linalg.lstsq(basis, x[mid], rcond=None)
    return math.hypot(cs, cc) / math.hypot(xs, xc), math.atan2(cc, cs) - math.atan2(xc, xs)


@pytest.mark.parametrize("constants", CONSTANTS)
@pytest.mark.parametrize("cfc", CFC_CLASSES)
def test_coefficients_are_the_j211_recursion(cfc, constants):
    for dt in RATES:
        b, a = cfc_coefficients(cfc, dt, constants)
        a0, a1, a2, b1, b2 = j211_definition(cfc, dt, CORNER_CONSTANTS[constants])
        assert_close_to_scale(b, [a0, a1, a2], rel=SAME, what=f"b at dt = {dt}")
        assert_close_to_scale(a, [1.0, -b1, -b2], rel=SAME, what=f"a at dt = {dt}")
        # the same bilinear, pre-warped Butterworth as scipy's design at omega_d
        bs, as_ = signal.butter(2, cfc * CORNER_CONSTANTS[constants], fs=1 / dt)
        assert_close_to_scale(b, bs, rel=PULSE, what=f"b against scipy at dt = {dt}")
        assert_close_to_scale(a, as_, rel=PULSE, what=f"a against scipy at dt = {dt}")
        # 1 - b1 - b2 cancels: ~1e-12 at 100 kHz
        assert_close_to_scale(b.sum() / a.sum(), 1.0, rel=PULSE, what=f"DC gain at dt = {dt}")


def test_corner_constants():
    assert CFC_CLASSES == (60, 180, 600, 1000)
    assert CORNER_CONSTANTS["j211"] == 2.0775
    assert_close_to_scale(CORNER_CONSTANTS["iso6487"], 2.083333333333333, rel=SAME, what="ISO 6487 constant")


@pytest.mark.parametrize("padding", ["odd", "even", "constant"])
def test_dc_gain_is_one(padding):
    for cfc in CFC_CLASSES:
        y = cfc_filter(np.full(3000, -3.25), 1e-4, cfc, padding=padding)
        assert_close_to_scale(y, -3.25, rel=PULSE, what=f"CFC {cfc}")


@pytest.mark.parametrize("constants", CONSTANTS)
@pytest.mark.parametrize("cfc", CFC_CLASSES)
def test_frequency_response_inside_the_corridor(cfc, constants):
    fh, fn, floor = CORRIDOR[cfc]
    for dt in RATES:
        nyq = 0.5 / dt
        low = np.geomspace(0.1, fh, 200)
        g = two_pass_gain_db(cfc, dt, constants, low)
        assert np.all(g <= 0.5) and np.all(g >= -1.0)
        assert np.all(np.abs(g) <= 0.5)  # the band a, here up to F_H itself
        mid = np.geomspace(fh, fn, 50)
        g = two_pass_gain_db(cfc, dt, constants, mid)
        assert np.all(g <= 0.5) and np.all(g >= -4.0)
        high = np.geomspace(fn, 0.999 * nyq, 300)
        upper = np.maximum(0.5 - 9 * np.log2(high / fn), floor)  # -9 dB/octave from F_N down to g
        assert np.all(two_pass_gain_db(cfc, dt, constants, high) <= upper)


@pytest.mark.parametrize("constants", CONSTANTS)
@pytest.mark.parametrize("cfc", CFC_CLASSES)
def test_gain_of_a_filtered_sinusoid(cfc, constants):
    fh, fn, _ = CORRIDOR[cfc]
    dt = 1e-5
    for f, lo, hi in ((0.25 * fh, -0.5, 0.5), (fh, -1.0, 0.5), (fn, -4.0, 0.5), (2 * fn, -math.inf, 0.5 - 9)):
        ratio, phase = measured_gain(cfc, dt, constants, f)
        expected = 10 ** (two_pass_gain_db(cfc, dt, constants, [f])[0] / 20)
        # a gain fitted to 0.4 s of the filtered sinusoid: the fit's tolerance, not an accuracy
        assert_close_to_scale(ratio, expected, rel=1e-6, what=f"gain at {f} Hz")
        assert lo <= 20 * math.log10(ratio) <= hi
        assert abs(phase) < 1e-6  # zero phase


def test_three_db_near_fn():
    # two-pass gain 1 / (1 + (f / f_d)^4) in the analog limit: -3.01 dB at 0.8023 f_d = 1.6667 CFC for J211
    g = two_pass_gain_db(60, 1e-6, "j211", [100.0])[0]
    assert g == pytest.approx(-20 * math.log10(1 + (100 / (60 * 2.0775)) ** 4), abs=1e-4)
    assert g == pytest.approx(-3.0, abs=0.05)


def test_zero_phase_cross_correlation():
    dt = 1e-4
    t = np.arange(4000) * dt
    x = np.sin(2 * math.pi * 20 * t) + 0.5 * np.sin(2 * math.pi * 7 * t)
    y = cfc_filter(x, dt, 60)
    mid = slice(500, 3500)
    xc = np.correlate(y[mid] - y[mid].mean(), x[mid] - x[mid].mean(), mode="full")
    assert int(np.argmax(xc)) - (xc.size // 2) == 0


def test_padding_choices_differ_only_near_the_ends():
    dt = 1e-4
    t = np.arange(3000) * dt
    rng = np.random.default_rng(7)
    x = 40 * np.sin(2 * math.pi * 9 * t) + 5 + rng.normal(0, 2, t.size)
    ys = {p: cfc_filter(x, dt, 60, padding=p) for p in ("odd", "even", "constant", "none")}
    middle = slice(600, -600)  # 60 ms from each end: the filter's transient has decayed by ~1e-14
    scale = np.max(np.abs(ys["odd"]))
    for p in ("even", "constant", "none"):
        assert_close_to_scale(ys[p][middle], ys["odd"][middle], scale, PULSE, what=f"{p} padding in the middle")
        assert np.max(np.abs(ys[p][:20] - ys["odd"][:20])) > 1e-6
    # "none" is the bare recursion from a zero state
    b, a = cfc_coefficients(60, dt)
    bare = signal.lfilter(b, a, signal.lfilter(b, a, x)[::-1])[::-1]
    assert_close_to_scale(ys["none"], bare, rel=SAME, what="the bare recursion")


def test_pad_time_is_clipped_to_the_record():
    x = np.linspace(0.0, 1.0, 20)
    y = cfc_filter(x, 1e-4, 60, pad_time=1.0)
    assert y.shape == x.shape and np.all(np.isfinite(y))
    assert_close_to_scale(
        cfc_filter(x, 1e-4, 60, pad_time=0.0),
        cfc_filter(x, 1e-4, 60, pad_time=1e-4),
        rel=SAME,
        what="no padding is one sample's",
    )


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"cfc": 1000, "dt": 1e-3}, "dt"),
        ({"cfc": 600, "dt": 1e-3}, "cfc"),
        ({"cfc": 0, "dt": 1e-4}, "cfc"),
        ({"cfc": -60, "dt": 1e-4}, "cfc"),
        ({"cfc": float("nan"), "dt": 1e-4}, "cfc"),
        ({"cfc": 60, "dt": 0.0}, "dt"),
        ({"cfc": 60, "dt": 1e-4, "constants": "sae"}, "constants"),
    ],
)
def test_invalid_filter_arguments(kwargs, name):
    with pytest.raises(ValueError, match=name):
        cfc_coefficients(**kwargs)
    with pytest.raises(ValueError, match=name):
        cfc_filter(np.zeros(100), **kwargs)


def test_invalid_signals():
    with pytest.raises(ValueError, match="x"):
        cfc_filter([0.0, np.nan, 1.0], 1e-4, 60)
    with pytest.raises(ValueError, match="x"):
        cfc_filter([1.0], 1e-4, 60)
    with pytest.raises(ValueError, match="x"):
        cfc_filter(np.zeros((3, 3)), 1e-4, 60)
    with pytest.raises(ValueError, match="padding"):
        cfc_filter(np.zeros(10), 1e-4, 60, padding="zero")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="pad_time"):
        cfc_filter(np.zeros(10), 1e-4, 60, pad_time=-1.0)


def test_remove_bias():
    t = np.linspace(-0.05, 0.1, 1501)
    x = np.where(t >= 0, -300 * np.sin(np.pi * np.clip(t, 0, 0.08) / 0.08), 0.0) + 0.37
    y, bias = remove_bias(t, x)
    scale = np.max(np.abs(x))
    assert_close_to_scale(bias, 0.37, scale, SAME, what="bias")
    assert_close_to_scale(y[t < 0], 0.0, scale, SAME, what="pre-impact samples")
    y2, bias2 = remove_bias(t, x + np.where(t < -0.03, 5.0, 0.0), start=-0.03)
    assert_close_to_scale(bias2, 0.37, scale, SAME, what="bias of a window")
    assert_close_to_scale(y2[t >= -0.03], y[t >= -0.03], scale, SAME, what="a window's bias removed")
    with pytest.raises(ValueError, match="window"):
        remove_bias(t, x, start=0.2, end=0.3)
    with pytest.raises(ValueError, match="same length"):
        remove_bias(t, x[:-1])
    with pytest.raises(ValueError, match="non-decreasing"):
        remove_bias(t[::-1], x)


def test_detect_time_zero():
    t = np.array([-0.002, -0.001, 0.0, 0.001, 0.002])
    t0 = detect_time_zero(t, [0.0, 0.1, -0.4, -2.0, -5.0], threshold=1.0)
    assert_close_to_scale(t0, 0.000375, 0.004, PULSE, what="time zero, falling")
    t0 = detect_time_zero(t, [0.0, 0.5, 3.0, 0.0, 0.0], threshold=1.0)
    assert_close_to_scale(t0, -0.0008, 0.004, PULSE, what="time zero, rising")
    assert detect_time_zero(t, [2.0, 0.0, 0.0, 0.0, 0.0], threshold=1.0) == -0.002
    assert detect_time_zero(t, [0.0, 0.1, 0.2, 0.1, 0.0], threshold=1.0) is None
    assert detect_time_zero([0.0, 1.0, 1.0], [0.0, 0.0, 5.0], threshold=1.0) == 1.0
    with pytest.raises(ValueError, match="threshold"):
        detect_time_zero(t, np.zeros(5), threshold=0.0)


def test_integrate_constant_deceleration_stops_at_closed_form():
    v0, a = 15.6, 220.0
    stop = v0 / a
    t = np.concatenate((np.linspace(0.0, stop, 137), [stop + 0.01]))
    v, x = integrate(t, np.full(t.size, -a), v0=v0, x0=0.2)
    assert_close_to_scale(v[136], 0.0, v0, PULSE, what="velocity at the stop")
    assert_close_to_scale(x[136] - 0.2, v0**2 / (2 * a), rel=PULSE, what="stopping distance")
    assert_close_to_scale(v, v0 - a * t, rel=PULSE, what="velocity")
    assert_close_to_scale(x, 0.2 + v0 * t - a * t**2 / 2, rel=PULSE, what="displacement")


def test_integrate_half_sine_to_1e9():
    v0, amp, dur = 15.6, 400.0, 0.08
    t = np.linspace(0.0, dur, 40001)
    a = -amp * np.sin(np.pi * t / dur)
    v, x = integrate(t, a, v0=v0)
    w = np.pi / dur
    v_exact = v0 - amp / w * (1 - np.cos(w * t))
    x_exact = v0 * t - amp / w * (t - np.sin(w * t) / w)
    # the interpolant of 40,001 samples against the sine: its own O(dt^2) error (8e-10 here), not an accuracy
    assert_close_to_scale(v, v_exact, v0, 1e-9, what="velocity")
    assert_close_to_scale(x, x_exact, rel=1e-9, what="displacement")


def triangle_exact(t, v0, amp, tp, dur):
    """v and x of a = -amp t/tp (t <= tp), -amp (dur - t)/(dur - tp) (tp < t <= dur), 0 after."""
    s1 = np.minimum(t, tp)
    v = v0 - amp * s1**2 / (2 * tp)
    x = v0 * s1 - amp * s1**3 / (6 * tp)
    vp, xp = v0 - amp * tp / 2, v0 * tp - amp * tp**2 / 6
    q = np.clip(t - tp, 0, dur - tp)
    m = dur - tp
    v2 = vp - amp * (q - q**2 / (2 * m))
    x2 = xp + vp * q - amp * (q**2 / 2 - q**3 / (6 * m))
    tail = np.maximum(t - dur, 0)
    vend = vp - amp * m / 2
    return np.where(t <= tp, v, np.where(t <= dur, v2, vend)), np.where(
        t <= tp, x, np.where(t <= dur, x2, x2 + vend * tail)
    )


def test_integrate_is_exact_for_piecewise_linear_pulses():
    rng = np.random.default_rng(3)
    v0, amp, tp, dur = 15.6, 380.0, 0.031, 0.09
    t = np.unique(np.concatenate(([0.0, tp, dur, 0.12], rng.uniform(0, 0.12, 60))))
    a = np.interp(t, [0.0, tp, dur, 0.12], [0.0, -amp, 0.0, 0.0])
    v, x = integrate(t, a, v0=v0)
    ve, xe = triangle_exact(t, v0, amp, tp, dur)
    assert_close_to_scale(v, ve, v0, PULSE, what="velocity")
    assert_close_to_scale(x, xe, rel=PULSE, what="displacement")


def test_integrate_jump_at_a_repeated_time():
    t = np.array([0.0, 0.01, 0.01, 0.05, 0.05, 0.07])
    a = np.array([0.0, 0.0, -300.0, -300.0, 0.0, 0.0])
    v, x = integrate(t, a, v0=15.0)
    assert_close_to_scale(v, [15.0, 15.0, 15.0, 3.0, 3.0, 3.0], rel=PULSE, what="velocity")
    assert_close_to_scale(x[3], 0.15 + 15 * 0.04 - 150 * 0.04**2, x[5], PULSE, what="displacement at the jump's end")
    assert_close_to_scale(x[5], x[3] + 3 * 0.02, rel=PULSE, what="final displacement")
    with pytest.raises(ValueError, match="v0"):
        integrate(t, a, v0=np.inf)
