# SPDX-License-Identifier: BSD-3-Clause
"""Solver invariants and agreement with an independent integrator (hypothesis, deterministic profile)."""

from __future__ import annotations

import math
from dataclasses import replace
from types import SimpleNamespace

import mpmath
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from solver import (
    BODY_QUANTITIES,
    PAPER_PARAMETERS,
    Body,
    Element,
    LinearModel,
    Load,
    batch_peaks,
    make_pulse,
    paper_model,
    simulate,
)
from solver.batch import _scenario

from ..accuracy import BATCH, ENERGY, SINGLE_RUN, assert_close_to_scale, assert_not_above, assert_not_below

KINDS = ["half_sine", "haversine", "triangular", "rectangular"]


@st.composite
def models(draw, damped: bool = True):
    n = draw(st.integers(1, 4))
    # within the range where an explicit reference integrator stays accurate to ~1e-10
    logm = st.floats(np.log(0.3), np.log(500.0))
    bodies = [
        Body(f"b{i}", float(np.exp(draw(logm))), draw(st.floats(-0.01, 0.01)), draw(st.floats(-2, 2))) for i in range(n)
    ]
    stiff = st.floats(np.log(1e3), np.log(1e6)).map(lambda v: float(np.exp(v)))
    damp = st.floats(0.0, 1000.0) if damped else st.just(0.0)
    elements = []
    for i in range(n):
        rear = "ground" if i == 0 else f"b{draw(st.integers(0, i - 1))}"
        elements.append(Element(f"e{i}", f"b{i}", rear, draw(stiff), draw(damp)))
    if n > 1 and draw(st.booleans()):
        elements.append(Element("extra", f"b{n - 1}", "ground", draw(stiff), draw(damp)))
    loads = []
    for _j in range(draw(st.integers(1, 2))):
        kind = draw(st.sampled_from(KINDS))
        pulse = make_pulse(kind, peak_force=draw(st.floats(1e3, 1e5)), duration=draw(st.floats(0.004, 0.25)))
        loads.append(Load(f"b{draw(st.integers(0, n - 1))}", pulse))
    return LinearModel(bodies, elements, loads)


def extremes(res) -> SimpleNamespace:
    """The exact extrema of every channel of a single run (``.max``, ``.min``), without the energies of peaks."""
    hi, lo = res.extrema()
    return SimpleNamespace(max=hi, min=lo)


def _segment_force(pulse, a: float, b: float):
    mid = 0.5 * (a + b)
    for seg in pulse.segments():
        if seg.start <= mid < seg.end:

            def force(t, seg=seg):
                s_ = t - seg.start
                return sum(
                    tm.a + tm.b * s_ if tm.kind == "poly" else tm.a * math.sin(tm.w * s_) + tm.b * math.cos(tm.w * s_)
                    for tm in seg.terms
                )

            return force
    return lambda t: 0.0


def reference(model: LinearModel, t: np.ndarray, rtol: float = 1e-12) -> np.ndarray:
    """States from DOP853 (atol 1e-14), integrated piecewise over the pulse segments."""
    A, Bz = model.state_matrices()
    pulses = [ld.pulse for ld in model.loads]
    cuts = sorted({0.0, float(t[-1]), *[float(x) for p in pulses for x in p.breakpoints() if 0 < x < t[-1]]})
    z = np.concatenate([model.x0, model.v0])
    out = np.zeros((z.size, t.size))
    for a, b in zip(cuts[:-1], cuts[1:], strict=False):
        forces = [_segment_force(p, a, b) for p in pulses]

        def rhs(time, y, forces=forces):
            return A @ y + Bz @ np.array([f(time) for f in forces])

        mask = (t >= a) & (t < b) if b < t[-1] else (t >= a)
        te = t[mask]
        extra = te.size == 0 or te[-1] < b
        sol = solve_ivp(
            rhs, (a, b), z, method="DOP853", rtol=rtol, atol=1e-14, t_eval=np.append(te, b) if extra else te
        )
        out[:, mask] = sol.y[:, :-1] if extra else sol.y
        z = sol.y[:, -1]
    return out


@given(models())
def test_agrees_with_dop853_on_random_models(model):
    end = 0.25
    res = simulate(model, end, 1e-3)
    ref = reference(model, res.t)
    # DOP853 itself is only trusted where tightening it changes nothing at the 1e-9 level
    # (the mpmath test below covers the draws where it is not)
    ref13 = reference(model, res.t, rtol=1e-13)
    peaks = np.max(np.abs(ref13), axis=1, keepdims=True) + 1e-12
    assume(np.max(np.abs(ref - ref13) / peaks) <= 1e-9)
    n = len(model.bodies)
    for got, want in ((res.displacement, ref[:n]), (res.velocity, ref[n:])):
        for g, w in zip(got, want, strict=False):
            # the tolerance is the reference's: DOP853 is trusted to 1e-9 (above), so 1e-8 is its error bar
            assert_close_to_scale(g, w, max(np.max(np.abs(w)), 1e-12), 1e-8, what="against DOP853")


