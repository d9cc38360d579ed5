# SPDX-License-Identifier: BSD-3-Clause
"""Every reported number obeys the rules the docs state: largest-over-the-run metrics located between samples,
one rule for when a locked element opens, every switching event listed, rounding reported as the physics says."""

from __future__ import annotations

import math

import pytest

from solver import (
    BARRIER,
    EVENT_KINDS,
    Body,
    Contact,
    ElasticPlastic,
    Element,
    LinearModel,
    Load,
    NonlinearModel,
    barrier_four_mass,
    camry_sdof,
    make_pulse,
    paper_model,
    simulate,
    simulate_adaptive,
)
from solver.laws import LOCKED

from ..accuracy import ADAPTIVE, SINGLE_RUN, assert_close_to_scale

OUTPUT_INTERVALS = (1e-3, 3.7e-4, 1e-4)


def _pulsed_chain() -> LinearModel:
    """Two bodies on a lightly damped chain under a triangular pulse: the powers turn many times per sample."""
    return LinearModel(
        [Body("a", 3.0), Body("b", 40.0)],
        [Element("ab", "a", "b", 2.0e5, 20.0), Element("bg", "b", "ground", 5.0e4, 150.0)],
        [Load("a", make_pulse("triangular", peak_force=8.0e3, duration=0.03))],
    )


@pytest.mark.parametrize(
    ("make", "end"),
    [(paper_model, 2.0), (_pulsed_chain, 0.5), (barrier_four_mass, 0.15), (camry_sdof, 0.2)],
    ids=["paper", "chain", "barrier-four-mass", "camry-sdof"],
)
def test_largest_energies_do_not_depend_on_the_output_interval(make, end):
    model = make()
    runs = [simulate(model, end, h).peaks for h in OUTPUT_INTERVALS]
    ref = runs[-1]
    scale = max(ref.absorbed_energy.values())
    for pk, h in zip(runs[:-1], OUTPUT_INTERVALS[:-1], strict=True):
        for e, v in ref.absorbed_energy.items():
            assert_close_to_scale(pk.absorbed_energy[e], v, scale, SINGLE_RUN, what=f"{e} absorbed energy, h={h}")
        if ref.max_external_work is not None and ref.max_external_work.value > 0:
            assert_close_to_scale(
                pk.max_external_work.value,
                ref.max_external_work.value,
                rel=SINGLE_RUN,
                what=f"largest external work, h={h}",
            )


@pytest.mark.parametrize("h", [1e-3, 2.9e-3])
def test_a_single_body_absorbs_exactly_its_kinetic_energy(h):
    for model in (camry_sdof(), _rigid_plastic_block(), _bilinear_block()):
        body = model.bodies[0]
        kinetic = 0.5 * body.mass * body.initial_velocity**2
        (absorbed,) = simulate(model, 0.3, h).peaks.absorbed_energy.values()
        assert_close_to_scale(absorbed, kinetic, rel=SINGLE_RUN, what="absorbed energy against 1/2 m v0^2")


def _rigid_plastic_block(speed: float = 12.0) -> NonlinearModel:
    """900 kg on a rigid-plastic crush element at 300 kN: it stops after m v^2 / (2 F) = 0.216 m and stays locked."""
    crush = ElasticPlastic("crush", BARRIER, "block", curve=((0.0, 3.0e5), (1.0, 3.0e5)))
    return NonlinearModel([Body("block", 900.0, 0.0, -speed)], [crush], reference_body="block")


def _bilinear_block(speed: float = 9.0) -> NonlinearModel:
    """500 kg on a bilinear crush element with elastic spring-back."""
    crush = ElasticPlastic(
        "crush",
        BARRIER,
        "block",
        stiffness=2.0e6,
        yield_force=1.5e5,
        hardening_stiffness=1e5,
        unloading_stiffness=5.0e6,
    )
    return NonlinearModel([Body("block", 500.0, 0.0, -speed)], [crush], reference_body="block")


def test_rigid_plastic_crush_is_the_closed_form():
    m, v, F = 900.0, 12.0, 3.0e5
    res = simulate(_rigid_plastic_block(v), 0.3, 1e-3)
    im = res.impact
    assert im is not None
    assert_close_to_scale(im.dynamic_crush, m * v**2 / (2 * F), rel=SINGLE_RUN, what="crush m v^2 / 2F")
    assert_close_to_scale(im.time_of_dynamic_crush, m * v / F, rel=SINGLE_RUN, what="stop time m v / F")
    assert math.isclose(im.time_of_contact, 0.0, abs_tol=0.0)


def _car_and_belted_occupant(gap: float) -> NonlinearModel:
    """A 1000 kg car on a rigid-plastic crush at 300 kN with an 80 kg occupant on a belt (a contact) behind it.

    The car locks at rest against the wall while the occupant still loads it through the belt; when the belt
    goes slack the force holding the car falls to zero at the same instant as the belt's.
    """
    crush = ElasticPlastic("crush", BARRIER, "car", curve=((0.0, 3.0e5), (1.0, 3.0e5)))
    belt = Contact("belt", "car", "occupant", stiffness=6.0e4, gap=gap)
    bodies = [Body("car", 1000.0, 0.0, -12.0), Body("occupant", 80.0, 0.0, -12.0)]
    return NonlinearModel(bodies, [crush, belt], reference_body="car")


