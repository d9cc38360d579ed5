# SPDX-License-Identifier: BSD-3-Clause
"""Event solver for crush and contact laws: closed forms, the adaptive cross-check, energy, peaks, validation."""

from __future__ import annotations

import functools
import math
from unittest import mock

import numpy as np
import pytest
from hypothesis import Phase, example, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import solver.adaptive as adaptive_module
from solver import (
    Body,
    Contact,
    ElasticPlastic,
    Element,
    NonlinearModel,
    barrier_four_mass,
    camry_sdof,
    paper_model,
    simulate,
    simulate_adaptive,
)

from ..accuracy import (
    ADAPTIVE,
    ENERGY,
    SAME,
    SINGLE_RUN,
    assert_close_to_scale,
    assert_not_above,
    assert_not_below,
)

RTOL = 1e-9  # closed-form event times, relative (docs/model.md: events located "far below the required 1e-9 s")


def rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


def single(element, m: float, v0: float) -> NonlinearModel:
    """One body ``car`` hitting the barrier at ``v0`` through ``element``."""
    return NonlinearModel([Body("car", m, 0.0, -v0)], [element])


# ---------------------------------------------------------------------------------------------
# 1. closed forms
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("m, v0, fc", [(1000.0, 15.0, 2.0e5), (1500.0, 10.0, 3.3e5), (800.0, 20.0, 1.7e5)])
def test_rigid_plastic_crush_stops_without_rebound(m, v0, fc):
    res = simulate(single(ElasticPlastic("s", "barrier", "car", curve=((0.0, fc), (1.0, fc))), m, v0), 0.3, 1e-3)
    assert res.success
    crush = m * v0**2 / (2 * fc)
    t_stop = 2 * crush / v0
    im = res.impact
    assert im.time_of_contact == 0.0
    assert_close_to_scale(im.impact_speed, v0, rel=SINGLE_RUN, what="impact speed")
    assert_close_to_scale(im.dynamic_crush, crush, rel=SINGLE_RUN, what="dynamic crush")
    assert rel(im.time_of_dynamic_crush, t_stop) <= RTOL
    assert im.time_of_separation is None
    assert_close_to_scale(im.coefficient_of_restitution, 0.0, 1.0, SINGLE_RUN, what="restitution")
    assert_close_to_scale(res.velocity[0, -1], 0.0, v0, SINGLE_RUN, what="final velocity")
    assert [e[1:4] for e in res.events] == [("s", "plastic", "locked")]
    assert rel(res.events[0][0], t_stop) <= RTOL
    # it stays crushed: locked at the largest deformation, all the kinetic energy plastic
    after = res.t > t_stop
    assert_close_to_scale(res.displacement[0, after], -crush, rel=SINGLE_RUN, what="locked displacement")
    assert_close_to_scale(res.peaks.permanent_set["s"], crush, rel=SINGLE_RUN, what="permanent set")
    assert_close_to_scale(res.peaks.plastic_energy["s"], 0.5 * m * v0**2, rel=SINGLE_RUN, what="plastic energy")


@pytest.mark.parametrize(
    "m, v0, k, ku", [(1000.0, 15.0, 1.0e6, 4.0e6), (1719.0, 15.86, 7.8e5, 2.9e7), (500.0, 8.0, 3.0e5, 3.0e5)]
)
def test_linear_loading_stiffer_unloading(m, v0, k, ku):
    el = ElasticPlastic("s", "barrier", "car", stiffness=k, unloading_stiffness=ku)
    res = simulate(single(el, m, v0), 0.3, 1e-3)
    assert res.success
    im = res.impact
    crush = v0 * math.sqrt(m / k)
    assert_close_to_scale(im.coefficient_of_restitution, math.sqrt(k / ku), 1.0, SINGLE_RUN, what="restitution")
    assert_close_to_scale(im.rebound_velocity, v0 * math.sqrt(k / ku), v0, SINGLE_RUN, what="rebound velocity")
    assert_close_to_scale(im.dynamic_crush, crush, rel=SINGLE_RUN, what="dynamic crush")
    assert rel(im.time_of_dynamic_crush, 0.5 * math.pi * math.sqrt(m / k)) <= RTOL
    assert_close_to_scale(
        res.peaks.permanent_set["s"],
        crush * (1 - k / ku) if ku > k else 0.0,
        crush,
        SINGLE_RUN,
        what="permanent set, of the crush",
    )
    t_sep = 0.5 * math.pi * (math.sqrt(m / k) + math.sqrt(m / ku))
    assert rel(im.time_of_separation, t_sep) <= RTOL
    assert [e[1:4] for e in res.events] == [("s", "elastic", "unloading"), ("s", "unloading", "open")]
    assert rel(res.events[1][0], t_sep) <= RTOL


