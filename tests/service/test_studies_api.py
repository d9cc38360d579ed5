# SPDX-License-Identifier: BSD-3-Clause
"""Studies through the API: grids against single runs, sensitivities, optimisation, cancel, recovery, Dask."""

from __future__ import annotations

import io
import os
import signal
import time

import numpy as np
import pytest

from solver import make_pulse, paper_model, simulate

from ..accuracy import BATCH, SAME, assert_close_to_scale
from ..conftest import LiveServer, poll, wait_done

PAPER_METRICS = [
    "chassis.max_displacement",
    "chassis.max_acceleration",
    "chassis.t_max_displacement",
    "bumper_beam.min_velocity",
]


def wait_study(c, sid: str, timeout: float = 60.0) -> dict:
    deadline = time.monotonic() + timeout
    while True:
        body = c.get(f"/v1/studies/{sid}").json()
        if body["done"] or time.monotonic() > deadline:
            return body
        time.sleep(0.05)


def post(c, body: dict) -> dict:
    r = c.post("/v1/studies", json=body)
    assert r.status_code == 202, r.text
    assert r.headers["location"] == f"/v1/studies/{r.json()['id']}"
    return r.json()


def all_rows(c, sid: str, page_size: int = 7) -> list[dict]:
    rows, token = [], ""
    while True:
        page = c.get(f"/v1/studies/{sid}/rows", params={"page_size": page_size, "page_token": token}).json()
        rows += page["rows"]
        token = page["next_page_token"]
        if not token:
            return rows


def test_grid_reproduces_single_simulations_row_for_row(client):
    body = {
        "kind": "grid",
        "preset": "paper-2026",
        "metrics": PAPER_METRICS,
        "parameters": [
            {"path": "vehicle.crash_box_left.stiffness", "values": [20000, 40000, 90000]},
            {"path": "vehicle.chassis.damping", "values": [2500, 5000]},
            {"path": "impact.duration", "values": [0.1, 0.2]},
        ],
    }
    done = wait_study(client, post(client, body)["id"])
    assert done["state"] == "succeeded", done
    assert done["progress"]["done"] == done["progress"]["total"] == 12
    rows = all_rows(client, done["id"])
    assert [r["index"] for r in rows] == list(range(12))
    preset = client.get("/v1/presets/paper-2026").json()["scenario"]
    for r in rows:
        sc = {**preset}
        sc["vehicle"] = {
            **preset["vehicle"],
            "crash_box_left": {
                **preset["vehicle"]["crash_box_left"],
                "stiffness": r["parameters"]["vehicle.crash_box_left.stiffness"],
            },
            "chassis": {**preset["vehicle"]["chassis"], "damping": r["parameters"]["vehicle.chassis.damping"]},
        }
        sc["impact"] = {**preset["impact"], "duration": r["parameters"]["impact.duration"]}
        sim = client.post("/v1/simulations", params={"wait": "true"}, json=sc).json()
        assert sim["state"] == "succeeded"
        for m in PAPER_METRICS:
            body_, key = m.split(".")
            assert_close_to_scale(r["metrics"][m], sim["metrics"][body_][key], rel=BATCH, what=f"{r} {m}")


def test_grid_of_a_crush_model_runs_each_scenario_fully(client):
    body = {
        "kind": "grid",
        "preset": "barrier-four-mass",
        "parameters": [{"path": "impact.speed", "values": [12.0, 15.6]}],
        "metrics": ["impact.dynamic_crush", "chassis.min_acceleration"],
    }
    done = wait_study(client, post(client, body)["id"])
    assert done["state"] == "succeeded", done
    preset = client.get("/v1/presets/barrier-four-mass").json()["scenario"]
    for r in all_rows(client, done["id"]):
        sc = {**preset, "impact": {**preset["impact"], "speed": r["parameters"]["impact.speed"]}}
        sim = client.post("/v1/simulations", params={"wait": "true"}, json=sc).json()
        assert_close_to_scale(
            r["metrics"]["impact.dynamic_crush"],
            sim["metrics"]["impact"]["dynamic_crush"],
            rel=SAME,
            what="dynamic crush",
        )
        assert_close_to_scale(
            r["metrics"]["chassis.min_acceleration"],
            sim["metrics"]["chassis"]["min_acceleration"],
            rel=SAME,
            what="min acceleration",
        )


