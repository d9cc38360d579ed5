# SPDX-License-Identifier: BSD-3-Clause
"""Rigid-barrier impacts, crush elements and free topologies end to end through the API."""

from __future__ import annotations

import math

import numpy as np
import pytest

from service.simulations.build import solver_model
from service.simulations.schemas import Scenario
from solver import EVENT_KINDS, NonlinearModel, simulate, simulate_adaptive

from ..accuracy import ADAPTIVE, ENERGY, SAME, SINGLE_RUN, assert_close_to_scale, assert_not_below
from .test_api import assert_problem, post

KAMAL = {
    "name": "kamal-style body, engine, occupant",
    "model": {
        "bodies": [
            {"name": "body", "mass": 1200.0},
            {"name": "engine", "mass": 200.0},
            {"name": "occupant", "mass": 80.0},
        ],
        "elements": [
            {
                "law": "elastic_plastic",
                "name": "front_structure",
                "front": "barrier",
                "rear": "body",
                "stiffness": 1.2e6,
                "yield_force": 2.5e5,
                "hardening_stiffness": 1e5,
                "unloading_stiffness": 2e7,
                "damping": 1e3,
            },
            {
                "law": "contact",
                "name": "engine_barrier",
                "front": "barrier",
                "rear": "engine",
                "stiffness": 5e6,
                "damping": 2e3,
                "gap": 0.25,
            },
            {
                "law": "linear",
                "name": "engine_mount",
                "front": "engine",
                "rear": "body",
                "stiffness": 3e5,
                "damping": 3e3,
            },
            {
                "law": "contact",
                "name": "restraint",
                "front": "body",
                "rear": "occupant",
                "stiffness": 1e5,
                "damping": 1e3,
                "gap": 0.05,
            },
        ],
    },
    "impact": {"kind": "rigid_barrier", "speed": 15.6, "reference_body": "body"},
    "simulation": {"end_time": 0.2, "output_interval": 0.0005},
}


def run(client, body):
    resp = post(client, body, wait="true")
    assert resp.status_code == 201, resp.text
    done = resp.json()
    assert done["state"] == "succeeded", done
    return done


def test_barrier_preset_end_to_end(client):
    preset = client.get("/v1/presets/barrier-four-mass").json()["scenario"]
    done = run(client, preset)
    im = done["metrics"]["impact"]
    # the real range of 56 km/h rigid-barrier tests (DEVELOPERS.md): 0.5-0.75 m at 30-50 g, about 0.1 s
    assert 0.5 <= im["dynamic_crush"] <= 0.75
    peak_g = done["metrics"]["chassis"]["max_acceleration"] / 9.80665
    assert 25 <= peak_g <= 50
    assert 0.0 < im["time_of_dynamic_crush"] < im["time_of_separation"] < 0.12
    assert 0 < im["coefficient_of_restitution"] < 0.3
    assert im["reference_body"] == "chassis"
    e = done["metrics"]["elements"]
    assert e["box_chassis_left"]["plastic_energy"] > 0 and e["box_chassis_left"]["permanent_set"] > 0
    assert e["barrier_bumper"]["final_state"] == "open"
    energy = done["metrics"]["energy"]
    assert_close_to_scale(energy["max_abs_residual"], 0.0, energy["initial"], ENERGY, what="residual")
    assert done["metrics"]["events"]["count"] >= 4
    events = done["metrics"]["events"]["first"]
    assert {ev["kind"] for ev in events} <= set(EVENT_KINDS) and "breakpoint" in {ev["kind"] for ev in events}
    assert [ev["time"] for ev in events] == sorted(ev["time"] for ev in events)
    # the stored numbers are the solver's
    res = simulate(solver_model(Scenario.model_validate(preset)), 0.15, 1e-4)
    assert_close_to_scale(im["dynamic_crush"], res.impact.dynamic_crush, rel=SAME, what="dynamic crush")
    # time series: kinematics, element states and the plastic energy, JSON and CSV
    ts = client.get(
        f"/v1/simulations/{done['id']}/timeseries",
        params={"channels": "chassis.displacement,beam_box_left.state,energy.plastic"},
    ).json()
    assert len(ts["time"]) == 1501
    states = set(ts["channels"]["beam_box_left.state"])
    assert {1.0, 2.0} <= states  # elastic then plastic
    assert_not_below(np.diff(ts["channels"]["energy.plastic"]), 0.0, energy["initial"], ENERGY, what="plastic")
    assert_close_to_scale(ts["channels"]["chassis.displacement"], res.displacement[3], rel=SAME, what="chassis")
    csv = client.get(f"/v1/simulations/{done['id']}/timeseries", params={"format": "csv"})
    assert csv.status_code == 200 and "barrier_bumper.state" in csv.text.splitlines()[0]
    # and it is listed and filterable by an impact metric
    page = client.get("/v1/simulations", params={"impact.dynamic_crush_gt": 0.5}).json()
    assert done["id"] in [s["id"] for s in page["simulations"]]
    page = client.get("/v1/simulations", params={"impact.dynamic_crush_gt": 0.8}).json()
    assert done["id"] not in [s["id"] for s in page["simulations"]]