def _mp_exact(model: LinearModel, times: list[float]) -> list[list[float]]:
    """States at ``times`` from 40-digit matrix exponentials of the augmented system."""
    mpmath.mp.dps = 40
    A, Bz = model.state_matrices()
    N = A.shape[0]
    pulses = [ld.pulse for ld in model.loads]
    cuts = sorted({0.0, *[float(x) for p in pulses for x in p.breakpoints()], max(times)})
    z = mpmath.matrix([*model.x0, *model.v0])
    states = {}
    for a, b in zip(cuts[:-1], cuts[1:], strict=False):
        terms = []
        for li, p in enumerate(pulses):
            for seg in p.segments():
                if seg.start <= a < seg.end:
                    terms += [(li, tm, a - seg.start) for tm in seg.terms]
        na = N + 2 * len(terms)
        Aa = mpmath.zeros(na, na)
        for i in range(N):
            for j in range(N):
                Aa[i, j] = mpmath.mpf(A[i, j])
        za = mpmath.zeros(na, 1)
        for i in range(N):
            za[i] = z[i]
        for j, (li, tm, d) in enumerate(terms):
            i0 = N + 2 * j
            if tm.kind == "poly":
                Aa[i0 + 1, i0] = 1
                za[i0], za[i0 + 1] = 1, mpmath.mpf(d)
            else:
                Aa[i0, i0 + 1], Aa[i0 + 1, i0] = mpmath.mpf(tm.w), -mpmath.mpf(tm.w)
                za[i0], za[i0 + 1] = mpmath.sin(tm.w * mpmath.mpf(d)), mpmath.cos(tm.w * mpmath.mpf(d))
            for i in range(N):
                Aa[i, i0] += mpmath.mpf(Bz[i, li]) * tm.a
                Aa[i, i0 + 1] += mpmath.mpf(Bz[i, li]) * tm.b
        for tt in times:
            if a <= tt < b or (tt == b == max(times)):
                states[tt] = mpmath.expm(Aa * (mpmath.mpf(tt) - a)) * za
        z = mpmath.expm(Aa * (mpmath.mpf(b) - a)) * za
    return [[float(states[tt][i]) for i in range(N)] for tt in times]


@settings(max_examples=12)
@given(models(), st.lists(st.integers(0, 250), min_size=3, max_size=3))
def test_matches_40_digit_matrix_exponentials(model, idx):
    res = simulate(model, 0.25, 1e-3)
    exact = np.array(_mp_exact(model, [float(res.t[i]) for i in idx])).T
    n = len(model.bodies)
    got = np.vstack([res.displacement, res.velocity])[:, idx]
    scale = np.max(np.abs(np.vstack([res.displacement, res.velocity])), axis=1, keepdims=True) + 1e-12
    assert_close_to_scale(got, exact, scale, SINGLE_RUN, what=f"{n} bodies against 40-digit exponentials")


@given(models(damped=False))
def test_energy_is_conserved_without_damping(model):
    res = simulate(model, 0.4, 1e-3)
    en = res.energy
    scale = max(en.initial, float(np.max(np.abs(en.external_work))), 1e-12)
    assert_close_to_scale(en.residual, 0.0, scale, ENERGY, what="residual")
    assert_close_to_scale(en.dissipated_total, 0.0, scale, ENERGY, what="dissipated without damping")
    end = max(ld.pulse.breakpoints()[-1] for ld in model.loads)
    after = res.t > end
    total = en.kinetic + en.elastic_total
    if after.sum() > 1:
        assert_close_to_scale(np.ptp(total[after]), 0.0, scale, ENERGY, what="spread of the energy after the pulse")


@given(models())
def test_energy_balance_residual_is_tiny_with_damping(model):
    res = simulate(model, 0.4, 1e-3)
    en = res.energy
    scale = max(en.initial, float(np.max(np.abs(en.external_work))), 1e-12)
    assert_close_to_scale(en.residual, 0.0, scale, ENERGY, what="residual")
    # dissipation never gives energy back
    assert_not_below(np.diff(en.dissipated_total), 0.0, scale, ENERGY, what="dissipated increments")


def test_paper_energy_balance():
    en = simulate(paper_model(), 2.0, 1e-3).energy
    assert_close_to_scale(en.residual, 0.0, en.external_work.max(), ENERGY, what="residual")


@given(models(), st.floats(-3.0, 3.0))
def test_linearity_in_the_loads(model, factor):
    base = simulate(model, 0.2, 1e-3)
    scaled_loads = [
        Load(ld.body, make_pulse(ld.pulse.kind, peak_force=factor * ld.pulse.peak_force, duration=ld.pulse.duration))
        for ld in model.loads
    ]
    zero_ic = [Body(b.name, b.mass) for b in model.bodies]
    forced = simulate(LinearModel(zero_ic, model.elements, scaled_loads), 0.2, 1e-3)
    free = simulate(LinearModel(model.bodies, model.elements, []), 0.2, 1e-3)
    unit = simulate(LinearModel(zero_ic, model.elements, model.loads), 0.2, 1e-3)
    scale = np.max(np.abs(base.displacement)) + np.max(np.abs(forced.displacement))
    assert_close_to_scale(forced.displacement, factor * unit.displacement, scale, SINGLE_RUN, what="scaled load")
    assert_close_to_scale(
        base.displacement, free.displacement + unit.displacement, scale, SINGLE_RUN, what="free plus forced"
    )


