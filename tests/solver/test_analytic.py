# SPDX-License-Identifier: BSD-3-Clause
"""Solver against closed-form single-degree-of-freedom responses and the paper's preset."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from solver import (
    Body,
    Element,
    LinearModel,
    Load,
    Tabulated,
    batch_peaks,
    make_pulse,
    modal_analysis,
    paper_model,
    simulate,
)

from ..accuracy import BATCH, SINGLE_RUN, assert_close_to_scale, assert_not_above, assert_not_below
from .closed_form import sdof_response, segments, tabulated_segments

M, K = 2.0, 8.0e4  # wn = 200 rad/s
REGIMES = {
    "undamped": 0.0,
    "underdamped": 0.1 * 2 * math.sqrt(K * M),
    "critically_damped": 2 * math.sqrt(K * M),
    "overdamped": 3.0 * 2 * math.sqrt(K * M),
}
KINDS = ["half_sine", "haversine", "triangular", "rectangular"]


def sdof(m: float, c: float, k: float, pulse, x0: float = 0.0, v0: float = 0.0) -> LinearModel:
    return LinearModel(
        [Body("mass", m, x0, v0)],
        [Element("spring", "mass", "ground", k, c)],
        [Load("mass", pulse)] if pulse is not None else [],
    )


def check(res, m, c, k, segs, x0=0.0, v0=0.0, rel=SINGLE_RUN):
    x, v = sdof_response(m, c, k, segs, res.t, x0, v0)
    xf, vf = sdof_response(m, c, k, segs, np.linspace(0, res.t[-1], 200_001), x0, v0)
    scale_x, scale_v = np.max(np.abs(xf)), np.max(np.abs(vf))
    assert_close_to_scale(res.displacement[0], x, scale_x, rel, what="displacement")
    assert_close_to_scale(res.velocity[0], v, scale_v, rel, what="velocity")
    force = sum(res.applied_force) if res.applied_force.size else 0.0
    a = (force - c * v - k * x) / m
    assert_close_to_scale(res.acceleration[0], a, (k * scale_x + c * scale_v) / m, rel, what="acceleration")


@pytest.mark.parametrize("regime", sorted(REGIMES))
@pytest.mark.parametrize("kind", KINDS)
def test_sdof_closed_form_every_pulse_and_regime(kind, regime):
    c = REGIMES[regime]
    F, T = 1000.0, 0.0237  # T not on the output grid
    res = simulate(sdof(M, c, K, make_pulse(kind, peak_force=F, duration=T)), 0.3, 1e-3)
    assert res.success
    check(res, M, c, K, segments(kind, F, T))


@pytest.mark.parametrize("regime", sorted(REGIMES))
def test_sdof_tabulated_pulse_is_exact_for_its_piecewise_linear_shape(regime):
    c = REGIMES[regime]
    times = [0.002, 0.0105, 0.013, 0.0301, 0.04]
    forces = [500.0, 2000.0, -300.0, 800.0, 0.0]
    res = simulate(sdof(M, c, K, Tabulated(times, forces)), 0.2, 5e-4)
    check(res, M, c, K, tabulated_segments(times, forces))


@pytest.mark.parametrize("regime", sorted(REGIMES))
def test_sdof_free_vibration_from_initial_conditions(regime):
    c = REGIMES[regime]
    res = simulate(sdof(M, c, K, None, x0=0.01, v0=-3.0), 0.5, 1e-3)
    check(res, M, c, K, [], x0=0.01, v0=-3.0)


def test_very_stiff_light_body_stays_exact():
    m, k = 0.01, 1.0e9  # wn = 3.2e5 rad/s, 316 rad per output step
    for c, rel in ((0.0, SINGLE_RUN), (10.0, SINGLE_RUN), (2 * math.sqrt(k * m), 1e-8)):
        # at critical damping the closed form's roots differ in rounding only and it loses digits (2.5e-9 of the
        # scale; the solver agrees with 40-digit exponentials to 3e-14): its error bar, not the solver's
        res = simulate(sdof(m, c, k, make_pulse("rectangular", peak_force=1e4, duration=0.0101)), 0.05, 1e-3)
        assert np.all(np.isfinite(res.displacement))
        check(res, m, c, k, segments("rectangular", 1e4, 0.0101), rel=rel)


def test_nearly_critical_damping_matches_the_double_root_solution():
    c = 2 * math.sqrt(K * M) * (1 + 1e-10)
    res = simulate(sdof(M, c, K, make_pulse("half_sine", peak_force=1e3, duration=0.02)), 0.2, 1e-3)
    x, _ = sdof_response(M, 2 * math.sqrt(K * M), K, segments("half_sine", 1e3, 0.02), res.t)
    # the reference is the exactly critical solution, of a damping 1e-10 lower: not a truth beyond ~1e-10
    assert_close_to_scale(res.displacement[0], x, rel=1e-8, what="against the double-root solution")


def test_repeated_eigenvalues_two_identical_oscillators():
    bodies = [Body("a", M), Body("b", M)]
    elements = [Element("ka", "a", "ground", K, 10.0), Element("kb", "b", "ground", K, 10.0)]
    pulse = make_pulse("haversine", peak_force=500.0, duration=0.03)
    res = simulate(LinearModel(bodies, elements, [Load("a", pulse), Load("b", pulse)]), 0.2, 1e-3)
    x, _ = sdof_response(M, 10.0, K, segments("haversine", 500.0, 0.03), res.t)
    assert_close_to_scale(res.displacement[0], x, rel=SINGLE_RUN, what="a")
    assert_close_to_scale(res.displacement[1], x, rel=SINGLE_RUN, what="b")


def test_quasi_static_limit_gives_force_over_stiffness():
    wn = math.sqrt(K / M)
    T = 2000 * 2 * math.pi / wn  # pulse far slower than the oscillator
    c = 0.3 * 2 * math.sqrt(K * M)
    res = simulate(sdof(M, c, K, make_pulse("haversine", peak_force=1000.0, duration=T)), T, T / 2000)
    peak = res.peaks.max["mass.displacement"]
    assert_close_to_scale(peak.value, 1000.0 / K, rel=1e-4, what="quasi-static limit (physics, not accuracy)")
    assert peak.time == pytest.approx(T / 2, rel=1e-3)


def test_paper_preset_reproduces_the_corrected_model():
    res = simulate(paper_model(), 2.0, 1e-3)
    ch = res.peaks.body("chassis")
    for key, figure in (
        ("max_displacement", 0.33708),
        ("max_velocity", 3.7346),
        ("max_acceleration", 77.60),
        ("min_acceleration", -84.18),
    ):  # the figures docs/model.md prints, to their digits
        assert_close_to_scale(ch[key], figure, rel=1e-4, what=key)
    assert ch["t_max_displacement"] == pytest.approx(0.1563, rel=1e-3)


def test_peaks_do_not_depend_on_the_output_interval():
    coarse = simulate(paper_model(), 2.0, 1e-3).peaks
    fine = simulate(paper_model(), 2.0, 1e-4).peaks
    for name in coarse.max:
        scale = max(abs(fine.max[name].value), abs(fine.min[name].value))
        for a, b in ((coarse.max[name], fine.max[name]), (coarse.min[name], fine.min[name])):
            assert_close_to_scale(a.value, b.value, scale, SINGLE_RUN, what=name)
            assert abs(a.time - b.time) <= 1e-6, name


def test_peaks_lie_between_samples_and_beat_every_sample():
    res = simulate(paper_model(), 2.0, 1e-2)
    pk = res.peaks
    for name, series in res.channels.items():
        if name.startswith("energy."):
            continue
        scale = np.max(np.abs(series))
        assert_not_below(pk.max[name].value, series.max(), scale, SINGLE_RUN, what=f"max {name}")
        assert_not_above(pk.min[name].value, series.min(), scale, SINGLE_RUN, what=f"min {name}")
    fine = simulate(paper_model(), 2.0, 1e-4)
    x = fine.displacement[fine.body_names.index("chassis")]
    assert_not_below(
        pk.max["chassis.displacement"].value,
        x.max(),
        np.max(np.abs(x)),
        SINGLE_RUN,
        what="against a 100 times finer grid",
    )


def test_acceleration_extrema_include_one_sided_limits_at_pulse_jumps():
    F, T, c = 1000.0, 0.0105, 40.0
    res = simulate(sdof(M, c, K, make_pulse("rectangular", peak_force=F, duration=T)), 0.05, 1e-3)
    t = np.concatenate([np.linspace(0, 0.05, 500_001), [T - 1e-14]])
    segs = segments("rectangular", F, T)
    x, v = sdof_response(M, c, K, segs, t)
    force = np.where(t < T, F, 0.0)
    a = (force - c * v - K * x) / M
    pk = res.peaks
    scale = np.max(np.abs(a))
    # the exact extrema are not inside the 0.1 us samples of the closed form by more than the accuracy, and
    # not outside them by more than the samples can miss (the sampled maximum is 7e-12 low, the minimum 4e-11)
    assert_not_below(pk.max["mass.acceleration"].value, a.max(), scale, SINGLE_RUN, what="max")
    assert_not_above(pk.max["mass.acceleration"].value, a.max(), scale, 1e-9, what="max, against the samples")
    assert_not_above(pk.min["mass.acceleration"].value, a.min(), scale, SINGLE_RUN, what="min")
    assert_not_below(pk.min["mass.acceleration"].value, a.min(), scale, 1e-7, what="min, against the samples")


def test_settling_time_matches_a_brute_force_search():
    c = 0.05 * 2 * math.sqrt(K * M)
    res = simulate(sdof(M, c, K, None, x0=0.01), 1.0, 1e-3)
    t = np.linspace(0, 1.0, 1_000_001)
    x, _ = sdof_response(M, c, K, [], t, x0=0.01)
    last = t[np.nonzero(np.abs(x - x[-1]) > 0.02 * np.max(np.abs(x)))[0][-1]]
    assert res.peaks.settling_time["mass"] == pytest.approx(last, abs=1e-3)


def test_unsettled_body_reports_none():
    res = simulate(sdof(M, 0.0, K, None, x0=0.01), 0.5, 1e-3)
    assert res.peaks.settling_time["mass"] is None


def test_modal_analysis_of_a_single_oscillator():
    c = 0.07 * 2 * math.sqrt(K * M)
    modal = modal_analysis(sdof(M, c, K, None))
    assert_close_to_scale(modal.frequencies_hz[0], math.sqrt(K / M) / (2 * math.pi), rel=SINGLE_RUN, what="f")
    assert_close_to_scale(modal.damping_ratios[0], 0.07, rel=SINGLE_RUN, what="zeta")
    assert_close_to_scale(modal.pole_damping_ratios[0], 0.07, rel=SINGLE_RUN, what="pole zeta")
    assert_close_to_scale(modal.mode_shapes[0, 0], 1 / math.sqrt(M), rel=SINGLE_RUN, what="mode shape")


def test_modal_analysis_two_dof_closed_form():
    # m-k-m-k-ground chain: w^2 = (k/m)(3 -+ sqrt(5))/2
    m, k = 3.0, 5000.0
    model = LinearModel(
        [Body("a", m), Body("b", m)], [Element("ab", "a", "b", k, 0.0), Element("bg", "b", "ground", k, 0.0)]
    )
    f = modal_analysis(model).frequencies_hz
    expect = np.sqrt(k / m * (3 - np.array([math.sqrt(5), -math.sqrt(5)])) / 2) / (2 * math.pi)
    assert_close_to_scale(f, expect, expect, SINGLE_RUN, what="frequencies")


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_failed_solve_is_a_result_not_an_exception():
    model = LinearModel([Body("a", 1e-6, 1e300, 0.0)], [Element("s", "a", "ground", 1e12, 0.0)])
    res = simulate(model, 1.0, 0.1)
    assert not res.success and res.status == -1 and "finite" in res.message


@pytest.mark.parametrize(
    "bad",
    [
        lambda: Body("a", -1.0),
        lambda: Body("a", float("nan")),
        lambda: Element("e", "a", "ground", -1.0, 0.0),
        lambda: Element("e", "a", "a", 1.0, 0.0),
        lambda: LinearModel([Body("a", 1.0)], [Element("e", "a", "nowhere", 1.0, 0.0)]),
        lambda: LinearModel([Body("a", 1.0), Body("a", 2.0)], []),
        lambda: make_pulse("half_sine", peak_force=1.0, duration=0.0),
        lambda: make_pulse("sawtooth", peak_force=1.0, duration=1.0),
        lambda: Tabulated([0.0, 0.0], [1.0, 2.0]),
        lambda: simulate(paper_model(), 1.0, 0.0),
        lambda: simulate(paper_model(), 1.0, 5e-324),
        lambda: simulate(paper_model(), 1.0, 2.0),
        lambda: paper_model(k9="1"),
        lambda: LinearModel([Body("a", 1e-300)], [Element("e", "a", "ground", 1e300, 0.0)]),
    ],
)
def test_bad_input_raises_value_error(bad):
    with pytest.raises(ValueError):
        bad()


def test_batch_peaks_of_a_lightly_damped_oscillator_over_many_periods():
    # after the pulse one mode is live, so the batch search steps 2.7 rad of |lambda| (one sign change of
    # the derivative a step); every channel's extrema over 32 periods against the closed form, located by
    # root finding on the closed-form derivative on each side of the pulse's end
    c = 0.02 * 2 * math.sqrt(K * M)
    F, T, end = 1000.0, 0.0237, 1.0
    segs = segments("rectangular", F, T)
    bp = batch_peaks(sdof(M, c, K, make_pulse("rectangular", peak_force=F, duration=T)), end_time=end)

    def kinematics(t, force):
        x, v = sdof_response(M, c, K, segs, np.atleast_1d(np.asarray(t, dtype=float)))
        a = (force - c * v - K * x) / M
        return [x, v, a, (-c * a - K * v) / M]  # jerk: the force is constant on each side

    candidates: list[list[tuple[float, float]]] = [[], [], []]
    for lo, hi, force in ((0.0, T, F), (T, end, 0.0)):
        t = np.linspace(lo, hi, 200_001)
        rows = kinematics(t, force)
        for q in range(3):
            val = rows[q]
            candidates[q] += [(float(t[0]), float(val[0])), (float(t[-1]), float(val[-1]))]
            der = rows[q + 1]
            for i in np.nonzero(np.sign(der[:-1]) * np.sign(der[1:]) < 0)[0]:
                r = brentq(
                    lambda s, q=q, force=force: float(kinematics(s, force)[q + 1][0]),
                    t[i],
                    t[i + 1],
                    xtol=1e-15,
                    rtol=4 * np.finfo(float).eps,
                )
                candidates[q].append((r, float(kinematics(r, force)[q][0])))
    for q, quantity in enumerate(("displacement", "velocity", "acceleration")):
        j = bp.channels.index(f"mass.{quantity}")
        best_max = max(candidates[q], key=lambda p: p[1])
        best_min = min(candidates[q], key=lambda p: p[1])
        scale = max(abs(best_max[1]), abs(best_min[1]))
        assert_close_to_scale(bp.max[0, j], best_max[1], scale, BATCH, what=f"max {quantity}")
        assert_close_to_scale(bp.min[0, j], best_min[1], scale, BATCH, what=f"min {quantity}")
        assert bp.t_max[0, j] == pytest.approx(best_max[0], abs=1e-6)
        assert bp.t_min[0, j] == pytest.approx(best_min[0], abs=1e-6)