def test_camry_preset_reproduces_the_test_it_was_derived_from(client):
    done = run(client, client.get("/v1/presets/camry-2018-sdof").json()["scenario"])
    im = done["metrics"]["impact"]
    assert_close_to_scale(im["dynamic_crush"], 0.746, rel=SINGLE_RUN, what="crush (k from the closed form)")
    assert_close_to_scale(im["rebound_velocity"], 2.606, 57.09 / 3.6, SINGLE_RUN, what="rebound (k_u, closed form)")
    assert im["time_of_dynamic_crush"] == pytest.approx(0.0739, abs=5e-4)  # measured: 74 ms


def test_impact_reports_the_vehicle_level_numbers(client):
    scenario = client.get("/v1/presets/camry-2018-sdof").json()["scenario"]
    done = run(client, scenario)
    im = done["metrics"]["impact"]
    v0, m = im["impact_speed"], scenario["model"]["bodies"][0]["mass"]
    element = scenario["model"]["elements"][0]
    k, ku = element["stiffness"], element["unloading_stiffness"]
    # one mass on a bilinear spring: everything in closed form
    assert_close_to_scale(im["absorbed_energy"], 0.5 * m * v0**2, rel=SINGLE_RUN, what="absorbed = kinetic")
    held = im["absorbed_energy_by_element"]
    assert list(held) == [element["name"]]
    assert_close_to_scale(held[element["name"]], im["absorbed_energy"], rel=SAME, what="one element holds it all")
    crush = v0 * math.sqrt(m / k)
    assert_close_to_scale(im["permanent_crush"], crush * (1 - k / ku), crush, SINGLE_RUN, what="static crush")
    assert_close_to_scale(im["peak_deceleration"], k * crush / m, rel=SINGLE_RUN, what="peak deceleration")
    assert_close_to_scale(im["time_of_peak_deceleration"], im["time_of_dynamic_crush"], 0.1, SINGLE_RUN)
    assert im["time_of_separation"] is not None and im["time_of_separation"] > im["time_of_dynamic_crush"]
    assert done["metrics"]["elements"][element["name"]]["min_force"] >= 0.0  # no tension, clipped
    page = client.get("/v1/simulations", params={"impact.permanent_crush_gt": 0.5}).json()
    assert done["id"] in [s["id"] for s in page["simulations"]]