@pytest.mark.parametrize(
    "m, v0, k, zeta", [(1000.0, 12.0, 2.0e6, 0.2), (300.0, 7.0, 5.0e5, 0.05), (1500.0, 16.0, 1.0e6, 0.6)]
)
def test_kelvin_contact_separates_where_the_force_vanishes(m, v0, k, zeta):
    wn = math.sqrt(k / m)
    c = 2 * zeta * wn * m
    wd = wn * math.sqrt(1 - zeta**2)

    def x(t):  # deformation
        return v0 / wd * math.exp(-zeta * wn * t) * math.sin(wd * t)

    def xd(t):
        return v0 * math.exp(-zeta * wn * t) * (math.cos(wd * t) - zeta * wn / wd * math.sin(wd * t))

    t_sep = brentq(lambda t: k * x(t) + c * xd(t), 1e-9 / wn, math.pi / wd, xtol=1e-15)
    d_sep, v_reb = x(t_sep), -xd(t_sep)
    assert d_sep > 0 and v_reb > 0
    end = 0.2
    res = simulate(single(Contact("c", "barrier", "car", k, c), m, v0), end, 1e-3)
    assert res.success
    im = res.impact
    assert rel(im.time_of_separation, t_sep) <= RTOL
    assert_close_to_scale(im.rebound_velocity, v_reb, v0, SINGLE_RUN, what="rebound velocity")
    assert_close_to_scale(im.coefficient_of_restitution, v_reb / v0, 1.0, SINGLE_RUN, what="restitution")
    assert_close_to_scale(
        im.dynamic_crush,
        v0 / wd * math.exp(-zeta * wn * math.atan2(wd, zeta * wn) / wd) * math.sin(math.atan2(wd, zeta * wn)),
        rel=SINGLE_RUN,
        what="dynamic crush",
    )
    assert [e[1:4] for e in res.events] == [("c", "elastic", "open")]
    # free flight after separation started from the (positive) closed-form deformation at separation
    after = res.t > t_sep
    assert after.any()
    flight = d_sep - v_reb * (res.t[after] - t_sep)
    assert_close_to_scale(res.deformation[0, after], flight, d_sep + v_reb * end, SINGLE_RUN, what="free flight")
    assert np.all(res.force[0, after] == 0.0)
    assert all(s == "open" for s in np.array(res.state_names("c"))[after])


@pytest.mark.parametrize(
    "m, v0, k, fy, kh",
    [(1200.0, 14.0, 3.0e6, 2.0e5, 4.0e5), (900.0, 9.0, 5.0e6, 1.5e5, 0.0), (1600.0, 18.0, 2.0e6, 3.0e5, 1.0e6)],
)
def test_bilinear_yield_onset_and_crush_by_energy(m, v0, k, fy, kh):
    el = ElasticPlastic(
        "s", "barrier", "car", stiffness=k, yield_force=fy, hardening_stiffness=kh, unloading_stiffness=10 * k
    )
    res = simulate(single(el, m, v0), 0.3, 1e-3)
    assert res.success
    w = math.sqrt(k / m)
    dy = fy / k
    assert v0 / w > dy  # it does yield
    t_yield = math.asin(dy * w / v0) / w
    # 0.5 m v0^2 = 0.5 fy dy + fy u + 0.5 kh u^2, u = C - dy
    e_left = 0.5 * m * v0**2 - 0.5 * fy * dy
    u = e_left / fy if kh == 0 else (math.sqrt(fy**2 + 2 * kh * e_left) - fy) / kh
    crush = dy + u
    # time of crush: on the hardening branch from the yield velocity
    vy = v0 * math.cos(w * t_yield)
    s_star = m * vy / fy if kh == 0 else math.atan2(vy * math.sqrt(m / kh), fy / kh) / math.sqrt(kh / m)
    assert res.events[0][1:4] == ("s", "elastic", "plastic")
    assert rel(res.events[0][0], t_yield) <= RTOL
    assert res.events[1][1:4] == ("s", "plastic", "unloading")
    im = res.impact
    assert_close_to_scale(im.dynamic_crush, crush, rel=SINGLE_RUN, what="dynamic crush")
    assert rel(im.time_of_dynamic_crush, t_yield + s_star) <= RTOL
    assert rel(res.events[1][0], t_yield + s_star) <= RTOL