def test_sample_study_summary_csv_and_kept_histories(client):
    body = {
        "kind": "sample",
        "preset": "paper-2026",
        "n": 300,
        "sampler": "lhs",
        "seed": 5,
        "keep_histories": 2,
        "metrics": ["chassis.max_displacement", "chassis.max_acceleration"],
        "rank_by": "chassis.max_acceleration",
        "parameters": [
            {"path": "vehicle.crash_box_right.stiffness", "lower": 1e4, "upper": 1e5, "scale": "log"},
            {"path": "impact.peak_force", "lower": 36000, "upper": 108000},
        ],
    }
    done = wait_study(client, post(client, body)["id"])
    assert done["state"] == "succeeded", done
    rows = all_rows(client, done["id"], page_size=64)
    assert len(rows) == 300 and all(r["ok"] for r in rows)
    acc = np.array([r["metrics"]["chassis.max_acceleration"] for r in rows])
    s = done["summary"]["metrics"]["chassis.max_acceleration"]
    assert s["count"] == 300 and s["min"] == acc.min() and s["max"] == acc.max()
    assert_close_to_scale(s["q50"], np.quantile(acc, 0.5), rel=SAME, what="median")
    best = done["summary"]["best"]
    assert [b["index"] for b in best] == list(np.argsort(acc, kind="stable")[:10])
    csv = client.get(f"/v1/studies/{done['id']}/rows.csv")
    assert csv.headers["content-type"].startswith("text/csv")
    table = np.genfromtxt(io.StringIO(csv.text), delimiter=",", names=True)
    assert table.shape == (300,)
    np.testing.assert_array_equal(table["chassismax_acceleration_ms2"], acc)
    kept = done["result"]["simulations"]
    assert [k["row"] for k in kept] == [b["index"] for b in best[:2]]
    for k in kept:
        sim = wait_done(client, k["simulation_id"])
        assert sim["state"] == "succeeded"
        assert_close_to_scale(sim["metrics"]["chassis"]["max_acceleration"], acc[k["row"]], rel=BATCH, what="kept")
        assert client.get(f"/v1/simulations/{k['simulation_id']}/timeseries").status_code == 200
    # any other row on demand
    r = client.post(f"/v1/studies/{done['id']}/rows/123:simulate")
    assert r.status_code == 202, r.text
    sim = wait_done(client, r.json()["id"])
    assert_close_to_scale(
        sim["metrics"]["chassis"]["max_displacement"],
        rows[123]["metrics"]["chassis.max_displacement"],
        rel=BATCH,
        what="row 123",
    )
    assert sim["scenario"]["impact"]["peak_force"] == rows[123]["parameters"]["impact.peak_force"]
    assert client.post(f"/v1/studies/{done['id']}/rows/300:simulate").status_code == 404


def test_local_sensitivity_matches_linearity_and_finite_differences(client):
    body = {
        "kind": "sensitivity",
        "preset": "paper-2026",
        "metrics": ["chassis.max_displacement"],
        "parameters": [
            {"path": "impact.peak_force", "lower": 36000, "upper": 108000},
            {"path": "vehicle.chassis.stiffness", "lower": 50000, "upper": 200000},
        ],
    }
    done = wait_study(client, post(client, body)["id"])
    assert done["state"] == "succeeded", done
    local = done["result"]["local"]["chassis.max_displacement"]
    # the model is linear in the force: elasticity exactly 1, swings proportional to the bounds
    assert_close_to_scale(
        local["parameters"]["impact.peak_force"]["elasticity"],
        1.0,
        rel=1e-7,
        what="elasticity (a central difference of batch peaks)",
    )
    assert_close_to_scale(local["parameters"]["impact.peak_force"]["at_upper"], local["base"] * 1.5, rel=BATCH)
    # an independent central difference of the solver with a 10x larger step
    k0, h = 100000.0, 1e-2

    def peak(k3: float) -> float:
        m = paper_model(k3L=k3, k3R=k3)
        return simulate(m, 2.0, 1e-3).peaks.max["chassis.displacement"].value

    fd = (peak(k0 * (1 + h)) - peak(k0 * (1 - h))) / (2 * h) / peak(k0)
    assert_close_to_scale(
        local["parameters"]["vehicle.chassis.stiffness"]["elasticity"],
        fd,
        rel=2e-4,
        what="elasticity against a 10 times wider difference (truncation, not accuracy)",
    )
    # tornado order: the force swing is x(108 kN) - x(36 kN) = the base peak; the stiffness swing from two runs
    stiff_swing = abs(peak(50000.0) - peak(200000.0))
    order = ["impact.peak_force", "vehicle.chassis.stiffness"]
    assert local["ranking"] == (order if local["base"] > stiff_swing else order[::-1])
    assert_close_to_scale(local["parameters"]["vehicle.chassis.stiffness"]["at_lower"], peak(50000.0), rel=BATCH)


