# SPDX-License-Identifier: BSD-3-Clause
"""Every endpoint and error path over a real app with a process pool (SQLite, or Postgres in CI)."""

from __future__ import annotations

import math
from datetime import UTC, datetime, timedelta

import numpy as np
import pytest

from service.simulations.schemas import PAPER_EXAMPLE, Scenario
from solver import PEAK_KEYS, modal_analysis, paper_model, simulate

from ..accuracy import ENERGY, SAME, assert_close_to_scale
from ..conftest import wait_done

PROBLEM = "application/problem+json"


def post(client, body=None, **params):
    return client.post("/v1/simulations", json=body if body is not None else {}, params=params)


def assert_problem(resp, status, pointer=None):
    assert resp.status_code == status, resp.text
    assert resp.headers["content-type"].startswith(PROBLEM)
    body = resp.json()
    assert body["status"] == status and body["title"]
    if pointer is not None:
        assert pointer in [e["pointer"] for e in body["errors"]], body
    return body


def test_post_accepts_then_succeeds_with_the_paper_metrics(client):
    resp = post(client, {"name": "paper baseline"})
    assert resp.status_code == 202
    body = resp.json()
    assert resp.headers["location"] == f"/v1/simulations/{body['id']}"
    assert body["state"] in ("queued", "running", "succeeded") and body["scenario"] == {
        **Scenario().model_dump(mode="json"),
        "name": "paper baseline",
    }
    done = wait_done(client, body["id"])
    assert done["state"] == "succeeded" and done["error"] is None
    assert done["started_at"] and done["finished_at"]
    for b in ("bumper_beam", "crash_box_left", "crash_box_right", "chassis"):
        assert set(PEAK_KEYS) <= set(done["metrics"][b])
    ch = done["metrics"]["chassis"]
    assert_close_to_scale(ch["max_displacement"], 0.33708, rel=1e-4, what="README's figure, to its digits")
    assert ch["t_max_displacement"] == pytest.approx(0.1563, rel=1e-3)
    assert_close_to_scale(ch["max_velocity"], 3.7346, rel=1e-4, what="docs' figure, to its digits")
    assert_close_to_scale(ch["max_acceleration"], 77.60, rel=1e-4, what="docs' figure, to its digits")
    assert_close_to_scale(ch["min_acceleration"], -84.18, rel=1e-4, what="docs' figure, to its digits")
    assert set(done["metrics"]["elements"]) == {
        "beam_box_left",
        "beam_box_right",
        "box_chassis_left",
        "box_chassis_right",
        "chassis_ground_left",
        "chassis_ground_right",
    }
    assert_close_to_scale(
        done["metrics"]["energy"]["max_abs_residual"],
        0.0,
        done["metrics"]["energy"]["max_external_work"],
        ENERGY,
        what="residual",
    )


def test_wait_true_answers_201_with_the_finished_resource(client):
    resp = post(client, PAPER_EXAMPLE, wait="true")
    assert resp.status_code == 201
    body = resp.json()
    assert body["done"] and body["state"] == "succeeded" and "retry-after" not in resp.headers
    exact = simulate(paper_model()).peaks.body("chassis")
    for k, v in exact.items():
        assert_close_to_scale(body["metrics"]["chassis"][k], v, rel=SAME, what=k)


def test_overrides_and_pulses_reach_the_solver(client):
    body = {
        "vehicle": {"bumper_beam": {"mass": 2.0, "stiffness": 50000, "damping": 300, "left": {"stiffness": 80000}}},
        "impact": {
            "pulse": "tabulated",
            "samples": [[0.0, 0.0], [0.05, 60000.0], [0.12, 10000.0], [0.2, 0.0]],
            "initial_velocity": 1.5,
        },
        "simulation": {"end_time": 1.0, "output_interval": 0.002},
    }
    res = post(client, body, wait="true").json()
    assert res["state"] == "succeeded"
    m = res["metrics"]
    assert m["crash_box_left"]["max_displacement"] != pytest.approx(m["crash_box_right"]["max_displacement"], rel=1e-3)
    ts = client.get(f"/v1/simulations/{res['id']}/timeseries").json()
    assert len(ts["time"]) == 501 and ts["time"][-1] == pytest.approx(1.0)
    assert_close_to_scale(ts["channels"]["chassis.velocity"][0], 1.5, rel=SAME, what="initial velocity")


@pytest.mark.parametrize("pulse", ["half_sine", "haversine", "triangular", "rectangular"])
def test_every_pulse_kind_runs(client, pulse):
    res = post(client, {"impact": {"pulse": pulse, "peak_force": 50000, "duration": 0.1}}, wait="true").json()
    assert res["state"] == "succeeded"
    assert all(math.isfinite(v) for v in res["metrics"]["chassis"].values() if v is not None)