@pytest.mark.parametrize("gap, v0", [(0.03, 14.0), (0.0123, 5.5), (0.2, 19.0)])
def test_gap_contact_closes_at_gap_over_speed(gap, v0):
    res = simulate(single(Contact("c", "barrier", "car", 3.0e6, 100.0, gap=gap), 1200.0, v0), 0.1, 1e-3)
    assert res.success
    im = res.impact
    assert rel(im.time_of_contact, gap / v0) <= RTOL
    assert_close_to_scale(im.impact_speed, v0, rel=SINGLE_RUN, what="impact speed")
    assert res.events[0][1:4] == ("c", "open", "elastic")
    assert rel(res.events[0][0], gap / v0) <= RTOL
    before = res.t < gap / v0
    assert_close_to_scale(res.displacement[0, before], -v0 * res.t[before], gap, SINGLE_RUN, what="free approach")
    assert np.all(res.force[0, before] == 0.0)


# ---------------------------------------------------------------------------------------------
# 2. agreement with the adaptive integrator on random nonlinear models
# ---------------------------------------------------------------------------------------------

END = 0.2
AGREE = 1e-7  # a reference off by more (displacement, velocity, of their peaks) is refined; the verdict: ADAPTIVE
EVENT_DT = 1e-7  # [s] event times when both event sequences match (plus their conditioning, see below)
NO_SHRINK = (Phase.explicit, Phase.generate)  # a failing draw is reported as drawn: shrinking costs minutes
HYSTERESIS = 1e-10  # simulate_adaptive fires an event once its guard exceeds this times |guard row| @ |state|

# The reference is simulate_adaptive (DOP853, rtol 1e-12). As shipped it agrees with the exact solver on most
# draws; where it does not, the reference is refined, not the tolerance loosened. solve_ivp looks for events only
# at the ends of its steps, so it misses a guard that rises and falls back within one step (MISSED_SEPARATION
# below): REFINED caps the steps at 0.1 ms. Where even that disagrees, a TWIN with 5 us steps and a 10 times
# smaller event hysteresis runs up to the disagreement, and the comparison goes as far as REFINED and TWIN agree
# to a third of the tolerance. They part where REFINED steps over a shorter excursion, where a grazing event
# (quasi-static unloading, a reload at a turning point) moves with the hysteresis (1e-10 of the body
# displacements, metres) and changes what follows at the 1e-6 level, or where a light body rattling on a stiff
# element makes the response chaotic; up to there the response is determined to better than the tolerance.
SHIPPED: dict = {}
REFINED = {"max_step": 1e-4, "max_events": 3000}
TWIN = {"max_step": 5e-6, "hysteresis": 1e-11, "max_events": 3000}


def logu(lo: float, hi: float):
    return st.floats(math.log(lo), math.log(hi)).map(lambda v: float(math.exp(v)))