def test_global_sobol_indices_through_the_api(client):
    body = {
        "kind": "sensitivity",
        "preset": "paper-2026",
        "n": 256,
        "seed": 2,
        "metrics": ["chassis.max_displacement"],
        "parameters": [
            {"path": "impact.peak_force", "lower": 36000, "upper": 108000},
            {"path": "vehicle.bumper_beam.mass", "lower": 1.5, "upper": 2.5},
        ],
    }
    done = wait_study(client, post(client, body)["id"])
    assert done["state"] == "succeeded", done
    assert done["progress"]["total"] == 1 + 4 * 2 + 256 * 4
    sob = done["result"]["sobol"]["chassis.max_displacement"]
    # the force explains almost all of the variance, the bumper mass (0.8 % of the vehicle) next to nothing
    assert sob["impact.peak_force"]["ST"] > 0.9
    assert sob["vehicle.bumper_beam.mass"]["ST"] < 0.05
    assert all(v["S1_conf"] >= 0 for v in sob.values())


def test_optimiser_finds_the_analytic_optimum_of_the_linear_model(client):
    # peaks are linear in the force: min acceleration s.t. displacement >= 0.2 m is F* = 0.2 / (x per newton)
    x1 = simulate(paper_model(), 2.0, 1e-3).peaks.max["chassis.displacement"].value / 72000.0
    body = {
        "kind": "optimize",
        "preset": "paper-2026",
        "seed": 3,
        "max_iterations": 200,
        "tolerance": 1e-12,
        "parameters": [{"path": "impact.peak_force", "lower": 10000, "upper": 100000}],
        "objective": {"metric": "chassis.max_acceleration", "absolute": True},
        "constraints": [{"metric": "chassis.max_displacement", "op": ">=", "value": 0.2}],
    }
    done = wait_study(client, post(client, body)["id"])
    assert done["state"] == "succeeded", done
    res = done["result"]
    assert res["feasible"] and res["constraints"][0]["satisfied"]
    assert res["optimum"]["parameters"]["impact.peak_force"] == pytest.approx(0.2 / x1, rel=1e-3)
    assert res["converged"] is True and res["warnings"] == []
    assert done["progress"]["done"] == res["evaluations"] == done["progress"]["total"]
    assert len(all_rows(client, done["id"], page_size=500)) == res["evaluations"]


def test_an_optimisation_says_when_it_did_not_converge_or_ended_on_a_bound(client):
    # the acceleration grows with the force: its minimum is on the lower bound; 2 generations are not enough
    body = {
        "kind": "optimize",
        "preset": "paper-2026",
        "seed": 4,
        "max_iterations": 2,
        "tolerance": 1e-12,
        "parameters": [
            {"path": "impact.peak_force", "lower": 10000, "upper": 100000},
            {"path": "vehicle.chassis.stiffness", "lower": 50000, "upper": 200000},
        ],
        "objective": {"metric": "chassis.max_acceleration", "absolute": True},
    }
    done = wait_study(client, post(client, body)["id"])
    assert done["state"] == "succeeded", done
    res = done["result"]
    assert res["status"] == "stopped" and res["converged"] is False
    codes = {w["code"]: w for w in res["warnings"]}
    assert (
        codes["iteration_limit"]["pointer"] == "/max_iterations"
        and "max_iterations" in codes["iteration_limit"]["hint"]
    )
    page = client.get(f"/studies/{done['id']}").text
    assert "did not converge" in page and "iteration_limit" in page and "/max_iterations" in page
    # long enough to converge: on the lower bound of the force, and it says so
    body |= {"max_iterations": 300, "tolerance": 1e-8, "parameters": body["parameters"][:1]}
    res = wait_study(client, post(client, body)["id"])["result"]
    assert res["optimum"]["parameters"]["impact.peak_force"] == pytest.approx(10000, rel=1e-5)
    assert res["converged"] is True
    assert [(w["code"], w["pointer"]) for w in res["warnings"]] == [("on_bound", "/parameters/0/lower")]