def test_free_topology_with_crush_and_contacts_matches_the_adaptive_integrator(client):
    done = run(client, KAMAL)
    model = solver_model(Scenario.model_validate(KAMAL))
    assert isinstance(model, NonlinearModel)
    ref = simulate_adaptive(model, 0.2, 0.0005)
    assert_close_to_scale(done["metrics"]["impact"]["dynamic_crush"], ref.dynamic_crush, rel=ADAPTIVE, what="crush")
    assert {e["element"] for e in done["metrics"]["events"]["first"]} >= {"engine_barrier", "restraint"}
    ts = client.get(f"/v1/simulations/{done['id']}/timeseries", params={"channels": "occupant.displacement"}).json()
    scale = np.max(np.abs(ref.displacement[2]))
    assert_close_to_scale(ts["channels"]["occupant.displacement"], ref.displacement[2], scale, ADAPTIVE)


def test_free_linear_topology_under_a_force_pulse(client):
    body = {
        "model": {
            "bodies": [{"name": "a", "mass": 10.0}, {"name": "b", "mass": 5.0}],
            "elements": [
                {"law": "linear", "name": "ab", "front": "a", "rear": "b", "stiffness": 1e4},
                {"law": "linear", "name": "bg", "front": "b", "rear": "ground", "stiffness": 2e4, "damping": 50.0},
            ],
        },
        "impact": {"pulse": "rectangular", "peak_force": 100.0, "duration": 0.05, "body": "b"},
        "simulation": {"end_time": 1.0, "output_interval": 0.001},
    }
    done = run(client, body)
    # static limit under a long pulse would be F/k; here check against the solver directly
    res = simulate(solver_model(Scenario.model_validate(body)), 1.0, 0.001)
    assert_close_to_scale(
        done["metrics"]["b"]["max_displacement"],
        res.peaks.max["b.displacement"].value,
        rel=SAME,
        what="max b.displacement",
    )
    assert "impact" not in done["metrics"]
    assert client.post("/v1/analysis/modal", json=body).status_code == 200