def test_superposition_of_two_loads():
    m = paper_model()
    p1 = make_pulse("triangular", peak_force=5e4, duration=0.05)
    p2 = make_pulse("haversine", peak_force=-2e4, duration=0.13)
    both = LinearModel(m.bodies, m.elements, [Load("bumper_beam", p1), Load("chassis", p2)])
    one = LinearModel(m.bodies, m.elements, [Load("bumper_beam", p1)])
    two = LinearModel(m.bodies, m.elements, [Load("chassis", p2)])
    r, r1, r2 = (simulate(x, 1.0, 1e-3) for x in (both, one, two))
    assert_close_to_scale(
        r.displacement,
        r1.displacement + r2.displacement,
        np.abs(r.displacement).max(),
        SINGLE_RUN,
        what="superposition",
    )


def test_left_right_symmetry_and_mirror():
    r = simulate(paper_model(), 2.0, 1e-3)
    i, j = r.body_names.index("crash_box_left"), r.body_names.index("crash_box_right")
    assert_close_to_scale(r.displacement[i], r.displacement[j], rel=SINGLE_RUN, what="left and right")
    left = dict(k1L=70_000.0, B1L=200.0, k2L=30_000.0, B2L=400.0, M2L=0.5)
    mirror = {k[:-1] + ("R" if k.endswith("L") else "L"): v for k, v in left.items()}
    a, b = simulate(paper_model(**left), 1.0, 1e-3), simulate(paper_model(**mirror), 1.0, 1e-3)
    assert_close_to_scale(
        a.displacement[i], b.displacement[j], np.abs(a.displacement[i]).max(), SINGLE_RUN, what="mirror, left box"
    )
    assert_close_to_scale(
        a.displacement[3], b.displacement[3], np.abs(a.displacement[3]).max(), SINGLE_RUN, what="mirror, chassis"
    )
    assert np.max(np.abs(a.displacement[i] - a.displacement[j])) > 1e-3  # x2L and x2R are separate DOFs


@pytest.mark.parametrize("kind", KINDS)
def test_batch_peaks_match_single_runs(kind):
    base = paper_model(make_pulse(kind, peak_force=72_000.0, duration=0.2))
    rng = np.random.default_rng(7)
    S = 20
    f = lambda shape: rng.uniform(0.5, 2.0, shape)  # noqa: E731
    P = {
        "masses": np.diag(base.M) * f((S, 4)),
        "stiffness": base.stiffnesses * f((S, 6)),
        "damping": base.dampings * f((S, 6)),
        "initial_displacement": np.zeros((S, 4)),
        "initial_velocity": rng.uniform(-5, 5, (S, 1)) * np.ones((S, 4)),
        "peak_force": 72_000.0 * f((S, 1)),
        "duration": 0.2 * f((S, 1)),
    }
    bp = batch_peaks(base, **{k: (v[:, 0] if k == "duration" else v) for k, v in P.items()})
    for s in range(S):
        pk = extremes(simulate(_scenario(base, P, s, kind), 2.0, 1e-3))
        for j, name in enumerate(bp.channels):
            scale = max(abs(pk.max[name].value), abs(pk.min[name].value))
            assert_close_to_scale(bp.max[s, j], pk.max[name].value, scale, BATCH, what=f"{s} max {name}")
            assert_close_to_scale(bp.min[s, j], pk.min[name].value, scale, BATCH, what=f"{s} min {name}")
            if abs(pk.max[name].value) > 1e-6 * scale:
                assert abs(bp.t_max[s, j] - pk.max[name].time) <= 1e-6, (s, name)


@pytest.mark.parametrize(
    "channels",
    [
        ["chassis.acceleration"],
        ["bumper_beam.velocity", "chassis.displacement"],
        ["crash_box_left.acceleration", "chassis.velocity", "chassis.acceleration", "crash_box_right.displacement"],
    ],
)
def test_batch_channel_subsets_agree_with_single_runs(channels):
    base = paper_model()
    rng = np.random.default_rng(3)
    S = 12
    k = base.stiffnesses * rng.uniform(0.3, 3.0, (S, 6))
    c = base.dampings * rng.uniform(0.3, 3.0, (S, 6))
    bp = batch_peaks(base, stiffness=k, damping=c, channels=channels)
    assert bp.channels == tuple(channels) and bp.max.shape == (S, len(channels))
    for s in range(S):
        m = LinearModel(
            base.bodies,
            [replace(e, stiffness=k[s, j], damping=c[s, j]) for j, e in enumerate(base.elements)],
            base.loads,
        )
        pk = extremes(simulate(m, 2.0, 1e-3))
        for j, name in enumerate(channels):
            scale = max(abs(pk.max[name].value), abs(pk.min[name].value))
            assert_close_to_scale(bp.max[s, j], pk.max[name].value, scale, BATCH, what=f"{s} max {name}")
            assert_close_to_scale(bp.min[s, j], pk.min[name].value, scale, BATCH, what=f"{s} min {name}")
    with pytest.raises(ValueError, match="unknown channels"):
        batch_peaks(base, channels=["chassis.jerk"])
    # one extremum per channel: the same values (to rounding: the search grid differs), the other side NaN
    ext = ["max", "min", "both", "max"][: len(channels)]
    one = batch_peaks(base, stiffness=k, damping=c, channels=channels, extrema=ext)
    for j, e in enumerate(ext):
        scale = np.maximum(np.abs(bp.max[:, j]), np.abs(bp.min[:, j]))
        if e != "min":
            assert_close_to_scale(one.max[:, j], bp.max[:, j], scale, BATCH, what=f"max {channels[j]}")
            np.testing.assert_allclose(one.t_max[:, j], bp.t_max[:, j], rtol=0, atol=1e-9)
        else:
            assert np.all(np.isnan(one.max[:, j]))
        if e != "max":
            assert_close_to_scale(one.min[:, j], bp.min[:, j], scale, BATCH, what=f"min {channels[j]}")
        else:
            assert np.all(np.isnan(one.min[:, j]) & np.isnan(one.t_min[:, j]))
    with pytest.raises(ValueError, match="extrema"):
        batch_peaks(base, channels=channels, extrema=["top"] * len(channels))