@pytest.mark.parametrize("gap", [0.0, 0.05])
def test_a_locked_element_whose_force_falls_to_zero_stays_locked(gap):
    res = simulate(_car_and_belted_occupant(gap), 0.4, 1e-4)
    assert res.success, res.message
    assert [(e.element, e.kind) for e in res.events] == [("belt", "contact"), ("crush", "lock"), ("belt", "separation")]
    assert res.state[0, -1] == LOCKED
    im = res.impact
    assert im.time_of_separation is None
    assert im.rebound_velocity == 0.0
    assert im.coefficient_of_restitution == 0.0


def _car_and_trailer() -> NonlinearModel:
    """The car of :func:`_car_and_belted_occupant` towing a 300 kg trailer on a linear hitch (tension allowed):
    after the car locks, the trailer swings back and pulls it off the wall, which needs tension to hold."""
    crush = ElasticPlastic("crush", BARRIER, "car", curve=((0.0, 3.0e5), (1.0, 3.0e5)))
    hitch = Element("hitch", "car", "trailer", 2.0e5, 0.0)
    bodies = [Body("car", 1000.0, 0.0, -12.0), Body("trailer", 300.0, 0.0, -12.0)]
    return NonlinearModel(bodies, [crush, hitch], reference_body="car")


def test_a_locked_element_opens_when_holding_would_need_tension():
    model = _car_and_trailer()
    res = simulate(model, 0.3, 1e-4)
    assert res.success, res.message
    assert [(e.element, e.kind) for e in res.events] == [("crush", "lock"), ("crush", "separation")]
    t_open = res.events[1].time
    assert res.impact.time_of_separation == t_open
    # while locked the crush holds the hitch's force: it opens as the hitch turns tensile
    at_open = simulate(model, t_open, t_open)
    hitch = float(at_open.force[1, -1])
    assert_close_to_scale(hitch, 0.0, 3.0e5, SINGLE_RUN, what="hitch force when the crush opens")
    (adaptive,) = [e for e in simulate_adaptive(model, 0.3, 1e-4).events if (e.element, e.after) == ("crush", "open")]
    assert_close_to_scale(t_open, adaptive.time, 0.3, ADAPTIVE, what="opening time against the adaptive solver")


def test_every_backbone_breakpoint_is_an_event():
    k, d1, d2, v0, m = 2.0e6, 0.1, 0.3, 20.0, 1000.0
    curve = ((0.0, 0.0), (d1, k * d1), (d2, k * d1 + 2.5e5 * (d2 - d1)), (1.0, 3.0e5))
    crush = ElasticPlastic("crush", BARRIER, "car", curve=curve)
    res = simulate(NonlinearModel([Body("car", m, 0.0, -v0)], [crush]), 0.2, 1e-3)
    assert res.success, res.message
    kinds = [(e.kind, e.before, e.after, e.segment) for e in res.events]
    assert kinds[:2] == [("yield", "elastic", "plastic", 1), ("breakpoint", "plastic", "plastic", 2)]
    w = math.sqrt(k / m)
    assert_close_to_scale(res.events[0].time, math.asin(d1 * w / v0) / w, rel=SINGLE_RUN, what="yield time")
    for event, at in zip(res.events[:2], (d1, d2), strict=True):
        x = simulate(NonlinearModel([Body("car", m, 0.0, -v0)], [crush]), event.time, event.time).displacement
        assert_close_to_scale(-float(x[0, -1]), at, rel=SINGLE_RUN, what=f"deformation at the {event.kind}")
    assert set(e.kind for e in res.events) <= set(EVENT_KINDS)


@pytest.mark.parametrize("gap", [0.0, 0.05])
def test_no_tension_forces_are_never_negative(gap):
    res = simulate(_car_and_belted_occupant(gap), 0.4, 1e-4)
    for j in (0, 1):
        assert float(res.force[j].min()) >= 0.0
        name = res.element_names[j]
        assert res.peaks.min[f"{name}.force"].value == 0.0
    # the crush's least force is where the belt releases it; the belt carries none at the start
    assert res.peaks.min["crush.force"].time == res.events[-1].time
    assert res.peaks.min["belt.force"].time == 0.0


def test_a_body_locked_at_rest_has_zero_rebound():
    im = simulate(_rigid_plastic_block(), 0.3, 1e-3).impact
    assert im.rebound_velocity == 0.0
    assert im.coefficient_of_restitution == 0.0
    assert im.time_of_separation is None