BAD = [
    ({"model": {"bodies": [{"name": "a", "mass": 1}, {"name": "a", "mass": 2}]}}, "/model/bodies/1/name"),
    ({"model": {"bodies": [{"name": "ground", "mass": 1}]}}, "/model/bodies/0/name"),
    (
        {
            "model": {
                "bodies": [{"name": "a", "mass": 1}],
                "elements": [{"law": "linear", "name": "s", "front": "a", "rear": "nowhere", "stiffness": 1}],
            }
        },
        "/model/elements/0/rear",
    ),
    (
        {
            "model": {
                "bodies": [{"name": "a", "mass": 1}],
                "elements": [{"law": "linear", "name": "s", "front": "a", "rear": "a", "stiffness": 1}],
            }
        },
        "/model/elements/0/rear",
    ),
    (
        {
            "model": {
                "bodies": [{"name": "a", "mass": 1}],
                "elements": [{"law": "linear", "name": "s", "front": "a", "rear": "barrier", "stiffness": 1}],
            }
        },
        "/model/elements/0/rear",
    ),
    (
        {
            "model": {
                "bodies": [{"name": "a", "mass": 1}],
                "elements": [{"law": "linear", "name": "s", "front": "ground", "rear": "a", "stiffness": 1}],
            }
        },
        "/model/elements/0/front",
    ),
    (
        {
            "model": {
                "bodies": [{"name": "a", "mass": 1}, {"name": "b", "mass": 1}],
                "elements": [
                    {"law": "linear", "name": "s", "front": "a", "rear": "ground", "stiffness": 1},
                    {"law": "linear", "name": "s", "front": "b", "rear": "ground", "stiffness": 1},
                ],
            }
        },
        "/model/elements/1/name",
    ),
    (
        {
            "model": {
                "bodies": [{"name": "a", "mass": 1}, {"name": "b", "mass": 1}],
                "elements": [{"law": "linear", "name": "s", "front": "a", "rear": "ground", "stiffness": 1}],
            }
        },
        "/model/bodies/1/name",
    ),
    (
        {
            "model": {
                "bodies": [{"name": "a", "mass": 1}],
                "elements": [
                    {
                        "law": "elastic_plastic",
                        "name": "c",
                        "front": "barrier",
                        "rear": "a",
                        "stiffness": 1e6,
                        "unloading_stiffness": 1e5,
                    }
                ],
            },
            "impact": {"kind": "rigid_barrier", "speed": 10},
        },
        "/model/elements/0",
    ),
    (
        {
            "model": {
                "bodies": [{"name": "a", "mass": 1}],
                "elements": [
                    {
                        "law": "elastic_plastic",
                        "name": "c",
                        "front": "barrier",
                        "rear": "a",
                        "curve": [[0.1, 1], [0.2, 2]],
                        "unloading_stiffness": "rigid",
                    }
                ],
            }
        },
        "/model/elements/0",
    ),
    (
        {
            "model": {
                "bodies": [{"name": "a", "mass": 1}],
                "elements": [{"law": "linear", "name": "s", "front": "a", "rear": "ground", "stiffness": 1}],
            },
            "impact": {"kind": "rigid_barrier", "speed": 10},
        },
        "/impact/kind",
    ),
    ({"impact": {"kind": "rigid_barrier"}}, "/impact"),
    ({"impact": {"kind": "rigid_barrier", "speed": 10, "peak_force": 5}}, "/impact"),
    ({"impact": {"speed": 10}}, "/impact"),
    ({"model": {"bodies": [{"name": "a", "mass": 1}]}, "impact": {"body": "b"}}, "/impact/body"),
    ({"model": {"bodies": [{"name": "a", "mass": 1}]}, "vehicle": {}}, ""),
    (
        {
            "model": {
                "bodies": [{"name": "a", "mass": 1}],
                "elements": [{"law": "plastic", "name": "s", "front": "a", "rear": "ground"}],
            }
        },
        "/model/elements/0",
    ),
    (
        {
            "model": {
                "bodies": [{"name": "car", "mass": 1}, {"name": "world", "mass": 1}],
                "elements": [{"law": "contact", "name": "w", "front": "barrier", "rear": "car", "stiffness": 1e5}],
            }
        },
        "/model/bodies/1/name",
    ),
    (
        {
            "model": {
                "bodies": [{"name": "a", "mass": 1}],
                "elements": [
                    {
                        "law": "elastic_plastic",
                        "name": "c",
                        "front": "barrier",
                        "rear": "a",
                        "curve": [[0, 0], [0.1, 1e4]],
                        "hardening_stiffness": 5e5,
                        "unloading_stiffness": 1e6,
                    }
                ],
            }
        },
        "/model/elements/0",
    ),
]


@pytest.mark.parametrize(("body", "pointer"), BAD)
def test_bad_free_models_get_422_naming_the_field(client, body, pointer):
    problem = assert_problem(post(client, body), 422)
    pointers = [e["pointer"] for e in problem["errors"]]
    assert any(p == pointer or p.startswith(pointer + "/") for p in pointers), pointers


def test_the_documented_barrier_example_runs(client):
    from service.simulations.schemas import BARRIER_EXAMPLE

    done = run(client, BARRIER_EXAMPLE)
    assert 0.5 < done["metrics"]["impact"]["dynamic_crush"] < 0.8
    examples = client.get("/openapi.json").json()["components"]["schemas"]["Scenario"]["examples"]
    assert BARRIER_EXAMPLE in examples


def test_modal_analysis_of_a_crush_model_is_a_422(client):
    preset = client.get("/v1/presets/barrier-four-mass").json()["scenario"]
    assert_problem(client.post("/v1/analysis/modal", json=preset), 422)


def test_empty_idempotency_key_is_no_key(client):
    for _ in range(2):
        resp = client.post("/v1/simulations", json={"simulation": {"end_time": 0.01}}, headers={"Idempotency-Key": ""})
        assert resp.status_code == 202, resp.text


def test_stored_crush_metrics_are_finite_numbers(client):
    done = run(client, KAMAL)
    flat = [
        v
        for group in ("body", "engine", "occupant", "impact", "energy")
        for v in done["metrics"][group].values()
        if isinstance(v, float)
    ]
    assert flat and all(math.isfinite(v) for v in flat)