@st.composite
def crash_models(draw):
    """1-4 bodies in a chain from the barrier (barrier -> b0 -> b1 ...), every link a random law."""
    n = draw(st.integers(1, 4))
    v0 = draw(st.floats(5.0, 20.0))
    bodies = [Body(f"b{i}", draw(logu(1.0, 2000.0)), 0.0, -v0) for i in range(n)]
    elements = []
    for i in range(n):
        front, rear, name = ("barrier" if i == 0 else f"b{i - 1}"), f"b{i}", f"e{i}"
        law = draw(st.sampled_from(["linear", "bilinear", "curve", "contact"]))
        k = draw(logu(1e4, 1e7))
        m = min(bodies[max(i - 1, 0)].mass, bodies[i].mass)
        # damping ratio; contacts keep some: an undamped contact that separates where its bodies started
        # (gap 0 at the barrier) has a zero hysteresis scale there, and simulate_adaptive chatters
        zeta = draw(st.floats(1e-3, 0.1) if law == "contact" else st.one_of(st.just(0.0), st.floats(1e-3, 0.1)))
        c = zeta * 2 * math.sqrt(k * m)
        # unloading / loading slope; at the barrier a permanent set of 0 (ratio 1) puts the switching at the
        # barrier plane, where the hysteresis scale of simulate_adaptive is zero and it chatters
        ku_factor = st.floats(1.05 if i == 0 else 1.0, 20.0)
        if law == "linear":
            elements.append(Element(name, front, rear, k, c))
        elif law == "contact":
            gap = draw(st.one_of(st.just(0.0), st.floats(1e-4, 0.02)))
            elements.append(Contact(name, front, rear, k, c, gap=gap))
        elif law == "bilinear":
            fy = k * draw(logu(1e-3, 0.1))
            kh = k * draw(st.floats(0.0, 0.5))
            ku = max(k, kh) * draw(ku_factor)
            elements.append(
                ElasticPlastic(
                    name,
                    front,
                    rear,
                    stiffness=k,
                    yield_force=fy,
                    hardening_stiffness=kh,
                    unloading_stiffness=ku,
                    damping=c,
                )
            )
        else:
            npts = draw(st.integers(2, 5))
            d = np.cumsum([0.0] + [draw(logu(1e-3, 0.1)) for _ in range(npts - 1)]).tolist()
            f = [0.0]
            for j in range(npts - 1):
                f.append(f[-1] + k * draw(st.floats(0.05 if j == 0 else 0.0, 1.0)) * (d[j + 1] - d[j]))
            ku = float(np.max(np.diff(f) / np.diff(d))) * draw(ku_factor)  # the slopes as the law sees them
            elements.append(
                ElasticPlastic(
                    name, front, rear, curve=tuple(zip(d, f, strict=True)), unloading_stiffness=ku, damping=c
                )
            )
    return NonlinearModel(bodies, elements)


def deviation(a, b) -> np.ndarray:
    """Per sample (on the shorter run), the larger of the displacement and velocity differences of two runs,
    relative to the peaks of the first; inf where either has no value."""
    k = min(a.t.size, b.t.size)
    dx = np.max(np.abs(a.displacement[:, :k] - b.displacement[:, :k]), axis=0) / np.max(np.abs(a.displacement))
    dv = np.max(np.abs(a.velocity[:, :k] - b.velocity[:, :k]), axis=0) / np.max(np.abs(a.velocity))
    return np.where(np.isfinite(dx) & np.isfinite(dv), np.maximum(dx, dv), np.inf)


def errors(res, ref, upto: int | None = None) -> tuple[float, float]:
    sl = slice(None, upto)
    ex = float(np.max(np.abs(res.displacement[:, sl] - ref.displacement[:, sl])) / np.max(np.abs(res.displacement)))
    ev = float(np.max(np.abs(res.velocity[:, sl] - ref.velocity[:, sl])) / np.max(np.abs(res.velocity)))
    return ex, ev


def adaptive(model, h, end=END, max_step=math.inf, hysteresis=HYSTERESIS, **kw):
    """simulate_adaptive with solve_ivp's ``max_step`` and the event hysteresis set.

    simulate_adaptive takes the hysteresis as ``HYSTERESIS * |guard|`` (the guard's terms in absolute value at
    the phase start); patching its ``HYSTERESIS`` changes only the hysteresis.
    """
    with (
        mock.patch.object(adaptive_module, "solve_ivp", functools.partial(solve_ivp, max_step=max_step)),
        mock.patch.object(adaptive_module, "HYSTERESIS", hysteresis),
    ):
        return simulate_adaptive(model, end, h, **kw)


# DOP853 with natural steps misses the separation of e1 below its permanent set at 29.64 ms (it recloses at
# 30.17 ms) and recloses it early through its damper at 30.16 ms; the exact solver, Radau, LSODA and capped
# DOP853 agree on 30.17 ms.
MISSED_SEPARATION = NonlinearModel(
    [Body("b0", 3.7026089335098784, 0.0, -14.310561151235515), Body("b1", 2.108548929987587, 0.0, -14.310561151235515)],
    [
        Element("e0", "barrier", "b0", 50966.954929366315, 6.3555516657030005),
        ElasticPlastic(
            "e1",
            "b0",
            "b1",
            stiffness=208156.82207576174,
            yield_force=313.4790530672571,
            hardening_stiffness=86567.46717676979,
            unloading_stiffness=2442057.572328369,
            damping=28.325267383387825,
        ),
    ],
)


