# SPDX-License-Identifier: BSD-3-Clause
"""Calibration through the API: camry-2018-sdof fitted to NHTSA test 10146, progress, bad requests."""

from __future__ import annotations

import time

import pytest

from solver import camry_sdof

from ..accuracy import PINNED, SAME, assert_close_to_scale
from .test_api import assert_problem, post
from .test_pulses_api import nhtsa, upload_ev5  # noqa: F401  (fixture)

STIFFNESS = "model.elements.front_structure.stiffness"


def wait_calibration(client, cal_id, timeout=120.0):
    deadline = time.monotonic() + timeout
    while True:
        body = client.get(f"/v1/calibrations/{cal_id}").json()
        if body["done"] or time.monotonic() > deadline:
            return body
        time.sleep(0.05)


def request(pulse_id, **over):
    body = {
        "name": "camry to 10146",
        "pulse_id": pulse_id,
        "channels": ["093", "094"],
        "preset": "camry-2018-sdof",
        "target": "crush",
        "window": {"start": 0.0, "end": 0.1},
        "parameters": [{"path": STIFFNESS, "lower": 1e5, "upper": 5e6, "initial": 3e5}],
    }
    return body | over


def test_camry_sdof_fitted_to_test_10146_reproduces_its_crush(client, nhtsa):  # noqa: F811
    pid = upload_ev5(client, nhtsa).json()["id"]
    measured = client.get(f"/v1/pulses/{pid}/metrics", params={"mean": "true", "integration_cfc": "60"}).json()
    truth = measured["channels"]["mean"]["dynamic_crush"]
    resp = client.post("/v1/calibrations", json=request(pid))
    assert resp.status_code == 202, resp.text
    assert resp.headers["location"] == f"/v1/calibrations/{resp.json()['id']}"
    done = wait_calibration(client, resp.json()["id"])
    assert done["state"] == "succeeded", done
    res = done["result"]
    assert done["progress"]["evaluations"] == res["evaluations"] > 3
    (k,) = res["parameters"]
    assert k["path"] == STIFFNESS and k["initial"] == 3e5 and not k["at_bound"]
    assert k["standard_error"] is not None and 0 < k["standard_error"] < 0.05 * k["value"]
    assert res["correlation"]["r_squared"] > 0.98 and res["correlation"]["pearson"] > 0.99
    assert res["converged"] is True and res["warnings"] == []
    # the fitted model reproduces the measured dynamic crush within 3 % and its time within 5 %
    sim = res["metrics"]["simulated"]
    assert sim["dynamic_crush"] == pytest.approx(truth["value"], rel=0.03)
    assert sim["time_of_dynamic_crush"] == pytest.approx(truth["times"]["t_peak"], rel=0.05)
    assert_close_to_scale(res["metrics"]["measured"]["dynamic_crush"], truth["value"], rel=SAME, what="measured crush")
    # and the fitted scenario runs as a simulation with the same answer
    fitted = res["fitted_scenario"]
    node = fitted["model"]["elements"][0]
    assert node["stiffness"] == k["value"]
    assert_close_to_scale(fitted["impact"]["speed"], 57.09 / 3.6, rel=SAME, what="impact speed")
    run = post(client, fitted, wait="true").json()
    assert run["state"] == "succeeded"
    im = run["metrics"]["impact"]
    assert im["dynamic_crush"] == pytest.approx(truth["value"], rel=0.03)
    assert im["time_of_dynamic_crush"] == pytest.approx(truth["times"]["t_peak"], rel=0.05)
    listed = client.get("/v1/calibrations").json()["calibrations"]
    assert [c["id"] for c in listed] == [done["id"]]
    assert client.delete(f"/v1/calibrations/{done['id']}").status_code == 204
    assert_problem(client.get(f"/v1/calibrations/{done['id']}"), 404)