def test_timeseries_json_csv_and_selection(client):
    sim = post(client, wait="true").json()
    url = f"/v1/simulations/{sim['id']}/timeseries"
    full = client.get(url).json()
    assert len(full["time"]) == 2001
    names = set(full["channels"])
    for b in ("bumper_beam", "crash_box_left", "crash_box_right", "chassis"):
        assert {f"{b}.displacement", f"{b}.velocity", f"{b}.acceleration"} <= names
    assert {
        "beam_box_left.force",
        "beam_box_left.deformation",
        "energy.kinetic",
        "energy.residual",
        "energy.external_work",
    } <= names
    exact = simulate(paper_model())
    np.testing.assert_array_equal(full["channels"]["chassis.displacement"], exact.displacement[3])
    sel = client.get(url, params={"channels": "chassis.displacement,energy.kinetic"}).json()
    assert list(sel["channels"]) == ["chassis.displacement", "energy.kinetic"]
    csv = client.get(url, params={"format": "csv", "channels": "chassis.displacement"})
    assert csv.headers["content-type"].startswith("text/csv")
    lines = csv.text.strip().split("\n")
    assert lines[0] == "time [s],chassis.displacement [m]" and len(lines) == 2002
    assert float(lines[157].split(",")[1]) == exact.displacement[3][156]
    via_accept = client.get(url, headers={"Accept": "text/csv"})
    assert via_accept.text.split("\n")[0].startswith("time [s],")
    assert_problem(client.get(url, params={"channels": "chassis.nope"}), 422, "/channels")


def test_list_pages_newest_first_with_filters(client):
    ids = [
        post(client, {"name": f"run-{i}", "impact": {"peak_force": 10000.0 * (i + 1)}}, wait="true").json()["id"]
        for i in range(5)
    ]
    seen, token = [], ""
    while True:
        page = client.get("/v1/simulations", params={"page_size": 2, "page_token": token}).json()
        seen += [s["id"] for s in page["simulations"]]
        token = page["next_page_token"]
        if not token:
            break
    assert seen == ids[::-1]
    assert [s["id"] for s in client.get("/v1/simulations", params={"name": "run-3"}).json()["simulations"]] == [ids[3]]
    assert len(client.get("/v1/simulations", params={"state": "succeeded"}).json()["simulations"]) == 5
    assert client.get("/v1/simulations", params={"state": "failed"}).json()["simulations"] == []
    # chassis peak scales with the force: 0.337 m per 72 kN
    small = client.get("/v1/simulations", params={"chassis.max_displacement_lt": 0.15}).json()["simulations"]
    assert {s["id"] for s in small} == set(ids[:3])
    big = client.get(
        "/v1/simulations", params={"chassis.max_displacement_ge": 0.15, "chassis.max_acceleration_gt": 0}
    ).json()["simulations"]
    assert {s["id"] for s in big} == set(ids[3:])
    future = (datetime.now(UTC) + timedelta(hours=1)).isoformat()
    assert client.get("/v1/simulations", params={"created_after": future}).json()["simulations"] == []
    assert len(client.get("/v1/simulations", params={"created_before": future}).json()["simulations"]) == 5
    assert_problem(client.get("/v1/simulations", params={"page_token": "garbage"}), 422, "/page_token")
    token = client.get("/v1/simulations", params={"page_size": 1}).json()["next_page_token"]
    assert_problem(client.get("/v1/simulations", params={"page_token": token, "name": "x"}), 422, "/page_token")
    assert_problem(client.get("/v1/simulations", params={"chassis.max_displacement_lt": "abc"}), 422)
    assert_problem(
        client.get("/v1/simulations", params={"chassis.max_happiness_lt": 1}), 422, "/chassis.max_happiness_lt"
    )
    assert (
        len(
            client.get(
                "/v1/simulations", params={"energy.max_abs_residual_lt": 1e-3, "beam_box_left.max_force_gt": 0}
            ).json()["simulations"]
        )
        == 5
    )
    assert_problem(client.get("/v1/simulations", params={"page_size": -1}), 422, "/page_size")
    assert_problem(client.get("/v1/simulations", params={"state": "done"}), 422, "/state")
    capped = client.get("/v1/simulations", params={"page_size": 10_000}).json()
    assert len(capped["simulations"]) == 5


