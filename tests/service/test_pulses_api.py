# SPDX-License-Identifier: BSD-3-Clause
"""Pulses end to end: JSON, CSV and EV5 uploads, bad uploads, severity of pulses and simulations."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from service.pulses.service import mean_of  # noqa: F401  (import check of the service module)
from solver import G0, remove_bias, severity

from ..accuracy import PULSE, SAME, assert_close_to_scale
from ..nhtsa import DATA
from .test_api import assert_problem, post

V0 = 57.09 / 3.6


@pytest.fixture(scope="module")
def nhtsa() -> Path:
    assert (DATA / "v10146.EV5").is_file(), f"NHTSA test 10146 data missing at {DATA}"
    return DATA


def upload_ev5(client, data: Path, curves=("093", "094"), **form):
    files = [("header", ("v10146.EV5", (data / "v10146.EV5").read_bytes(), "text/plain"))]
    files += [("channels", (f"v10146.{c}", (data / f"v10146.{c}").read_bytes(), "text/plain")) for c in curves]
    return client.post("/v1/pulses", files=files, data=form)


def square(a_g=20.0, T=0.08, dt=1e-4):
    """Deceleration a_g from dt to T with one-sample ramps, 10 ms of pre-impact zeros; v0 = A T stops it at T + dt.

    Closed forms of this trapezoid: crush A T (T + dt) / 2 at T + dt, ESW = A T / (T + dt), no rebound.
    """
    i = np.arange(-100, int(round((T + 0.05) / dt)))
    t = i * dt
    a = np.where((i >= 1) & (i <= int(round(T / dt))), -a_g, 0.0)
    return t, a, a_g * G0 * T


def count(client):
    return len(client.get("/v1/pulses", params={"page_size": 100}).json()["pulses"])


def test_json_upload_roundtrip_and_delete(client):
    t, a, _ = square()
    resp = client.post(
        "/v1/pulses",
        json={
            "name": "sq",
            "time": t.tolist(),
            "acceleration": a.tolist(),
            "unit": "g",
            "impact_speed": 15.6,
            "test_mass": 1500,
        },
    )
    assert resp.status_code == 201, resp.text
    body = resp.json()
    assert resp.headers["location"] == f"/v1/pulses/{body['id']}"
    ch = body["channels"][0]
    assert ch["n_samples"] == t.size and ch["sample_interval"] == pytest.approx(1e-4, rel=1e-9)
    assert ch["first_time"] == pytest.approx(-0.01) and body["test_mass"] == 1500 and body["source"] == "json"
    data = client.get(f"/v1/pulses/{body['id']}/data").json()
    np.testing.assert_array_equal(data["time"]["acceleration"], t)
    assert_close_to_scale(data["acceleration"]["acceleration"], a * G0, rel=SAME, what="stored in m/s^2")
    csv = client.get(f"/v1/pulses/{body['id']}/data", params={"format": "csv"})
    assert csv.text.splitlines()[0] == "time [s],acceleration [m/s^2]" and len(csv.text.splitlines()) == t.size + 1
    assert client.get(f"/v1/pulses/{body['id']}").json()["id"] == body["id"]
    assert client.delete(f"/v1/pulses/{body['id']}").status_code == 204
    assert_problem(client.get(f"/v1/pulses/{body['id']}"), 404)
    assert_problem(client.get(f"/v1/pulses/{body['id']}/metrics"), 404)


def test_csv_upload_metrics_match_the_closed_form(client):
    a_g, T, dt = 20.0, 0.08, 1e-4
    t, a, v0 = square(a_g, T, dt)
    text = "time [s],acceleration [g]\n" + "\n".join(f"{float(x)!r},{float(y)!r}" for x, y in zip(t, a, strict=True))
    resp = client.post(
        "/v1/pulses",
        content=text,
        headers={"content-type": "text/csv"},
        params={"name": "sq", "unit": "g", "impact_speed": v0},
    )
    assert resp.status_code == 201, resp.text
    pid = resp.json()["id"]
    m = client.get(
        f"/v1/pulses/{pid}/metrics",
        params={"cfc": "none", "integration_cfc": "none", "clip_cfc": "none", "hic_cfc": "none"},
    ).json()
    assert m["impact_speed"] == v0 and m["settings"]["cfc"] is None
    c = m["channels"]["acceleration"]
    A = a_g * G0
    assert_close_to_scale(c["dynamic_crush"]["value"], A * T * (T + dt) / 2, rel=PULSE, what="crush")
    assert c["time_of_zero_velocity"]["value"] == pytest.approx(T + dt, rel=1e-6)
    assert_close_to_scale(c["peak_deceleration"]["value"], A, rel=PULSE, what="peak")
    assert_close_to_scale(c["equivalent_square_wave"]["value"], A * T / (T + dt), rel=PULSE, what="ESW")
    assert_close_to_scale(c["delta_v"]["value"], v0, rel=PULSE, what="delta-v")
    assert_close_to_scale(c["rebound_velocity"]["value"], 0.0, v0, PULSE, what="rebound, of the impact speed")
    assert_close_to_scale(c["clip3ms_cumulative"]["value"], A, rel=PULSE, what="cumulative clip")
    for name, metric in c.items():
        assert "cfc" in metric, name
    filtered = client.get(f"/v1/pulses/{pid}/metrics").json()["channels"]["acceleration"]
    assert filtered["peak_deceleration"]["cfc"] == 60 and filtered["hic15"]["cfc"] == 1000
    assert filtered["dynamic_crush"]["cfc"] == 180
    assert filtered["peak_deceleration"]["value"] < A * 1.2  # CFC 60 rounds the edges


def test_ev5_upload_reads_the_header_and_pins_the_solver_metrics(client, nhtsa):
    resp = upload_ev5(client, nhtsa)
    assert resp.status_code == 201, resp.text
    p = resp.json()
    assert p["source"] == "ev5"
    assert_close_to_scale(p["impact_speed"], V0, rel=SAME, what="impact speed")
    assert p["test_mass"] == 1719 and p["meta"]["test_number"] == "10146"
    ch = {c["name"]: c for c in p["channels"]}
    assert set(ch) == {"093", "094"}
    assert ch["093"]["description"].startswith("LEFT REAR SEAT CROSSMEMBER X")
    assert ch["093"]["unit"] == "G'S" and ch["093"]["n_samples"] == 3500
    assert ch["093"]["sample_interval"] == pytest.approx(1e-4, rel=1e-6)
    assert ch["093"]["first_time"] == pytest.approx(-0.05, abs=1e-9)
    m = client.get(f"/v1/pulses/{p['id']}/metrics", params={"mean": "true"}).json()
    assert set(m["channels"]) == {"093", "094", "mean"}
    # the service reports exactly what the solver computes from the same files
    raw = {c: np.loadtxt(nhtsa / f"v10146.{c}") for c in ("093", "094")}
    t = raw["093"][:, 0]
    series = {c: raw[c][:, 1] * G0 for c in raw} | {"mean": (raw["093"][:, 1] + raw["094"][:, 1]) / 2 * G0}
    for label, a in series.items():
        ref = severity(t, remove_bias(t, a)[0], impact_speed=V0).as_dict()["metrics"]
        for name, metric in ref.items():
            got = m["channels"][label][name]
            if metric["value"] is None:
                assert got["value"] is None
            else:
                assert_close_to_scale(got["value"], metric["value"], rel=SAME, what=f"{label} {name}")
    mean = m["channels"]["mean"]
    # independent physical truth for a 56 km/h rigid-barrier test (DEVELOPERS.md)
    assert 0.5 <= mean["dynamic_crush"]["value"] <= 0.8
    assert 30 <= mean["peak_deceleration"]["value"] / G0 <= 50
    assert_close_to_scale(mean["delta_v"]["value"], V0 + mean["rebound_velocity"]["value"], V0, PULSE, what="dv")


BAD_JSON = [
    ({"time": [0, 0.001, 0.0005], "acceleration": [0, 1, 2], "unit": "g", "impact_speed": 10}, "/time/2"),
    ({"time": [0, 0.001, 0.002], "acceleration": [0, 1], "unit": "g", "impact_speed": 10}, "/acceleration"),
    ({"time": [0, 0.001], "acceleration": [0, 1], "unit": "ft/s^2", "impact_speed": 10}, "/unit"),
    ({"time": [0, 0.001], "acceleration": [0, 1], "unit": "g"}, "/impact_speed"),
    ({"time": [0, 0.001], "acceleration": [0, 1], "unit": "g", "impact_speed": -1}, "/impact_speed"),
    ({"time": [0], "acceleration": [0], "unit": "g", "impact_speed": 1}, "/time"),
]


@pytest.mark.parametrize(("body", "pointer"), BAD_JSON)
def test_bad_json_uploads_name_the_field_and_store_nothing(client, body, pointer):
    assert_problem(client.post("/v1/pulses", json=body), 422, pointer)
    assert count(client) == 0


def test_nan_in_json_is_rejected(client):
    raw = '{"time": [0, 0.001], "acceleration": [0, NaN], "unit": "g", "impact_speed": 1}'
    assert_problem(
        client.post("/v1/pulses", content=raw, headers={"content-type": "application/json"}), 422, "/acceleration/1"
    )
    assert count(client) == 0


BAD_CSV = [
    ("0,1\n0.001,2,3\n", {"unit": "g", "impact_speed": 1}, "/line/2", 422),
    ("0,1\n0.001,abc\n", {"unit": "g", "impact_speed": 1}, "/line/2", 422),
    ("0,1\n0.001,nan\n", {"unit": "g", "impact_speed": 1}, "/body/1", 422),
    ("0,1\n0.002,2\n0.001,3\n", {"unit": "g", "impact_speed": 1}, "/body/2", 422),
    ("0,1\n0.001,2\n", {"unit": "furlongs", "impact_speed": 1}, "/unit", 422),
    ("0,1\n0.001,2\n", {"unit": "g"}, "/impact_speed", 422),
    ("", {"unit": "g", "impact_speed": 1}, "/body", 422),
]


@pytest.mark.parametrize(("text", "params", "pointer", "status"), BAD_CSV)
def test_bad_csv_uploads_name_the_defect(client, text, params, pointer, status):
    resp = client.post("/v1/pulses", content=text, headers={"content-type": "text/csv"}, params=params)
    assert_problem(resp, status, pointer)
    assert count(client) == 0


def test_bad_ev5_uploads_name_the_defect_and_store_nothing(client, nhtsa):
    header = (nhtsa / "v10146.EV5").read_bytes()
    good = (nhtsa / "v10146.093").read_bytes()

    def send(files):
        return client.post("/v1/pulses", files=files)

    assert_problem(send([("channels", ("v10146.093", good, "text/plain"))]), 422, "/header")
    assert_problem(
        send(
            [("header", ("x.EV5", b"just some text\n", "text/plain")), ("channels", ("v10146.093", good, "text/plain"))]
        ),
        422,
        "/header",
    )
    assert_problem(send([("header", ("v10146.EV5", header, "text/plain"))]), 422, "/channels")
    assert_problem(
        send([("header", ("v10146.EV5", header, "text/plain")), ("channels", ("v10146.999", good, "text/plain"))]),
        422,
        "/channels/0",
    )
    three = b"\n".join(line + b"\t1" for line in good.splitlines())
    assert_problem(
        send(
            [
                ("header", ("v10146.EV5", header, "text/plain")),
                ("channels", ("v10146.093", good, "text/plain")),
                ("channels", ("v10146.094", three, "text/plain")),
            ]
        ),
        422,
        "/channels/1/line/1",
    )
    shifted = b"\n".join(b"%.6f\t0.0" % (-0.04 + i * 1e-4) for i in range(3500))
    assert_problem(
        send([("header", ("v10146.EV5", header, "text/plain")), ("channels", ("v10146.093", shifted, "text/plain"))]),
        422,
        "/channels/0",
    )
    reversed_time = b"\n".join(reversed(good.splitlines()))
    assert_problem(
        send(
            [
                ("header", ("v10146.EV5", header, "text/plain")),
                ("channels", ("v10146.093", reversed_time, "text/plain")),
            ]
        ),
        422,
        "/channels/0/1",
    )
    assert count(client) == 0


def test_limits_too_many_samples_and_too_large_a_body(make_client, nhtsa):
    with make_client(max_pulse_samples=1000, max_body_bytes=400_000) as c:
        t = np.arange(1001) * 1e-4
        assert_problem(
            c.post(
                "/v1/pulses", json={"time": t.tolist(), "acceleration": [0.0] * 1001, "unit": "g", "impact_speed": 1}
            ),
            422,
            "/time",
        )
        resp = upload_ev5(c, nhtsa, curves=("093",))
        assert_problem(resp, 422, "/channels/0")  # 3500 samples > 1000
        t = np.arange(30_000) * 1e-4
        body = json.dumps({"time": t.tolist(), "acceleration": t.tolist(), "unit": "g", "impact_speed": 1})
        assert_problem(c.post("/v1/pulses", content=body, headers={"content-type": "application/json"}), 413)
        assert_problem(c.post("/v1/pulses", content=b"<x/>", headers={"content-type": "application/xml"}), 415)
        assert c.get("/v1/pulses").json()["pulses"] == []


def test_metrics_options_and_their_errors(client, nhtsa):
    pid = upload_ev5(client, nhtsa).json()["id"]
    url = f"/v1/pulses/{pid}/metrics"
    assert_problem(client.get(url, params={"channels": "093,777"}), 422, "/channels")
    assert_problem(client.get(url, params={"cfc": "55"}), 422, "/cfc")
    one = client.get(url, params={"channels": "094"}).json()
    assert set(one["channels"]) == {"094"}
    iso = client.get(url, params={"channels": "094", "constants": "iso6487"}).json()
    j211 = one["channels"]["094"]["peak_deceleration"]["value"]
    assert iso["channels"]["094"]["peak_deceleration"]["value"] != j211
    assert iso["channels"]["094"]["peak_deceleration"]["value"] == pytest.approx(j211, rel=0.02)
    assert one["settings"]["bias_removed"]["094"] != 0.0
    raw = client.get(url, params={"channels": "094", "bias": "false"}).json()
    assert raw["settings"]["bias_removed"] == {}


def test_pages_of_pulses(client):
    t, a, _ = square()
    ids = [
        client.post(
            "/v1/pulses",
            json={"name": f"p{i}", "time": t.tolist(), "acceleration": a.tolist(), "unit": "g", "impact_speed": 15.6},
        ).json()["id"]
        for i in range(3)
    ]
    seen, token = [], ""
    while True:
        page = client.get("/v1/pulses", params={"page_size": 2, "page_token": token}).json()
        seen += [p["id"] for p in page["pulses"]]
        token = page["next_page_token"]
        if not token:
            break
    assert seen == ids[::-1]


def test_simulation_severity_matches_the_exact_impact_metrics(client):
    preset = client.get("/v1/presets/barrier-four-mass").json()["scenario"]
    sim = post(client, preset, wait="true").json()
    assert sim["state"] == "succeeded"
    sev = client.get(f"/v1/simulations/{sim['id']}/severity")
    assert sev.status_code == 200, sev.text
    s = sev.json()
    assert s["source"] == {"simulation": sim["id"], "body": "chassis"}
    assert_close_to_scale(s["impact_speed"], 15.6, rel=SAME, what="impact speed")
    c = s["channels"]["chassis"]
    im, exact = sim["metrics"]["impact"], sim["metrics"]["chassis"]
    # one answer per quantity: unfiltered, the peaks are the run's exact metrics
    assert c["peak_deceleration"]["cfc"] is None and c["peak_deceleration"]["source"] == "exact"
    assert c["peak_deceleration"]["value"] == exact["max_acceleration"] == im["peak_deceleration"]
    assert c["peak_deceleration"]["times"] == {"t_peak": exact["t_max_acceleration"]}
    assert_close_to_scale(c["dynamic_crush"]["value"], im["dynamic_crush"], rel=SAME, what="crush, exact")
    assert c["dynamic_crush"]["source"] == "exact"
    assert c["dynamic_crush"]["times"]["t_peak"] == pytest.approx(im["time_of_dynamic_crush"], abs=1e-9)
    assert_close_to_scale(c["delta_v"]["value"], 15.6 + exact["max_velocity"], 15.6, SAME, what="delta-v, exact")
    # the time of zero velocity is found on the samples' interpolant, and says so
    assert c["time_of_zero_velocity"]["source"] == "samples"
    assert c["time_of_zero_velocity"]["value"] == pytest.approx(im["time_of_dynamic_crush"], abs=2e-4)
    filtered = client.get(f"/v1/simulations/{sim['id']}/severity", params={"cfc": "60"}).json()
    assert filtered["channels"]["chassis"]["peak_deceleration"]["cfc"] == 60
    bumper = client.get(f"/v1/simulations/{sim['id']}/severity", params={"body": "bumper_beam"}).json()
    assert set(bumper["channels"]) == {"bumper_beam"}
    assert_problem(client.get(f"/v1/simulations/{sim['id']}/severity", params={"body": "wheel"}), 422, "/body")
    paper = post(client, {"simulation": {"end_time": 0.5, "output_interval": 0.001}}, wait="true").json()
    assert_problem(client.get(f"/v1/simulations/{paper['id']}/severity", params={"hic_cfc": "1000"}), 422, "/hic_cfc")