def test_batch_finds_a_maximum_between_close_derivative_roots():
    # found by fuzzing (review of issue 6): with 4 search points per period the derivative's two roots near
    # t = 0.0146 s fell in one interval and the maximum (0.011024 m) was reported as 0.010985 m
    bodies = [
        Body("b0", 290.93495313225617, 0.010901798653053801, 0.0),
        Body("b1", 231.3435469486556, 0.012246342222815874, 0.0),
    ]
    elements = [
        Element("e0", "b0", "b1", 574508.882303216, 2.5856891905018364),
        Element("e1", "b1", "ground", 712145.0953478403, 12835.504364841216),
        Element("g0", "b0", "ground", 4037.8910298941164, 8.314731669951053),
    ]
    m = LinearModel(
        bodies,
        elements,
        [Load("b0", make_pulse("half_sine", peak_force=-548.4218663972172, duration=0.2963249282393813))],
    )
    end = 6.404283242773614
    pk = extremes(simulate(m, end, 1e-4))
    bp = batch_peaks(m, end_time=end, channels=["b0.displacement"])
    ref = pk.max["b0.displacement"]
    scale = max(abs(ref.value), abs(pk.min["b0.displacement"].value))
    # simulate's own value when the bug was found: a pin, not an independent truth (the bug lost 3.5e-3)
    assert_close_to_scale(ref.value, 0.011024246410710448, scale, SINGLE_RUN, what="simulate, pinned")
    assert_close_to_scale(bp.max[0, 0], ref.value, scale, BATCH, what="batch")
    assert bp.t_max[0, 0] == pytest.approx(ref.time, abs=1e-6)


def test_batch_of_overdamped_models_with_an_all_real_spectrum():
    # LAPACK returns real eigenvalues and eigenvectors when every mode is overdamped; the compiled
    # modal pass takes complex ones
    m = LinearModel(
        [Body("a", 2.0, 0.0, 1.5), Body("b", 5.0)],
        [Element("ab", "a", "b", 1e4, 2e3), Element("bg", "b", "ground", 2e4, 4e3)],
        [Load("a", make_pulse("half_sine", peak_force=5e3, duration=0.05))],
    )
    S = 3
    stiff = np.array([[1e4, 2e4], [2e4, 1e4], [5e3, 3e4]])
    assert np.all(np.linalg.eigvals(m.state_matrices()[0]).imag == 0)
    bp = batch_peaks(m, stiffness=stiff, end_time=1.0)
    assert (bp.method == "modal").all()
    for s in range(S):
        sub = LinearModel(
            m.bodies, [replace(e, stiffness=float(stiff[s, j])) for j, e in enumerate(m.elements)], m.loads
        )
        assert np.all(np.linalg.eigvals(sub.state_matrices()[0]).imag == 0)
        pk = extremes(simulate(sub, 1.0, 1e-3))
        for j, name in enumerate(bp.channels):
            scale = max(abs(pk.max[name].value), abs(pk.min[name].value))
            assert_close_to_scale(bp.max[s, j], pk.max[name].value, scale, BATCH, what=f"{s} max {name}")
            assert_close_to_scale(bp.min[s, j], pk.min[name].value, scale, BATCH, what=f"{s} min {name}")


def test_batch_finds_a_maximum_in_the_last_sixteenth_of_a_single_step_piece():
    # seeded fuzz: the modes are slow against the triangular pulse's first half, which is one search step;
    # the first step's uniform points stopped at 15/16 of it, and a maximum 0.3 ms before the half's end,
    # with the derivative of one sign at both ends of the step, was lost (7e-8 of the channel's scale)
    bodies = [Body("b0", 116.936, 0.0, 0.14062), Body("b1", 108.245, 0.0, 0.10870), Body("b2", 97.244)]
    els = [
        Element("e0", "b0", "b1", 1514.34, 8.4162),
        Element("e1", "b1", "b2", 232.891, 0.31755),
        Element("e2", "b2", "ground", 25889.4, 31.734),
        Element("g0", "b0", "ground", 36598.5, 4.7276),
    ]
    m = LinearModel(bodies, els, [Load("b1", make_pulse("triangular", peak_force=-7735.8, duration=0.0329376))])
    bp = batch_peaks(m, end_time=0.34, channels=["b2.displacement"], extrema=["max"])
    pk = extremes(simulate(m, 0.34, 1e-4))
    ref, scale = pk.max["b2.displacement"], abs(pk.min["b2.displacement"].value)
    assert 0.0329376 / 2 * 15 / 16 < ref.time < 0.0329376 / 2
    assert_close_to_scale(bp.max[0, 0], ref.value, scale, BATCH, what="max b2.displacement")
    assert abs(bp.t_max[0, 0] - ref.time) <= 1e-6