@pytest.mark.parametrize(("k", "ku"), [(1.0e6, 4.0e6), (7.8e5, 2.9e7), (3.0e5, 3.0e5)])
def test_impact_of_a_linear_crush_with_elastic_spring_back(k, ku):
    """One body, linear loading ``k``, unloading ``ku``: every vehicle-level number in closed form."""
    m, v0 = 1000.0, 15.0
    crush = ElasticPlastic("crush", BARRIER, "car", stiffness=k, unloading_stiffness=ku)
    res = simulate(NonlinearModel([Body("car", m, 0.0, -v0)], [crush]), 0.3, 1e-3)
    im = res.impact
    d_max, w = v0 * math.sqrt(m / k), math.sqrt(k / m)
    assert_close_to_scale(im.permanent_crush, d_max * (1 - k / ku), d_max, SINGLE_RUN, what="permanent crush")
    assert_close_to_scale(im.peak_deceleration, k * d_max / m, rel=SINGLE_RUN, what="peak deceleration")
    assert_close_to_scale(im.time_of_peak_deceleration, 0.5 * math.pi / w, rel=SINGLE_RUN, what="its time")
    kinetic = 0.5 * m * v0**2
    assert_close_to_scale(im.absorbed_energy, kinetic, rel=SINGLE_RUN, what="absorbed energy")
    assert_close_to_scale(im.time_of_absorbed_energy, 0.5 * math.pi / w, rel=SINGLE_RUN, what="its time")
    assert im.absorbed_energy_by_element.keys() == {"crush"}
    assert_close_to_scale(im.absorbed_energy_by_element["crush"], kinetic, rel=SINGLE_RUN, what="crush's share")


def test_impact_of_a_rigid_plastic_crush():
    m, v, F = 900.0, 12.0, 3.0e5
    im = simulate(_rigid_plastic_block(v), 0.3, 1e-3).impact
    assert_close_to_scale(im.permanent_crush, m * v**2 / (2 * F), rel=SINGLE_RUN, what="permanent crush")
    # a constant deceleration from the first instant: its peak is reached at contact
    assert_close_to_scale(im.peak_deceleration, F / m, rel=SINGLE_RUN, what="peak deceleration")
    assert im.time_of_peak_deceleration == 0.0
    assert_close_to_scale(im.absorbed_energy, 0.5 * m * v**2, rel=SINGLE_RUN, what="absorbed energy")


def _bumper_and_chassis() -> NonlinearModel:
    """A 10 kg bumper on a rigid-plastic crush at the wall (it locks there) and a 1200 kg chassis behind it on
    rails that spring back: the chassis leaves the wall while the bumper stays against it."""
    wall = ElasticPlastic("bumper_crush", BARRIER, "bumper", curve=((0.0, 4.0e5), (1.0, 4.0e5)))
    rails = ElasticPlastic("rails", "bumper", "chassis", stiffness=8.0e5, unloading_stiffness=6.0e6)
    bodies = [Body("bumper", 10.0, 0.0, -14.0), Body("chassis", 1200.0, 0.0, -14.0)]
    return NonlinearModel(bodies, [wall, rails], reference_body="chassis")


def test_the_reference_body_separates_when_no_closed_element_joins_it_to_the_wall():
    model = _bumper_and_chassis()
    res = simulate(model, 0.3, 1e-4)
    assert res.success, res.message
    assert res.state[0, -1] == LOCKED
    (rails_open,) = [e for e in res.events if (e.element, e.kind) == ("rails", "separation")]
    im = res.impact
    assert im.time_of_separation == rails_open.time
    at = simulate(model, rails_open.time, rails_open.time)
    assert_close_to_scale(im.rebound_velocity, float(at.velocity[1, -1]), 14.0, SINGLE_RUN, what="rebound")
    assert im.rebound_velocity > 0
    assert_close_to_scale(im.permanent_crush, -float(at.displacement[1, -1]), 1.0, SINGLE_RUN, what="static crush")
    # the chassis' static crush is the bumper's locked crush plus the rails' permanent set
    pset = res.peaks.permanent_set
    assert_close_to_scale(
        im.permanent_crush, pset["bumper_crush"] + pset["rails"], 1.0, SINGLE_RUN, what="static crush by sets"
    )
    (adaptive,) = [e for e in simulate_adaptive(model, 0.3, 1e-4).events if (e.element, e.after) == ("rails", "open")]
    assert_close_to_scale(im.time_of_separation, adaptive.time, 0.3, ADAPTIVE, what="against the adaptive solver")


def test_the_split_of_the_absorbed_energy_adds_up():
    res = simulate(barrier_four_mass(), 0.15, 1e-4)
    im = res.impact
    assert_close_to_scale(sum(im.absorbed_energy_by_element.values()), im.absorbed_energy, rel=SINGLE_RUN)
    # with no loads the elements hold what the bodies lost: the largest is at the least kinetic energy
    kinetic = res.energy.initial - im.absorbed_energy
    assert 0.0 <= kinetic <= float(res.energy.kinetic.min()) + SINGLE_RUN * res.energy.initial