def test_inverse_targets_recover_known_parameters(client):
    pulse = make_pulse("half_sine", peak_force=60000.0, duration=0.2)
    truth = simulate(paper_model(pulse, k3L=150000.0, k3R=150000.0), 2.0, 1e-3).peaks
    body = {
        "kind": "optimize",
        "preset": "paper-2026",
        "seed": 1,
        "max_iterations": 40,
        "parameters": [
            {"path": "impact.peak_force", "lower": 30000, "upper": 100000},
            {"path": "vehicle.chassis.stiffness", "lower": 50000, "upper": 200000},
        ],
        "targets": [
            {"metric": "chassis.max_displacement", "value": truth.max["chassis.displacement"].value},
            {"metric": "chassis.max_acceleration", "value": truth.max["chassis.acceleration"].value},
        ],
    }
    done = wait_study(client, post(client, body)["id"], timeout=120)
    assert done["state"] == "succeeded", done
    for t in done["result"]["targets"]:
        assert abs(t["relative_error"]) < 1e-6, t
    assert done["result"]["converged"] is True and done["result"]["warnings"] == []
    found = done["result"]["optimum"]["parameters"]
    assert found["impact.peak_force"] == pytest.approx(60000.0, rel=1e-4)
    assert found["vehicle.chassis.stiffness"] == pytest.approx(150000.0, rel=1e-4)


BAD = [
    ({"parameters": [{"path": "vehicle.crash_box_left.stifness", "lower": 1, "upper": 2}]}, "/parameters/0/path"),
    ({"parameters": [{"path": "vehicle.crash_box_left.stiffness", "lower": 5, "upper": 2}]}, "/parameters/0/upper"),
    ({"parameters": [{"path": "vehicle.crash_box_left.stiffness", "lower": -5, "upper": 2}]}, "/parameters/0/lower"),
    ({"n": 10**9}, "/n"),
    ({"n": 0}, "/n"),
    ({"kind": "optimize", "n": None, "objective": {"metric": "chassis.max_speed"}}, "/objective/metric"),
    ({"kind": "optimize", "n": None, "objective": {"metric": "rear_axle.max_displacement"}}, "/objective/metric"),
    ({"kind": "optimize", "n": None}, "/objective"),
    ({"metrics": ["chassis.peak"]}, "/metrics/0"),
    ({"preset": "nope"}, "/preset"),
    ({"kind": "grid"}, "/parameters/0/values"),
    ({"parameters": [{"path": "name", "lower": 1, "upper": 2}]}, "/parameters/0/path"),
]


@pytest.mark.parametrize(("over", "pointer"), BAD)
def test_bad_studies_get_422_naming_the_field(client, over, pointer):
    body = {
        "kind": "sample",
        "preset": "paper-2026",
        "n": 10,
        "parameters": [{"path": "vehicle.crash_box_left.stiffness", "lower": 1e4, "upper": 1e5}],
    } | over
    body = {k: v for k, v in body.items() if v is not None}
    r = client.post("/v1/studies", json=body)
    assert r.status_code == 422, r.text
    assert r.headers["content-type"] == "application/problem+json"
    assert pointer in [e["pointer"] for e in r.json()["errors"]], r.json()
    assert client.get("/v1/studies").json()["studies"] == []