def test_a_fit_on_its_bound_that_explains_little_says_so(client, nhtsa):  # noqa: F811
    # the measured crush needs k near 7.7e5 N/m: a range from 3e6 leaves the fit on its lower bound, with half the
    # crush (C = v0 sqrt(m / k)) and a poor R²
    pid = upload_ev5(client, nhtsa).json()["id"]
    over = {"parameters": [{"path": STIFFNESS, "lower": 3e6, "upper": 5e6, "initial": 4e6}]}
    done = wait_calibration(client, client.post("/v1/calibrations", json=request(pid, **over)).json()["id"])
    assert done["state"] == "succeeded", done
    res = done["result"]
    (k,) = res["parameters"]
    assert k["at_bound"] and k["value"] == pytest.approx(3e6, rel=1e-9)
    r2 = res["correlation"]["r_squared"]
    assert r2 < 0.5 and res["converged"] is False
    warned = {w["code"]: w for w in res["warnings"]}
    assert warned["on_bound"]["pointer"] == "/parameters/0/lower"
    assert f"{r2:.3g}" in warned["poor_fit"]["message"] and warned["poor_fit"]["hint"]
    page = client.get(f"/calibrations/{done['id']}").text
    assert "not converged" in page and "on_bound" in page and "poor_fit" in page


def test_acceleration_target_with_two_parameters(client, nhtsa):  # noqa: F811
    pid = upload_ev5(client, nhtsa).json()["id"]
    body = request(
        pid,
        target="acceleration",
        window={"start": 0.0, "end": 0.12},
        parameters=[
            {"path": STIFFNESS, "lower": 1e5, "upper": 5e6},
            {"path": "model.elements.front_structure.unloading_stiffness", "lower": 1e6, "upper": 1e8},
        ],
    )
    done = wait_calibration(client, client.post("/v1/calibrations", json=body).json()["id"])
    assert done["state"] == "succeeded", done
    res = done["result"]
    assert_close_to_scale([p["initial"] for p in res["parameters"]][0], 776807.3143898828, rel=PINNED, what="k")
    assert res["correlation"]["pearson"] > 0.8
    assert res["residual"]["rms"] > 0 and res["residual"]["n_points"] == 1201


BAD = [
    (
        {"parameters": [{"path": "model.elements.front_structure.stifness", "lower": 1, "upper": 2}]},
        "/parameters/0/path",
    ),
    ({"parameters": [{"path": "model.elements.front_structure.name", "lower": 1, "upper": 2}]}, "/parameters/0/path"),
    ({"parameters": [{"path": STIFFNESS, "lower": 2e6, "upper": 1e6}]}, "/parameters/0/upper"),
    ({"parameters": [{"path": STIFFNESS, "lower": 1e5, "upper": 1e6, "initial": 5e6}]}, "/parameters/0/initial"),
    ({"parameters": [{"path": STIFFNESS, "lower": -1e6, "upper": 1e6}]}, "/parameters/0/lower"),
    ({"pulse_id": "no-such-pulse"}, "/pulse_id"),
    ({"channels": ["093", "555"]}, "/channels"),
    ({"window": {"start": 0.0, "end": 5.0}}, "/window/end"),
    ({"window": {"start": 0.1, "end": 0.05}}, "/window/end"),
    ({"preset": "no-such-preset"}, "/preset"),
    ({"body": "wheel"}, "/body"),
    ({"max_evaluations": 100_000}, "/max_evaluations"),
    ({"target": "jerk"}, "/target"),
]


@pytest.mark.parametrize(("over", "pointer"), BAD)
def test_bad_calibrations_get_422_naming_the_field(client, nhtsa, over, pointer):  # noqa: F811
    pid = upload_ev5(client, nhtsa, curves=("093",)).json()["id"]
    body = request(pid, channels=["093"]) | over
    assert_problem(client.post("/v1/calibrations", json=body), 422, pointer)
    assert client.get("/v1/calibrations").json()["calibrations"] == []


def test_an_accepted_calibration_is_recovered_after_a_crash(make_client, nhtsa):  # noqa: F811
    from service.calibrations import service as calibration
    from service.calibrations.schemas import CalibrationRequest
    from service.kit.db import session_scope

    with make_client() as c:
        pid = upload_ev5(c, nhtsa).json()["id"]
        state = c.app.state
        # the row is committed but the process dies before dispatching it
        with session_scope(state.sessions) as s:
            cid = calibration.create(
                session=s, settings=state.settings, req=CalibrationRequest.model_validate(request(pid))
            ).id
        assert c.get(f"/v1/calibrations/{cid}").json()["state"] == "queued"
    with make_client() as c:
        done = wait_calibration(c, cid)
        assert done["state"] == "succeeded", done
        # the preset's stiffness was derived by hand from the same crush (docs/model.md)
        preset = camry_sdof().elements[0].stiffness
        assert done["result"]["parameters"][0]["value"] == pytest.approx(preset, rel=0.01)