def event_time_tolerance(res, t: float, name: str, ex: float, ev: float, hysteresis: float) -> float:
    """How far the reference may put an event: EVENT_DT plus the shift of its guard's crossing.

    The guard g (of the exact system just before the event) is crossed at the rate g' of the exact state. The
    reference fires once g exceeds ``hysteresis * |g row| @ |state|`` and its trajectory differs from the
    exact one by ``ex`` (displacements) and ``ev`` (velocities) of their peaks; over |g'| that is a time. It is
    large for grazing events: reloads at a turning point, quasi-static unloading, bodies touching at equal speed.
    """
    model = res.model
    n, j = len(model.bodies), model.element_names.index(name)
    before = [p for p in res.phases if p.end == t and p.system is not None and p.z_end is not None]
    if not before:  # at the start
        return EVENT_DT
    ph = before[-1]
    rows = [g for g, (jj, _) in enumerate(ph.system.tags) if jj == j]
    if not rows:  # switched by the settling of another element's event
        return EVENT_DT
    z = ph.z_end
    row = ph.system.guards[max(rows, key=lambda g: ph.system.guards[g] @ z)]  # the one that fired: at zero
    x_peak, v_peak = np.max(np.abs(res.displacement)), np.max(np.abs(res.velocity))
    shift = (
        hysteresis * np.abs(row) @ np.abs(z)
        + np.abs(row[:n]).sum() * ex * x_peak
        + np.abs(row[n : 2 * n]).sum() * ev * v_peak
    )
    rate = abs(row @ (ph.A @ z))
    return EVENT_DT + (2 * shift / rate if rate > 0 else math.inf)


def disagreement(res, ref, kw: dict, ns: int, agree: float = AGREE) -> tuple[str, int] | None:
    """Why ``ref`` does not confirm ``res`` to ``agree`` on its first ``ns`` samples, and the sample where it shows."""
    dev = deviation(res, ref)[:ns]
    if np.any(dev > agree):
        k = int(np.argmax(dev > agree))
        return f"displacement or velocity {dev[k]:.2e} of peak at t = {res.t[k]} s ({ref.message})", k
    ex, ev = errors(res, ref, ns)
    window = res.t[ns - 1]
    events = [e for e in res.events if e[0] < window]
    ref_events = [e for e in ref.events if e[0] < window]
    if [e[1:] for e in events] != [e[1:] for e in ref_events]:
        return None  # a grazing event seen by one only: the trajectories decide
    for (t, name, *_), (t_ref, *_) in zip(events, ref_events, strict=True):
        tol = event_time_tolerance(res, t, name, ex, ev, kw.get("hysteresis", HYSTERESIS))
        if abs(t - t_ref) > tol:
            return f"{name} event at {t} s, reference {t_ref} s (tolerance {tol:.1e} s)", int(np.searchsorted(res.t, t))
    return None


@settings(max_examples=20, phases=NO_SHRINK)
@given(crash_models(), st.sampled_from([1e-4, 5e-4]))
@example(MISSED_SEPARATION, 5e-4)
def test_exact_solver_agrees_with_adaptive_integrator(model, h):
    res = simulate(model, END, h)
    assert res.success, res.message
    ns = res.t.size
    ref = adaptive(model, h, **SHIPPED)
    if disagreement(res, ref, SHIPPED, ns) is not None:
        ref = adaptive(model, h, **REFINED)
        found = disagreement(res, ref, REFINED, ns)
        if found is not None:
            # ill conditioned? compare where the refined reference and its twin agree (a failed run has no
            # samples after it stopped: the window ends there too); the twin runs up to the disagreement
            twin = adaptive(model, h, end=res.t[min(found[1] + 1, ns - 1)], **TWIN)
            split = np.nonzero(deviation(ref, twin) > AGREE / 3)[0]
            if split.size:
                ns = max(int(split[0]), 1)
        found = disagreement(res, ref, REFINED, ns, ADAPTIVE)
        assert found is None, f"{found[0]} (compared up to t = {res.t[ns - 1]} s); h = {h!r}, model = {model!r}"
    # the trajectories over the window compared, through the one helper
    k = min(ns, ref.t.size)
    for quantity in ("displacement", "velocity"):
        got = getattr(res, quantity)
        assert_close_to_scale(
            got[:, :k],
            getattr(ref, quantity)[:, :k],
            np.max(np.abs(got)),
            ADAPTIVE,
            what=f"{quantity} against simulate_adaptive up to t = {res.t[k - 1]} s",
        )