def test_batch_matches_single_runs_on_random_chains():
    # seeded fuzz (review of issue 6): 1-3 bodies in a chain to ground, damping ratios down to 1e-4, random
    # initial states, every pulse shape, random channel subsets and extrema; trial 19 had a 9.5e-6 m
    # maximum right after t = 0 that a channel at rest hid inside its first search step
    rng = np.random.default_rng(1)
    for trial in range(30):
        n = int(rng.integers(1, 4))
        names = [f"b{i}" for i in range(n)]
        bodies = [
            Body(
                nm,
                float(rng.uniform(0.5, 300)),
                float(rng.normal() * 0.01 * rng.integers(0, 2)),
                float(rng.normal() * rng.integers(0, 2)),
            )
            for nm in names
        ]
        els = []
        for i in range(n):
            zeta = rng.choice([1e-4, 1e-3, 1e-2, 0.1, 0.5])
            k = float(10 ** rng.uniform(2, 6))
            els.append(
                Element(
                    f"e{i}",
                    names[i],
                    names[i + 1] if i + 1 < n else "ground",
                    k,
                    float(zeta * 2 * np.sqrt(k * bodies[i].mass)),
                )
            )
        if n > 1 and rng.random() < 0.5:
            els.append(Element("g0", names[0], "ground", float(10 ** rng.uniform(2, 5)), float(rng.uniform(0, 10))))
        kind = str(rng.choice(["half_sine", "haversine", "triangular", "rectangular"]))
        T = float(rng.uniform(0.005, 0.3))
        end = float(T * rng.uniform(1.5, 30))
        m = LinearModel(
            bodies,
            els,
            [Load(names[int(rng.integers(0, n))], make_pulse(kind, peak_force=float(rng.normal() * 1e4), duration=T))],
        )
        every = [f"{b}.{q}" for q in BODY_QUANTITIES for b in names]
        chans = list(rng.choice(every, size=int(rng.integers(1, len(every) + 1)), replace=False))
        ext = [str(rng.choice(["both", "max", "min"])) for _ in chans]
        bp = batch_peaks(m, end_time=end, channels=chans, extrema=ext)
        pk = extremes(simulate(m, end, min(1e-3, T / 50)))
        for j, (c, e) in enumerate(zip(chans, ext, strict=True)):
            scale = max(abs(pk.max[c].value), abs(pk.min[c].value), 1e-300)
            for side in ("max", "min"):
                if e in (side, "both"):
                    got, ref = getattr(bp, side)[0, j], getattr(pk, side)[c].value
                    assert_close_to_scale(got, ref, scale, BATCH, what=f"trial {trial} {side} {c}")


def test_batch_falls_back_on_defective_models():
    m = LinearModel(
        [Body("a", 1.0)],
        [Element("s", "a", "ground", 1e4, 200.0)],  # critically damped
        [Load("a", make_pulse("half_sine", peak_force=100.0, duration=0.05))],
    )
    bp = batch_peaks(m, damping=[[200.0], [150.0]])
    assert list(bp.method) == ["exact-expm", "modal"]
    pk = extremes(simulate(m, 2.0, 1e-3))
    scale = max(abs(pk.max["a.displacement"].value), abs(pk.min["a.displacement"].value))
    assert_close_to_scale(bp.max[0, 0], pk.max["a.displacement"].value, scale, BATCH, what="fallback")


def test_batch_falls_back_on_a_ramp_far_shorter_than_the_slowest_mode():
    # seeded fuzz (seventh session, pulses of 0.1-100 ms): a 0.12 ms triangular pulse on a chain whose slow
    # mode is 3.15 rad/s; the ramp's particular solution (P1 / lambda**2) and the modal response cancel, and
    # the modal sums were 1.5e-9 off a velocity peak. Ten times longer pulses stay modal
    bodies = [Body("b0", 0.20251372417595156), Body("b1", 120.67037102285977, -0.0022497849614023396)]
    els = [
        Element("e0", "b0", "b1", 227.75467501160782, 13.582849102465099),
        Element("e1", "b1", "ground", 1199.0357720189047, 0.07607577577105668),
    ]
    end = 0.995601095672476
    for T, method in ((0.00012060663473218286, "exact-expm"), (0.012060663473218286, "modal")):
        m = LinearModel(
            bodies,
            els,
            [
                Load("b1", make_pulse("triangular", peak_force=-13119.06, duration=T)),
                Load("b0", make_pulse("triangular", peak_force=-9633.90, duration=T)),
            ],
        )
        bp = batch_peaks(m, end_time=end)
        assert list(bp.method) == [method]
        pk = extremes(simulate(m, end, T / 50))
        for j, name in enumerate(bp.channels):
            scale = max(abs(pk.max[name].value), abs(pk.min[name].value))
            assert_close_to_scale(bp.max[0, j], pk.max[name].value, scale, BATCH, what=f"T = {T} max {name}")
            assert_close_to_scale(bp.min[0, j], pk.min[name].value, scale, BATCH, what=f"T = {T} min {name}")