def test_delete_removes_the_run_and_its_data(client):
    sim = post(client, wait="true").json()
    assert client.delete(f"/v1/simulations/{sim['id']}").status_code == 204
    assert_problem(client.get(f"/v1/simulations/{sim['id']}"), 404)
    assert_problem(client.get(f"/v1/simulations/{sim['id']}/timeseries"), 404)
    assert_problem(client.delete(f"/v1/simulations/{sim['id']}"), 404)
    assert client.get("/v1/simulations", params={"chassis.max_displacement_gt": 0}).json()["simulations"] == []


def test_idempotency_key(client):
    key = {"Idempotency-Key": "abc-123"}
    a = client.post("/v1/simulations", json={"name": "x"}, headers=key)
    b = client.post("/v1/simulations", json={"name": "x"}, headers=key)
    assert a.json()["id"] == b.json()["id"]
    other = client.post("/v1/simulations", json={"name": "x", "impact": {"peak_force": 1.0}}, headers=key)
    assert_problem(other, 422, "/Idempotency-Key")
    assert len(client.get("/v1/simulations").json()["simulations"]) == 1


def test_identical_scenarios_reuse_the_stored_result(client):
    first = post(client, {"name": "a"}, wait="true").json()
    second = post(client, {"name": "b"}, wait="true").json()
    assert second["id"] != first["id"] and second["state"] == "succeeded"
    assert second["metrics"] == first["metrics"]
    ts1 = client.get(f"/v1/simulations/{first['id']}/timeseries").json()
    client.delete(f"/v1/simulations/{first['id']}")
    assert client.get(f"/v1/simulations/{second['id']}/timeseries").json() == ts1


@pytest.mark.parametrize(
    ("body", "pointer"),
    [
        ({"vehicle": {"chassis": {"mass": -1, "stiffness": 1, "damping": 1}}}, "/vehicle/chassis/mass"),
        ({"vehicle": {"chassis": {"mass": 0, "stiffness": 1, "damping": 1}}}, "/vehicle/chassis/mass"),
        (
            {"vehicle": {"crash_box_left": {"mass": 1, "stiffness": -5, "damping": 1}}},
            "/vehicle/crash_box_left/stiffness",
        ),
        (
            {"vehicle": {"bumper_beam": {"mass": 1, "stiffness": 5, "damping": 1, "left": {"damping": -1}}}},
            "/vehicle/bumper_beam/left/damping",
        ),
        (
            {"vehicle": {"crash_box_left": {"mass": 1, "stiffness": 5, "damping": 1, "left": {}}}},
            "/vehicle/crash_box_left/left",
        ),
        ({"impact": {"duration": "NaN"}}, "/impact/duration"),
        ({"impact": {"peak_force": "Infinity"}}, "/impact/peak_force"),
        ({"impact": {"duration": 0}}, "/impact/duration"),
        ({"impact": {"pulse": "sawtooth"}}, "/impact/pulse"),
        ({"impact": {"pulse": "tabulated"}}, "/impact"),
        ({"impact": {"pulse": "tabulated", "samples": [[0, 1], [0, 2]]}}, "/impact"),
        ({"impact": {"samples": [[0, 1], [1, 2]]}}, "/impact"),
        ({"impact": {"pulse": "tabulated", "samples": [[0, 1, 2], [1, 2]]}}, "/impact/samples/0"),
        ({"simulation": {"end_time": 1, "output_interval": 2}}, "/simulation"),
        ({"simulation": {"end_time": -1}}, "/simulation/end_time"),
        ({"simulation": {"end_time": 100, "output_interval": 1e-4}}, "/simulation/output_interval"),
        ({"colour": "red"}, "/colour"),
        ({"name": "x" * 201}, "/name"),
    ],
)
def test_bad_scenarios_get_422_naming_the_field(client, body, pointer):
    assert_problem(post(client, body), 422, pointer)
    assert client.get("/v1/simulations").json()["simulations"] == []


def test_malformed_json_and_oversized_bodies(client):
    resp = client.post("/v1/simulations", content=b"{not json", headers={"content-type": "application/json"})
    assert assert_problem(resp, 400)["column"] == 2
    huge = {"impact": {"pulse": "tabulated", "samples": [[i * 1e-6, 1.0] for i in range(150_000)]}}
    assert_problem(post(client, huge), 413)
    many = {"impact": {"pulse": "tabulated", "samples": [[i * 1e-6, 1.0] for i in range(100_001)]}}
    resp = client.post("/v1/simulations", json=many, headers={})
    assert resp.status_code in (413, 422)


def test_unknown_ids_and_routes_are_problems(client):
    assert_problem(client.get("/v1/simulations/does-not-exist"), 404)
    assert_problem(client.get("/v1/nothing-here"), 404)
    assert_problem(client.put("/v1/simulations"), 405)