# A light body (1 kg) on a stiff-unloading crush element behind which a 30 kg body keeps pushing: at 4.606 ms
# the element reloads for 0.83 us (its deformation exceeds its previous largest by ~1e-7 m), then unloads.
# The exact solver at output_interval 1e-6 or 1e-5 finds it, and so do simulate_adaptive with DOP853 (max_step
# 1e-6 or 5e-6; 2e-6 steps over it), Radau (1e-5) and LSODA (1e-6), to 1e-10 s in every event time. On 1e-4 and
# 5e-4 grids the exact solver used to miss it: the excursion fell between two of the 16 samples at which each
# search interval's guard polynomial was tested.
SHORT_RELOAD = NonlinearModel(
    [Body("b0", 1.0, 0.0, -10.0), Body("b1", 30.0, 0.0, -10.0)],
    [
        ElasticPlastic(
            "e0", "barrier", "b0", curve=((0.0, 0.0), (0.0026, 5100.0), (0.023, 103000.0)), unloading_stiffness=2.0e7
        ),
        ElasticPlastic("e1", "b0", "b1", stiffness=9.0e5, yield_force=2800.0, unloading_stiffness=1.7e6),
    ],
)


@pytest.mark.parametrize("h", [1e-4, 5e-4])
def test_events_do_not_depend_on_the_output_grid_short_reload(h):
    fine = simulate(SHORT_RELOAD, 0.01, 1e-6)
    assert [(round(t, 9), e, a, b) for t, e, a, b, *_ in fine.events if 4.5e-3 < t < 4.7e-3] == [
        (0.004606286, "e0", "unloading", "plastic"),
        (0.004607117, "e0", "plastic", "unloading"),
    ]
    res = simulate(SHORT_RELOAD, 0.01, h)
    assert [e[1:] for e in res.events] == [e[1:] for e in fine.events]
    for (t, *_), (t_fine, *_) in zip(res.events, fine.events, strict=True):
        assert abs(t - t_fine) <= 1e-9


# ---------------------------------------------------------------------------------------------
# 3. energy balance
# ---------------------------------------------------------------------------------------------


def check_energy(res, e0: float) -> None:
    en = res.energy
    assert_close_to_scale(en.residual, 0.0, e0, ENERGY, what="residual")
    for name, w in en.plastic.items():
        assert_not_below(w, 0.0, e0, ENERGY, what=f"plastic energy of {name}")
        assert_not_below(np.diff(w), 0.0, e0, ENERGY, what=f"plastic energy increments of {name}")


def test_energy_camry_sdof_plastic_work_is_the_kinetic_energy_not_returned():
    model = camry_sdof()
    res = simulate(model, 0.2, 1e-4)
    assert res.success
    m, v0 = float(model.masses[0]), float(-model.v0[0])
    e0 = 0.5 * m * v0**2
    assert_close_to_scale(res.energy.initial, e0, rel=SAME, what="initial energy")
    check_energy(res, e0)
    v_end = float(res.velocity[0, -1])
    assert_close_to_scale(v_end, res.impact.rebound_velocity, v0, SAME, what="rebound is the final velocity")
    plastic = res.energy.plastic["front_structure"][-1]
    assert_close_to_scale(plastic, e0 - 0.5 * m * v_end**2, e0, ENERGY, what="plastic energy")
    assert_close_to_scale(
        res.peaks.plastic_energy["front_structure"], e0 - 0.5 * m * v_end**2, e0, ENERGY, what="plastic energy metric"
    )


def test_energy_barrier_four_mass():
    model = barrier_four_mass()
    res = simulate(model, 0.12, 1e-4)
    assert res.success
    e0 = float(0.5 * model.masses @ model.v0**2)
    assert_close_to_scale(res.energy.initial, e0, rel=SAME, what="initial energy")
    check_energy(res, e0)
    assert sum(res.peaks.plastic_energy.values()) > 0.1 * e0