def test_paper_parameters_are_table_1():
    assert PAPER_PARAMETERS["M3"] == 250.0 and PAPER_PARAMETERS["k3L"] == PAPER_PARAMETERS["k3R"] == 1e5


def test_single_run_finds_a_minimum_inside_its_first_search_step():
    # seeded fuzz of batch_peaks against simulate (seed 12, trial 366): an overdamped chain released from
    # rest dips to its minimum 0.28 ms after t = 0, inside the first 1 ms step; simulate's old grid (spaced by
    # oscillation only, first step not subdivided) reported the initial value, 7.7e-4 too high
    bodies = [
        Body("b0", 3.647775180703546, -0.009982005079645917, 0.0),
        Body("b1", 8.339488619674155, -0.015100648851330969, 0.0),
        Body("b2", 100.50300347621882, 0.0, 0.10750367841395406),
    ]
    els = [
        Element("e0", "b0", "b1", 2745225.540748752, 9493.45513165733),
        Element("e1", "b1", "b2", 5080781.492347809, 6509.310211880029),
        Element("e2", "b2", "ground", 277.11399552128313, 1668.855561610543),
    ]
    m = LinearModel(
        bodies, els, [Load("b1", make_pulse("rectangular", peak_force=906.2380523438165, duration=0.09285651635676313))]
    )
    coarse = extremes(simulate(m, 0.2, 1e-3)).min["b0.displacement"]
    dense = simulate(m, 0.2, 1e-6)
    sampled = float(dense.displacement[0].min())
    assert sampled < m.x0[0] - 4e-5  # the dip is real, far beyond rounding
    scale = float(np.max(np.abs(dense.displacement[0])))
    assert_not_above(coarse.value, sampled, scale, SINGLE_RUN, what="exact minimum against the 1 us samples")
    assert_close_to_scale(
        coarse.value,
        extremes(dense).min["b0.displacement"].value,
        scale,
        SINGLE_RUN,
        what="1 ms run against a 1 us run",
    )
    assert coarse.time == pytest.approx(float(dense.t[np.argmin(dense.displacement[0])]), abs=1e-6)
    bp = batch_peaks(m, end_time=0.2, channels=["b0.displacement"], extrema=["min"])
    assert_close_to_scale(bp.min[0, 0], coarse.value, scale, BATCH, what="batch")


def test_peaks_find_a_maximum_the_load_makes_right_after_the_start():
    # seeded fuzz (seed 14, trial 183): b1 starts at rest and its displacement peaks 0.32 ms later, when the
    # ramping half-sine overcomes the springs; no mode is faster than 140 rad/s, so the spacing rule alone
    # cannot see it; the batch found a lower maximum 27 us later and simulate kept the initial value
    bodies = [
        Body("b0", 1.2272302046221528, 0.008143500514952592, 1.9991118660167224),
        Body("b1", 0.20080236414383437, 0.013762020180847379, 0.0),
    ]
    els = [
        Element("e0", "b0", "b1", 672.8438019302142, 28.735591810880877),
        Element("e1", "b1", "ground", 374.931632857159, 0.0017353634578384511),
        Element("g0", "b0", "ground", 202.90477880406408, 60.357308308694314),
    ]
    m = LinearModel(
        bodies, els, [Load("b1", make_pulse("half_sine", peak_force=-20840.654096805436, duration=0.22209778122972165))]
    )
    dense = simulate(m, 0.002, 1e-7)
    sampled = float(dense.displacement[1].max())
    assert sampled > m.x0[1] + 4e-6
    coarse = extremes(simulate(m, 1.0, 1e-3)).max["b1.displacement"]
    bp = batch_peaks(m, end_time=1.0, channels=["b1.displacement"], extrema=["max"])
    scale = float(np.max(np.abs(dense.displacement[1])))
    for value, time, rel in ((coarse.value, coarse.time, SINGLE_RUN), (bp.max[0, 0], bp.t_max[0, 0], BATCH)):
        assert_not_below(value, sampled, scale, rel, what="exact maximum against the 0.1 us samples")
        # and not far above them: 0.1 us samples are within 1e-9 of the turn
        assert_not_above(value, sampled, scale, 1e-9, what="exact maximum against the 0.1 us samples")
        assert time == pytest.approx(float(dense.t[np.argmax(dense.displacement[1])]), abs=2e-7)