def test_presets(client):
    presets = client.get("/v1/presets").json()
    paper = next(p for p in presets if p["name"] == "paper-2026")
    assert paper["scenario"] == {**Scenario().model_dump(mode="json"), "name": "paper-2026"}
    assert client.get("/v1/presets/paper-2026").json() == paper
    assert_problem(client.get("/v1/presets/none"), 404)


def test_modal_analysis_matches_the_solver(client):
    resp = client.post(
        "/v1/analysis/modal", json={"vehicle": {"chassis": {"mass": 300, "stiffness": 1e5, "damping": 4000}}}
    )
    assert resp.status_code == 200
    body = resp.json()
    ref = modal_analysis(paper_model(M3=300.0, B3L=4000.0, B3R=4000.0))
    assert_close_to_scale([m["frequency_hz"] for m in body["modes"]], ref.frequencies_hz, ref.frequencies_hz, SAME)
    assert_close_to_scale([m["damping_ratio"] for m in body["modes"]], ref.damping_ratios, ref.damping_ratios, SAME)
    assert len(body["poles"]) == 8
    assert_problem(
        client.post("/v1/analysis/modal", json={"vehicle": {"chassis": {"mass": -3}}}), 422, "/vehicle/chassis/mass"
    )


def test_health_and_docs(client):
    assert client.get("/healthz").json() == {"status": "ok"}
    ready = client.get("/readyz")
    assert ready.status_code == 200 and ready.json()["status"] == "ready"
    assert "swagger" in client.get("/docs").text.lower()
    schema = client.get("/openapi.json").json()
    assert {
        "/v1/simulations",
        "/v1/simulations/{sim_id}",
        "/v1/simulations/{sim_id}/timeseries",
        "/v1/presets",
        "/v1/analysis/modal",
        "/healthz",
        "/readyz",
    } <= set(schema["paths"])
    scen = schema["components"]["schemas"]["Scenario"]
    assert scen["examples"][0] == PAPER_EXAMPLE
    comp = schema["components"]["schemas"]["Component"]["properties"]
    assert "[kg]" in comp["mass"]["description"] and "[N/m]" in comp["stiffness"]["description"]


def test_stored_metrics_are_finite(client, engine):
    from sqlalchemy import text

    post(client, wait="true")
    with engine.connect() as conn:
        values = [r[0] for r in conn.execute(text("SELECT value FROM simulation_metrics"))]
    assert values and all(math.isfinite(v) for v in values)


@pytest.mark.parametrize(
    "scenario",
    [
        {},
        {
            "vehicle": {"chassis": {"mass": 300.0, "stiffness": 8e4, "damping": 3e3, "right": {"stiffness": 1.2e5}}},
            "impact": {"pulse": "triangular", "initial_velocity": 2.0},
        },
    ],
)
def test_derived_channels_equal_the_solver_to_rounding(scenario):
    from service.simulations.build import solver_model
    from service.simulations.metrics import derivation_of, expand_channels, stored_channels

    model = solver_model(Scenario.model_validate(scenario))
    res = simulate(model, 2.0, 1e-3)
    full = expand_channels(stored_channels(res), derivation_of(model))
    ref = res.channels
    assert list(full) == list(ref)
    energy_scale = float(np.max(np.abs(ref["energy.external_work"]))) + res.energy.initial
    for name in ref:
        scale = energy_scale if name.startswith("energy.") else float(np.max(np.abs(ref[name])))
        assert_close_to_scale(full[name], ref[name], scale, SAME, what=name)


def test_streamed_oversized_body_is_413(client):
    def chunks():
        for _ in range(40):
            yield b" " * 100_000

    resp = client.post("/v1/simulations", content=chunks(), headers={"content-type": "application/json"})
    assert_problem(resp, 413)


def test_created_filters_compare_instants_not_wall_clock(client):
    sim = post(client).json()
    created = datetime.fromisoformat(sim["created_at"].replace("Z", "+00:00"))
    east = (created + timedelta(hours=2)).replace(tzinfo=None).isoformat() + "+02:00"  # the same instant
    assert [s["id"] for s in client.get("/v1/simulations", params={"created_after": east}).json()["simulations"]] == [
        sim["id"]
    ]
    later = (created + timedelta(seconds=1) - timedelta(hours=5)).replace(tzinfo=None).isoformat() + "-05:00"
    assert [s["id"] for s in client.get("/v1/simulations", params={"created_before": later}).json()["simulations"]] == [
        sim["id"]
    ]