@settings(max_examples=6, phases=NO_SHRINK)
@given(crash_models())
def test_energy_random_models(model):
    res = simulate(model, END, 5e-4)
    assert res.success
    check_energy(res, float(0.5 * model.masses @ model.v0**2))


def check_impact_is_the_peaks(res) -> None:
    """The impact's crush and peak deceleration are the peaks' numbers: one answer per quantity."""
    im = res.impact
    if im is None:
        return
    ref = im.reference_body
    i = res.body_names.index(ref)
    low, scale = res.peaks.min[f"{ref}.displacement"], float(np.max(np.abs(res.displacement[i])))
    contact = next(ph for ph in res.phases if ph.start == im.time_of_contact).z_start[i]
    assert_close_to_scale(im.dynamic_crush, contact - low.value, scale, SAME, what="crush, impact against peaks")
    assert im.time_of_dynamic_crush == pytest.approx(low.time, abs=1e-12)
    assert im.peak_deceleration == res.peaks.max[f"{ref}.acceleration"].value


@settings(max_examples=12, phases=NO_SHRINK)
@given(crash_models())
def test_impact_metrics_are_the_peaks_of_random_models(model):
    check_impact_is_the_peaks(simulate(model, END, 5e-4))


@pytest.mark.parametrize("make", [barrier_four_mass, camry_sdof])
def test_impact_metrics_are_the_peaks_of_the_presets(make):
    check_impact_is_the_peaks(simulate(make(), 0.15, 1e-4))


# ---------------------------------------------------------------------------------------------
# 4. peaks between samples
# ---------------------------------------------------------------------------------------------


def test_peaks_do_not_depend_on_the_output_grid():
    model = barrier_four_mass()
    coarse, fine = simulate(model, 0.12, 1e-4), simulate(model, 0.12, 2.5e-5)
    assert coarse.success and fine.success
    for kind, channel in (("min", "chassis.displacement"), ("max", "chassis.acceleration")):
        a, b = getattr(coarse.peaks, kind)[channel], getattr(fine.peaks, kind)[channel]
        samples = coarse.channels[channel]
        scale = np.max(np.abs(samples))
        assert_close_to_scale(a.value, b.value, scale, SINGLE_RUN, what=f"{kind} {channel}, 1e-4 s against 2.5e-5 s")
        assert abs(a.time - b.time) <= 1e-6, channel
        if kind == "min":
            assert_not_above(a.value, samples.min(), scale, SINGLE_RUN, what=f"min {channel} against the samples")
        else:
            assert_not_below(a.value, samples.max(), scale, SINGLE_RUN, what=f"max {channel} against the samples")


# ---------------------------------------------------------------------------------------------
# 5. a linear model through the event solver
# ---------------------------------------------------------------------------------------------


def test_linear_model_through_the_event_solver_matches_the_linear_solver():
    lin = paper_model()
    a = simulate(lin, 2.0, 1e-3)
    b = simulate(NonlinearModel(lin.bodies, lin.elements, lin.loads), 2.0, 1e-3)
    assert a.success and b.success
    assert b.events == []
    assert_close_to_scale(b.displacement, a.displacement, rel=SINGLE_RUN, what="displacement")
    assert_close_to_scale(b.velocity, a.velocity, rel=SINGLE_RUN, what="velocity")


# ---------------------------------------------------------------------------------------------
# 6. validation
# ---------------------------------------------------------------------------------------------