def test_batch_accelerations_keep_their_digits_in_a_stiff_chain():
    # seeded fuzz (seed 23, trial 394): a 2.4e6 N/m link between 0.15 kg and 1.9 kg bodies; accelerations
    # formed as M^-1 (K x + C v) from modal coefficients lost 2e-9 of the channel's scale to rounding, those
    # formed term by term as mu times the velocity coefficients agree with the expm propagation
    bodies = [
        Body("b0", 0.2556797858593719),
        Body("b1", 0.14603404446426294),
        Body("b2", 1.906014549047181, 0.0012075642265656358),
    ]
    els = [
        Element("e0", "b0", "b1", 226.41038407924074, 7.6084530962422585),
        Element("e1", "b1", "b2", 2367249.83400562, 5879.617908650152),
        Element("e2", "b2", "ground", 327.07224057275084, 249.6806859012372),
        Element("g0", "b0", "ground", 13098.217913878198, 95.74145111708803),
    ]
    m = LinearModel(
        bodies, els, [Load("b2", make_pulse("half_sine", peak_force=10714.106540067392, duration=0.26202582302762006))]
    )
    chans = [f"{b}.acceleration" for b in ("b0", "b1", "b2")]
    bp = batch_peaks(m, end_time=1.0, channels=chans)
    pk = extremes(simulate(m, 1.0, 0.26202582302762006 / 50))
    for j, c in enumerate(chans):
        scale = max(abs(pk.max[c].value), abs(pk.min[c].value))
        assert_close_to_scale(bp.max[0, j], pk.max[c].value, scale, BATCH, what=f"max {c}")
        assert_close_to_scale(bp.min[0, j], pk.min[c].value, scale, BATCH, what=f"min {c}")


def test_batch_keeps_a_heavy_body_exact_beside_a_light_nearly_undamped_one():
    # seeded fuzz (2026-12-15, seed 6, trial 41): a 0.11 kg body on a 2,600 rad/s mode with damping ratio 5e-4
    # beside a 345 kg one; with LAPACK's eigenvectors b3's velocity maximum came out 1.56e-9 of its scale low,
    # with the vectors from the null space of lam^2 M + lam C + K it agrees with the expm propagation
    bodies = [
        Body("b0", 14.219240220617152, 0.0, 0.2919648689416636),
        Body("b1", 2.4306305633420675, 0.0, 1.0219334240807194),
        Body("b2", 0.11158963787262323, -0.002247340620547042, 0.2740042697037122),
        Body("b3", 345.18643858809554, -0.008067792903996795, 0.0),
    ]
    els = [
        Element("e0", "b0", "b1", 2982352.4098852477, 19536.147727949163),
        Element("e1", "b1", "b2", 764117.1878330415, 0.272564604504839),
        Element("e2", "b2", "b3", 135.40970270367694, 0.0007774398932172926),
        Element("e3", "b3", "ground", 155984.2271974552, 146.75645111845125),
    ]
    m = LinearModel(
        bodies, els, [Load("b0", make_pulse("triangular", peak_force=8082.082396141177, duration=0.24506133114486053))]
    )
    end = 6.5777672938602825
    bp = batch_peaks(m, end_time=end)
    assert bp.method[0] == "modal"
    pk = extremes(simulate(m, end, 1e-3))
    for j, c in enumerate(bp.channels):
        scale = max(abs(pk.max[c].value), abs(pk.min[c].value))
        assert_close_to_scale(bp.max[0, j], pk.max[c].value, scale, BATCH, what=f"max {c}")
        assert_close_to_scale(bp.min[0, j], pk.min[c].value, scale, BATCH, what=f"min {c}")


def test_batch_finds_two_turns_in_the_first_step_after_a_fast_mode_dies():
    # review (helper fuzz, trial 419): the -7421 1/s mode dies at 1.5 ms, after which the search step grows to
    # 41 ms; the velocity of b1 turns at 7 ms and 24 ms, inside that one step, and the maximum -0.0057818 m
    # was reported as the initial value
    m = LinearModel(
        [Body("b0", 12.9, 0.014, -0.258), Body("b1", 136.0, -0.00579, 0.0), Body("b2", 0.194, -0.0164, -1.08)],
        [
            Element("e0", "b0", "b1", 1547.0, 0.0),
            Element("e1", "b1", "b2", 15200.0, 1439.0),
            Element("e2", "b2", "ground", 221.5, 0.0),
        ],
        [Load("b0", make_pulse("half_sine", peak_force=-15277.0, duration=0.1676))],
    )
    end = 0.2513
    dense = simulate(m, end, 1e-6)
    sampled = float(dense.displacement[1].max())
    assert sampled > m.x0[1] + 8e-6
    bp = batch_peaks(m, end_time=end, channels=["b1.displacement"], extrema=["max"])
    scale = float(np.max(np.abs(dense.displacement[1])))
    # the batch peak may be below a sampled value by up to its accuracy (the AMD failure: 2.9e-12 of it)
    assert_not_below(bp.max[0, 0], sampled, scale, BATCH, what="batch maximum against the 1 us samples")
    assert_not_above(bp.max[0, 0], sampled, scale, BATCH, what="batch maximum against the 1 us samples")
    assert bp.t_max[0, 0] == pytest.approx(float(dense.t[np.argmax(dense.displacement[1])]), abs=2e-6)


@pytest.mark.parametrize("kind", ["half_sine", "haversine", "triangular", "rectangular"])
def test_batch_free_floating_model_falls_back(kind):
    # review: a free-floating pair has a rigid-body (Jordan) mode that LAPACK splits into +-3.7e-6 with
    # condition number 2.9e5; the modal path returned 83,592 m for a triangular pulse
    m = LinearModel(
        [Body("a", 5.0), Body("b", 2.0)],
        [Element("e1", "a", "b", 4e5, 10.0)],
        [Load("a", make_pulse(kind, peak_force=1e3, duration=0.05))],
    )
    bp = batch_peaks(m, end_time=0.3)
    pk = extremes(simulate(m, 0.3, 1e-3))
    assert list(bp.method) == ["exact-expm"]
    for j, c in enumerate(bp.channels):
        scale = max(abs(pk.max[c].value), abs(pk.min[c].value))
        assert_close_to_scale(bp.max[0, j], pk.max[c].value, scale, BATCH, what=f"max {c}")
        assert_close_to_scale(bp.min[0, j], pk.min[c].value, scale, BATCH, what=f"min {c}")


