# SPDX-License-Identifier: BSD-3-Clause
"""Common mistakes and their answers: malformed JSON, a body that is not JSON, unknown fields and names, and
implausible but valid scenarios (warnings on the run); nothing is stored for a refused request."""

from __future__ import annotations

import pytest

from .test_api import assert_problem


def nothing_stored(client):
    assert client.get("/v1/simulations").json()["simulations"] == []


def test_malformed_json_is_a_400_with_line_and_column(client):
    body = b'{"name": "x",\n  "vehicle": {"chassis": {"mass": 250,}}}'
    resp = client.post("/v1/simulations", content=body, headers={"content-type": "application/json"})
    problem = assert_problem(resp, 400)
    assert problem["line"] == 2 and problem["column"] == 39 and "double quotes" in problem["reason"]
    assert "line 2, column 39" in problem["detail"]
    nothing_stored(client)


@pytest.mark.parametrize(
    "headers", [{}, {"content-type": "text/plain"}, {"content-type": "application/x-www-form-urlencoded"}]
)
def test_a_body_that_is_not_json_is_a_415_naming_application_json(client, headers):
    problem = assert_problem(client.post("/v1/simulations", content=b'{"name": "x"}', headers=headers), 415)
    assert "application/json" in problem["detail"] and problem["accepted"] == ["application/json"]
    nothing_stored(client)


@pytest.mark.parametrize(
    ("path", "body", "pointer", "closest"),
    [
        ("/v1/simulations", {"vehicle": {"chasis": {"mass": 250}}}, "/vehicle/chasis", "chassis"),
        ("/v1/simulations", {"impact": {"peak_forse": 1}}, "/impact/peak_forse", "peak_force"),
        (
            "/v1/simulations",
            {
                "model": {
                    "bodies": [{"name": "a", "mass": 1}],
                    "elements": [
                        {"law": "linear", "name": "e", "front": "barrier", "rear": "a", "stiffness": 1, "dampng": 2}
                    ],
                }
            },
            "/model/elements/0/linear/dampng",
            "damping",
        ),
        ("/v1/studies", {"kind": "grid", "preset": "paper-2026", "paramters": []}, "/paramters", "parameters"),
    ],
)
def test_unknown_fields_list_the_valid_ones_and_the_closest(client, path, body, pointer, closest):
    problem = assert_problem(client.post(path, json=body), 422, pointer)
    err = next(e for e in problem["errors"] if e["pointer"] == pointer)
    assert err["closest"] == closest and closest in err["choices"]
    assert f"did you mean {closest!r}" in err["detail"]
    nothing_stored(client)


def test_unknown_channel_body_and_metric_names(client):
    sim = client.post("/v1/simulations", params={"wait": "true"}, json={}).json()
    url = f"/v1/simulations/{sim['id']}"
    err = assert_problem(client.get(f"{url}/timeseries", params={"channels": "chassis.displacment"}), 422)["errors"][0]
    assert err["closest"] == "chassis.displacement" and "energy.kinetic" in err["choices"]
    err = assert_problem(client.get(f"{url}/severity", params={"body": "chasis"}), 422, "/body")["errors"][0]
    assert err["closest"] == "chassis" and err["choices"] == [
        "bumper_beam",
        "crash_box_left",
        "crash_box_right",
        "chassis",
    ]
    err = assert_problem(client.get("/v1/simulations", params={"chassis.max_displacment_lt": 1}), 422)["errors"][0]
    assert err["closest"] == "chassis.max_displacement"


def test_implausible_scenarios_run_with_warnings(client):
    body = {"vehicle": {"bumper_beam": {"mass": 2000, "stiffness": 50000, "damping": 300}}}
    sim = client.post("/v1/simulations", params={"wait": "true"}, json=body).json()
    assert sim["state"] == "succeeded"
    (w,) = sim["warnings"]
    assert w["pointer"] == "/vehicle/bumper_beam/mass" and "grams" in w["hint"]
    barrier = {
        "model": {
            "bodies": [{"name": "car", "mass": 1500.0}, {"name": "dummy", "mass": 1e-3}],
            "elements": [
                {"law": "linear", "name": "crush", "front": "barrier", "rear": "car", "stiffness": 1e6},
                {"law": "linear", "name": "seat", "front": "car", "rear": "dummy", "stiffness": 10.0},
            ],
        },
        "impact": {"kind": "rigid_barrier", "speed": 56.0},
        "simulation": {"end_time": 0.1, "output_interval": 1e-3},
    }
    sim = client.post("/v1/simulations", params={"wait": "true"}, json=barrier).json()
    by_pointer = {w["pointer"]: w for w in sim["warnings"]}
    assert "201.6 km/h" in by_pointer["/impact/speed"]["message"] and "15.56" in by_pointer["/impact/speed"]["hint"]
    assert by_pointer["/model/bodies/1/mass"]["code"] == "mass_ratio"
    assert client.get(f"/v1/simulations/{sim['id']}").json()["warnings"] == sim["warnings"]
    plain = client.post("/v1/simulations", params={"wait": "true"}, json={}).json()
    assert plain["warnings"] == []


@pytest.mark.parametrize(
    ("body", "pointer", "closest"),
    [
        ({"preset": "paper-2062"}, "/preset", "paper-2026"),
        ({"metrics": ["chassis.max_displacment"]}, "/metrics/0", "chassis.max_displacement"),
        ({"metrics": ["chasis.max_displacement"]}, "/metrics/0", "chassis.max_displacement"),
        (
            {"parameters": [{"path": "impact.peak_forc", "values": [1e4, 2e4]}]},
            "/parameters/0/path",
            "impact.peak_force",
        ),
    ],
)
def test_unknown_names_in_a_study_list_the_choices_and_the_closest(client, body, pointer, closest):
    study = {
        "kind": "grid",
        "preset": "paper-2026",
        "parameters": [{"path": "impact.peak_force", "values": [1e4, 2e4]}],
    } | body
    err = assert_problem(client.post("/v1/studies", json=study), 422, pointer)["errors"][0]
    assert err["closest"] == closest and closest in err["choices"]
    assert client.get("/v1/studies").json()["studies"] == []