def test_a_cancelled_study_keeps_its_finished_rows(make_client):
    with make_client(study_chunk_rows=256) as c:
        body = {
            "kind": "sample",
            "preset": "paper-2026",
            "n": 200_000,
            "metrics": ["chassis.max_displacement"],
            "parameters": [{"path": "impact.peak_force", "lower": 36000, "upper": 108000}],
        }
        sid = post(c, body)["id"]
        assert poll(lambda: c.get(f"/v1/studies/{sid}").json()["progress"]["done"] >= 512, timeout=60)
        r = c.post(f"/v1/studies/{sid}:cancel")
        assert r.status_code == 200 and r.json()["state"] == "cancelled"
        # done once the chunks in flight are stored and the summary written
        assert poll(lambda: c.get(f"/v1/studies/{sid}").json()["done"], timeout=30)
        done = c.get(f"/v1/studies/{sid}").json()
        assert done["summary"] is not None and done["finished_at"] is not None
        assert done["state"] == "cancelled" and done["done"]
        n = done["progress"]["done"]
        assert 512 <= n < 200_000
        assert done["summary"]["rows"] == n == done["summary"]["metrics"]["chassis.max_displacement"]["count"]
        rows = c.get(f"/v1/studies/{sid}/rows.csv").text.strip().splitlines()
        assert len(rows) == n + 1
        assert c.post(f"/v1/studies/{sid}:cancel").status_code == 409
        # every kept row is right: the model is linear in the force
        x1 = simulate(paper_model(), 2.0, 1e-3).peaks.max["chassis.displacement"].value / 72000.0
        table = np.genfromtxt(io.StringIO("\n".join(rows)), delimiter=",", names=True)
        assert_close_to_scale(table["chassismax_displacement_m"], table["impactpeak_force_N"] * x1, rel=BATCH)


def test_an_interrupted_study_resumes_after_a_restart(database_url, clean_db):
    body = {
        "kind": "sample",
        "preset": "paper-2026",
        "n": 60_000,
        "seed": 9,
        "metrics": ["chassis.max_displacement"],
        "parameters": [{"path": "impact.peak_force", "lower": 36000, "upper": 108000}],
    }
    import os
    import signal

    import httpx

    srv = LiveServer(database_url, CRASHLPM_STUDY_CHUNK_ROWS="1024").start(own_group=True)

    try:
        with httpx.Client(base_url=srv.url, timeout=30) as c:
            sid = post(c, body)["id"]
            assert poll(lambda: c.get(f"/v1/studies/{sid}").json()["progress"]["done"] >= 2048, timeout=60)
        assert srv.proc is not None
        os.killpg(srv.proc.pid, signal.SIGKILL)  # the server and its workers die mid-study: no shutdown code runs
        srv.proc.wait(10)
        srv.proc = None
        srv.env["CRASHLPM_STUDY_CHUNK_ROWS"] = "700"  # a resumed study keeps the chunks it was created with
        srv.start(own_group=True)
        with httpx.Client(base_url=srv.url, timeout=30) as c:
            done = wait_study(c, sid, timeout=120)
            assert done["state"] == "succeeded", done
            assert done["progress"]["done"] == 60_000 and done["summary"]["rows"] == 60_000
            text = c.get(f"/v1/studies/{sid}/rows.csv").text
    finally:
        srv.stop()
    table = np.genfromtxt(io.StringIO(text), delimiter=",", names=True)
    assert list(table["index"].astype(int)) == list(range(60_000))  # each row once, in order


def test_dask_backend_gives_the_same_rows_as_the_local_pool(make_client):
    import distributed

    from service.kit.pool import dask_pool

    body = {
        "kind": "sample",
        "preset": "paper-2026",
        "n": 600,
        "seed": 11,
        "sampler": "halton",
        "metrics": ["chassis.max_displacement", "crash_box_left.min_acceleration"],
        "parameters": [
            {"path": "vehicle.crash_box_left.damping", "lower": 100, "upper": 400},
            {"path": "impact.peak_force", "lower": 36000, "upper": 108000},
        ],
    }
    with make_client(study_chunk_rows=128) as c:
        local = c.get(f"/v1/studies/{wait_study(c, post(c, body)['id'])['id']}/rows.csv").text
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as lc,
        distributed.Client(lc) as dc,
    ):
        with make_client(study_chunk_rows=128, executor_factory=dask_pool(dc)) as c:
            done = wait_study(c, post(c, body)["id"])
            assert done["state"] == "succeeded", done
            remote = c.get(f"/v1/studies/{done['id']}/rows.csv").text
            # simulations run on the cluster too
            sim = c.post("/v1/simulations", params={"wait": "true"}, json={"name": "on-dask"}).json()
            assert sim["state"] == "succeeded"
    assert remote == local