def test_batch_fallback_keeps_to_the_sample_limit():
    # review: a 1e8 N/m spring on 1 kg over 30 s needs more than _MAX_SEARCH points, and its fallback asked
    # simulate for 15,000,001 samples (ValueError) instead of a coarser output grid
    m = LinearModel(
        [Body("a", 1.0)],
        [Element("e", "a", "ground", 1e8, 0.0)],
        [Load("a", make_pulse("half_sine", peak_force=1e3, duration=1e-4))],
    )
    bp = batch_peaks(m, end_time=30.0, channels=["a.displacement"])
    assert list(bp.method) == ["exact-expm"]
    # undamped: the free oscillation after the pulse reaches its amplitude in every period (0.63 ms)
    pk = extremes(simulate(m, 2e-3, 1e-6)).max["a.displacement"]
    assert_close_to_scale(bp.max[0, 0], pk.value, rel=BATCH, what="max a.displacement")


def test_batch_rejects_repeated_channels():
    with pytest.raises(ValueError, match="must not repeat"):
        batch_peaks(paper_model(), channels=["chassis.displacement"] * 2, extrema=["max", "min"])


def test_single_run_keeps_its_digits_in_a_stiff_light_body():
    # seeded fuzz (seed 17, trial 117): a 0.38 kg body on a 4.2e6 N/m link to a 249 kg one; the exponential of
    # the unbalanced state matrix (|A h| = 1e4 against rho h = 2.4) left 2.8e-8 of error in the acceleration
    # peak of a 1 ms run; balanced first (an exact power-of-two similarity), the run agrees with a 10 us one
    m = LinearModel(
        [Body("b0", 0.37626282420632706), Body("b1", 249.17975667092827)],
        [
            Element("e0", "b0", "b1", 4203167.777821005, 3772.72607119357),
            Element("e1", "b1", "ground", 9479.134269183669, 1536.882679532255),
        ],
        [Load("b0", make_pulse("triangular", peak_force=-8975.926947264508, duration=0.2436441690319933))],
    )
    coarse = extremes(simulate(m, 0.5, 1e-3))
    fine = extremes(simulate(m, 0.5, 1e-5))
    bp = batch_peaks(m, end_time=0.5, channels=["b0.acceleration"])
    for ref in (fine, coarse):
        scale = max(abs(ref.max["b0.acceleration"].value), abs(ref.min["b0.acceleration"].value))
        assert_close_to_scale(bp.max[0, 0], ref.max["b0.acceleration"].value, scale, BATCH, what="max")
        assert_close_to_scale(bp.min[0, 0], ref.min["b0.acceleration"].value, scale, BATCH, what="min")


def test_batch_finds_two_turns_of_a_plateau_within_one_search_step():
    # seeded fuzz: b2's velocity levels off near t = 0.12 s; its acceleration dips across zero and back
    # between two search samples (no sign change at the samples), hiding a maximum 8.5e-6 above the one found
    bodies = [
        Body("b0", 25.41875093636683),
        Body("b1", 34.92205633056178),
        Body("b2", 178.1332653113233, 0.0, 0.5491094847019258),
        Body("b3", 11.551272857455139, 0.0, 0.38392938919735137),
    ]
    els = [
        Element("e0", "b0", "b1", 45490.10967903597, 0.2150629459483363),
        Element("e1", "b1", "b2", 8910.411043926693, 557.8260270052552),
        Element("e2", "b2", "b3", 365006.24828650575, 1.6126965600051473),
        Element("e3", "b3", "ground", 576.9271965292003, 81.63481773113381),
    ]
    m = LinearModel(
        bodies, els, [Load("b3", make_pulse("half_sine", peak_force=5589.665161724003, duration=0.1315195403792244))]
    )
    end = 0.4125405820019457
    fine = extremes(simulate(m, end, 1e-5))
    ref, scale = fine.max["b2.velocity"], max(abs(fine.max["b2.velocity"].value), abs(fine.min["b2.velocity"].value))
    bp = batch_peaks(m, end_time=end, channels=["b2.velocity"])
    assert ref.time == pytest.approx(0.12214794, abs=1e-6)
    assert_close_to_scale(bp.max[0, 0], ref.value, scale, BATCH, what="batch")
    assert bp.t_max[0, 0] == pytest.approx(ref.time, abs=1e-6)
    # a single run's search grid has the same hole where the output interval sets it (7 ms: 1.4e-6 low)
    for h in (4.3e-3, 7e-3, 2e-2):
        got = extremes(simulate(m, end, h)).max["b2.velocity"]
        assert_close_to_scale(got.value, ref.value, scale, SINGLE_RUN, what=f"h = {h}")
        assert got.time == pytest.approx(ref.time, abs=1e-6)