CAR = [Body("car", 1000.0, 0.0, -10.0)]
INVALID = {  # case: (construction, message)
    "unknown body": (lambda: NonlinearModel(CAR, [Element("s", "barrier", "truck", 1e6, 0.0)]), "unknown body"),
    "unknown body (crush)": (
        lambda: NonlinearModel(CAR, [ElasticPlastic("s", "truck", "car", stiffness=1e6)]),
        "unknown body",
    ),
    "unknown body (contact)": (lambda: NonlinearModel(CAR, [Contact("c", "car", "trailer", 1e6)]), "unknown body"),
    "barrier as rear": (lambda: ElasticPlastic("s", "car", "barrier", stiffness=1e6), "barrier may only be the front"),
    "barrier as rear (contact)": (lambda: Contact("c", "car", "barrier", 1e6), "barrier may only be the front"),
    "barrier as rear (linear)": (lambda: Element("s", "car", "barrier", 1e6, 0.0), "barrier may only be the front"),
    "ground as front": (lambda: ElasticPlastic("s", "ground", "car", stiffness=1e6), "ground may only be the rear"),
    "ground as front (contact)": (lambda: Contact("c", "ground", "car", 1e6), "ground may only be the rear"),
    "curve not from 0": (lambda: ElasticPlastic("s", "barrier", "car", curve=((0.01, 0.0), (0.1, 1e4))), "start at 0"),
    "unloading below loading": (
        lambda: ElasticPlastic("s", "barrier", "car", stiffness=1e6, unloading_stiffness=5e5),
        "unloading_stiffness must be >= every loading slope",
    ),
    "unloading below hardening": (
        lambda: ElasticPlastic(
            "s", "barrier", "car", stiffness=1e6, yield_force=1e4, hardening_stiffness=2e6, unloading_stiffness=1.5e6
        ),
        "unloading_stiffness must be >= every loading slope",
    ),
    "unloading below a curve slope": (
        lambda: ElasticPlastic(
            "s", "barrier", "car", curve=((0.0, 0.0), (0.01, 1e4), (0.02, 5e4)), unloading_stiffness=3e6
        ),
        "unloading_stiffness must be >= every loading slope",
    ),
    "rigid onset, finite unloading": (
        lambda: ElasticPlastic("s", "barrier", "car", curve=((0.0, 1e4), (0.1, 1e4)), unloading_stiffness=1e7),
        "rigid onset",
    ),
}


@pytest.mark.parametrize("case", sorted(INVALID))
def test_invalid_models_raise_value_error(case):
    build, message = INVALID[case]
    with pytest.raises(ValueError, match=message):
        build()


# ---------------------------------------------------------------------------------------------
# regressions found by review
# ---------------------------------------------------------------------------------------------


def test_separation_is_after_the_crush_when_a_light_front_body_bounces():
    # a 1 kg bumper on a stiff wall contact bounces off at 1 ms while the 1000 kg chassis still approaches
    model = NonlinearModel(
        [Body("bumper", 1.0, 0.0, -10.0), Body("chassis", 1000.0, 0.0, -10.0)],
        [
            Contact("wall", "barrier", "bumper", stiffness=1e7),
            ElasticPlastic("rail", "bumper", "chassis", stiffness=1e5, yield_force=2e5, unloading_stiffness=1e6),
        ],
    )
    res = simulate(model, 0.2, 1e-4)
    im = res.impact
    assert any(e[1:4] == ("wall", "elastic", "open") and e[0] < 0.02 for e in res.events)  # the early bounce
    assert im.time_of_separation is None or im.time_of_separation >= im.time_of_dynamic_crush
    assert im.coefficient_of_restitution >= 0.0


def test_permanent_set_of_an_element_still_crushing_at_the_end():
    e = ElasticPlastic(
        "crush", "barrier", "car", stiffness=1e6, yield_force=5e4, hardening_stiffness=1e5, unloading_stiffness=1e7
    )
    res = simulate(NonlinearModel([Body("car", 1000.0, 0.0, -10.0)], [e]), 0.03, 1e-4)
    assert res.state_names("crush")[-1] == "plastic"
    d_end = float(res.deformation[0, -1])
    assert_close_to_scale(
        res.peaks.permanent_set["crush"],
        d_end - e.backbone(d_end) / e.unloading_stiffness,
        d_end,
        SAME,
        what="permanent set from the final state",
    )


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_very_stiff_light_bodies_stay_finite():
    # k = 1e11 N/m on 1 g: omega = 1e7 rad/s; the Taylor terms are stored scaled, so nothing overflows
    k = 1e11
    model = NonlinearModel(
        [Body("car", 1.0, 0.0, 0.0), Body("a", 1e-3, 0.0, 1.0)],
        [Element("link", "car", "a", k, 0.0), Contact("wall", "barrier", "car", 1e6, gap=50.0)],
    )
    res = simulate(model, 0.005, 1e-4)
    assert res.success
    mu = 1e-3 / (1.0 + 1e-3)
    amplitude = 1.0 / math.sqrt(k / mu)  # relative speed 1 m/s, undamped
    assert_close_to_scale(res.peaks.max["link.deformation"].value, amplitude, rel=SINGLE_RUN, what="max")
    assert_close_to_scale(-res.peaks.min["link.deformation"].value, amplitude, rel=SINGLE_RUN, what="min")