def test_summary_in_bounded_column_groups_matches_numpy(client, monkeypatch):
    from service.studies import summary as stu

    monkeypatch.setattr(stu, "SUMMARY_FLOATS", 50)  # one metric column at a time for 200 rows
    assert stu.column_groups(200, 3) == [[0], [1], [2]]
    body = {
        "kind": "sample",
        "preset": "paper-2026",
        "n": 200,
        "seed": 8,
        "rank_by": "chassis.min_acceleration",
        "rank_order": "max",
        "metrics": ["chassis.max_displacement", "chassis.min_acceleration", "bumper_beam.max_velocity"],
        "parameters": [{"path": "vehicle.chassis.damping", "lower": 1000, "upper": 9000}],
    }
    done = wait_study(client, post(client, body)["id"])
    assert done["state"] == "succeeded", done
    rows = all_rows(client, done["id"], page_size=50)
    for m in body["metrics"]:
        col = np.array([r["metrics"][m] for r in rows])
        s = done["summary"]["metrics"][m]
        assert (s["min"], s["max"], s["count"]) == (col.min(), col.max(), 200)
        assert_close_to_scale(s["mean"], col.mean(), rel=SAME, what=f"mean of {m}")
        assert_close_to_scale(s["q95"], np.quantile(col, 0.95), rel=SAME, what=f"q95 of {m}")
    acc = np.array([r["metrics"]["chassis.min_acceleration"] for r in rows])
    assert [b["index"] for b in done["summary"]["best"]] == list(np.argsort(-acc, kind="stable")[:10])
    assert all(b == rows[b["index"]] for b in done["summary"]["best"])


def test_a_metric_a_run_does_not_define_is_null_alone(client):
    body = {
        "kind": "grid",
        "preset": "barrier-four-mass",
        "parameters": [{"path": "impact.speed", "values": [12.0]}],
        "metrics": ["barrier_bumper.permanent_set", "impact.dynamic_crush"],
    }
    done = wait_study(client, post(client, body)["id"])
    assert done["state"] == "succeeded" and done["progress"]["failed"] == 0, done
    (row,) = all_rows(client, done["id"])
    assert row["ok"] and row["metrics"]["barrier_bumper.permanent_set"] is None  # a contact keeps no set
    assert row["metrics"]["impact.dynamic_crush"] > 0
    assert done["summary"]["metrics"]["barrier_bumper.permanent_set"] == {"count": 0}
    assert done["summary"]["metrics"]["impact.dynamic_crush"]["count"] == 1


MORE_BAD = [
    ({"base": {"simulation": {"end_time": 2.0, "output_interval": 5e-6}}, "preset": None}, "/base/simulation"),
    (
        {
            "kind": "grid",
            "n": None,
            "parameters": [{"path": "vehicle.chassis.mass", "lower": 100, "upper": 300, "values": [1e-7, 250]}],
        },
        "/parameters/0/values",
    ),
    ({"parameters": [{"path": "simulation.output_interval", "lower": 1e-6, "upper": 1e-3}]}, "/parameters/0/lower"),
    ({"kind": "sensitivity", "n": 1}, "/n"),
    ({"kind": "sensitivity", "n": 48}, "/n"),
]


@pytest.mark.parametrize(("over", "prefix"), MORE_BAD)
def test_limits_and_every_value_of_a_parameter_are_checked(client, over, prefix):
    body = {
        "kind": "sample",
        "preset": "paper-2026",
        "n": 10,
        "parameters": [{"path": "vehicle.crash_box_left.stiffness", "lower": 1e4, "upper": 1e5}],
    } | over
    body = {k: v for k, v in body.items() if v is not None}
    r = client.post("/v1/studies", json=body)
    assert r.status_code == 422, r.text
    assert any(e["pointer"].startswith(prefix) for e in r.json()["errors"]), r.json()


def test_best_rows_of_an_optimisation_are_feasible(client):
    body = {
        "kind": "optimize",
        "preset": "paper-2026",
        "seed": 2,
        "max_iterations": 15,
        "keep_histories": 1,
        "parameters": [{"path": "impact.peak_force", "lower": 10000, "upper": 100000}],
        "objective": {"metric": "chassis.max_acceleration", "absolute": True},
        "constraints": [{"metric": "chassis.max_displacement", "op": ">=", "value": 0.3}],
    }
    done = wait_study(client, post(client, body)["id"])
    assert done["state"] == "succeeded", done
    best = done["summary"]["best"]
    assert best[0]["metrics"]["chassis.max_displacement"] >= 0.3
    assert best[0]["parameters"] == done["result"]["optimum"]["parameters"]
    assert done["result"]["simulations"][0]["row"] == best[0]["index"]


def test_a_study_survives_its_pool_being_killed_and_simulations_still_run(make_client):
    with make_client(study_chunk_rows=512) as c:
        body = {
            "kind": "sample",
            "preset": "paper-2026",
            "n": 20_000,
            "metrics": ["chassis.max_displacement"],
            "parameters": [{"path": "impact.peak_force", "lower": 36000, "upper": 108000}],
        }
        sid = post(c, body)["id"]
        assert poll(lambda: c.get(f"/v1/studies/{sid}").json()["progress"]["done"] >= 1024, timeout=60)
        for pid in c.app.state.runner.pool.worker_pids():  # every worker dies mid-chunk
            os.kill(pid, signal.SIGKILL)
        sim = c.post("/v1/simulations", json={"name": "after-the-crash"}).json()
        done = wait_study(c, sid)
        assert done["state"] == "succeeded" and done["progress"]["done"] == 20_000, done
        assert wait_done(c, sim["id"])["state"] == "succeeded"


def test_a_study_that_keeps_killing_the_service_is_failed_not_resumed_forever(make_client):
    from service.kit.db import session_scope
    from service.studies import service as stu
    from service.studies.driver import MAX_STARTS
    from service.studies.schemas import StudyRequest

    body = {
        "kind": "sample",
        "preset": "paper-2026",
        "n": 100,
        "metrics": ["chassis.max_displacement"],
        "parameters": [{"path": "impact.peak_force", "lower": 36000, "upper": 108000}],
    }
    with make_client() as c:
        state = c.app.state
        with session_scope(state.sessions) as s:
            row = stu.create(session=s, settings=state.settings, req=StudyRequest.model_validate(body))
            row.attempts, sid = MAX_STARTS, row.id  # as if the service had died that often running it
    with make_client() as c:
        done = wait_study(c, sid)
        assert done["state"] == "failed" and done["error"]["type"].endswith("/interrupted"), done
        assert done["summary"] == {"rows": 0, "ok": 0, "metrics": {}, "best": []}


def test_row_page_tokens_are_bound_to_their_study(client):
    body = {
        "kind": "grid",
        "preset": "paper-2026",
        "metrics": ["chassis.max_displacement"],
        "parameters": [{"path": "vehicle.chassis.damping", "values": [2500, 5000, 7500]}],
    }
    a, b = (wait_study(client, post(client, body)["id"]) for _ in range(2))
    token = client.get(f"/v1/studies/{a['id']}/rows", params={"page_size": 1}).json()["next_page_token"]
    assert client.get(f"/v1/studies/{a['id']}/rows", params={"page_token": token}).status_code == 200
    body_part, sig = token.rsplit(".", 1)
    for bad in ("garbage", token[:-1] + ("0" if token[-1] != "0" else "1"), body_part + "x." + sig):
        r = client.get(f"/v1/studies/{a['id']}/rows", params={"page_token": bad})
        assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == "/page_token", r.text
    r = client.get(f"/v1/studies/{b['id']}/rows", params={"page_token": token})
    assert r.status_code == 422 and r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["errors"][0]["pointer"] == "/page_token"
