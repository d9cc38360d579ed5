# SPDX-License-Identifier: BSD-3-Clause
"""Severity metrics through the API: no 500 for an accepted upload, jumps, one filter switch, the ASI method, named
times, force-pulse runs without an impact speed."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from solver import G0, NEEDS_IMPACT_SPEED, SEVERITY_KEYS

from ..accuracy import PULSE, SAME, assert_close_to_scale
from .test_api import assert_problem, post


def upload(client, t, a, unit="m/s^2", impact_speed=10.0):
    body = {"time": list(map(float, t)), "acceleration": list(map(float, a)), "unit": unit}
    return client.post("/v1/pulses", json=body | {"impact_speed": impact_speed})


def metrics(client, pid, **params):
    return client.get(f"/v1/pulses/{pid}/metrics", params=params)


def test_a_coarse_pulse_gets_its_asi_or_the_reason_it_has_none(client):
    # 40 ms samples, too coarse for the ASI's 13 Hz filter: auto takes the 50 ms average, 2010 says why not
    t = np.arange(-1, 11) * 0.04
    pid = upload(client, t, np.where(t >= 0, -5 * G0, 0.0)).json()["id"]
    auto = metrics(client, pid, filters="none")
    assert auto.status_code == 200, auto.text
    asi = auto.json()["channels"]["acceleration"]["asi"]
    assert asi["extra"]["method"] == "en1317-1998" and "too coarse" in asi["extra"]["method_choice"]
    assert_close_to_scale(asi["value"], 5 / 12, rel=PULSE, what="ASI of a constant 5 g")
    assert asi["times"]["t_end"] - asi["times"]["t_start"] == pytest.approx(0.05)
    forced = metrics(client, pid, filters="none", asi_method="en1317-2010")
    assert forced.status_code == 200, forced.text
    asi = forced.json()["channels"]["acceleration"]["asi"]
    assert asi["value"] is None and "en1317-2010 cannot be applied" in asi["reason"]
    assert forced.json()["settings"]["asi_method"] == "en1317-2010"


def test_repeated_times_are_jumps(client):
    # an ideal square pulse of A for T, as docs/validation.md writes it: v0 = A T stops the car at T
    A, T = 150.0, 0.1
    t = [-0.01, 0.0, 0.0, T, T, 0.2]
    a = [0.0, 0.0, -A, -A, 0.0, 0.0]
    resp = upload(client, t, a, impact_speed=A * T)
    assert resp.status_code == 201, resp.text
    got = metrics(client, resp.json()["id"], filters="none").json()["channels"]["acceleration"]
    assert_close_to_scale(got["dynamic_crush"]["value"], A * T * T / 2, rel=PULSE, what="crush of the square")
    assert_close_to_scale(got["equivalent_square_wave"]["value"], A, rel=PULSE, what="ESW of a square wave")
    assert_close_to_scale(got["peak_deceleration"]["value"], A, rel=PULSE, what="peak")
    csv = "time,acceleration\n" + "\n".join(f"{x},{y}" for x, y in zip(t, a, strict=True))
    resp = client.post(
        "/v1/pulses", content=csv, headers={"content-type": "text/csv"}, params={"unit": "m/s^2", "impact_speed": 15}
    )
    assert resp.status_code == 201, resp.text
    # a jump takes two samples; a third at the same time, or time going back, is refused with its sample
    assert_problem(upload(client, [0.0, 0.01, 0.01, 0.01], [0, 1, 2, 3]), 422, "/time/3")
    assert_problem(upload(client, [0.0, 0.01, 0.005], [0, 1, 2]), 422, "/time/2")
    # filtering needs a uniform grid, and a jump is not one: the answer names the switch that helps
    resp = metrics(client, metrics_pid := upload(client, t, a).json()["id"])
    assert_problem(resp, 422, "/cfc")
    assert "filters=none" in resp.json()["detail"]
    assert metrics(client, metrics_pid, filters="none").status_code == 200


def test_one_switch_turns_every_filter_off_and_an_explicit_class_overrides_it(client):
    t = np.arange(-100, 1500) * 1e-4
    rng = np.random.default_rng(3)
    a = np.where((t >= 0) & (t <= 0.1), -300 * np.sin(math.pi * np.clip(t, 0, 0.1) / 0.1), 0.0)
    pid = upload(client, t, a + rng.normal(0, 20, t.size)).json()["id"]
    standard = metrics(client, pid).json()
    assert standard["settings"] | {"bias_removed": None} == {
        "cfc": 60,
        "integration_cfc": 180,
        "clip_cfc": 180,
        "hic_cfc": 1000,
        "asi_cfc": 180,
        "filters": "standard",
        "asi_method": "auto",
        "constants": "j211",
        "bias_removed": None,
    }
    raw = metrics(client, pid, filters="none").json()
    assert {m["cfc"] for m in raw["channels"]["acceleration"].values()} == {None}
    mixed = metrics(client, pid, filters="none", cfc="60").json()["channels"]["acceleration"]
    assert mixed["peak_deceleration"]["cfc"] == 60 and mixed["hic15"]["cfc"] is None
    # noise makes the unfiltered peak higher than the CFC 60 one
    assert raw["channels"]["acceleration"]["peak_deceleration"]["value"] > mixed["peak_deceleration"]["value"]
    assert_problem(metrics(client, pid, filters="off"), 422, "/filters")
    for name, m in standard["channels"]["acceleration"].items():
        assert set(m["times"]) <= {"t_peak", "t_start", "t_end", "t1", "t2"}, name
    m = standard["channels"]["acceleration"]
    assert set(m["olc"]["times"]) == {"t1", "t2"} and m["olc"]["times"]["t1"] < m["olc"]["times"]["t2"]
    assert set(m["hic15"]["times"]) == {"t_start", "t_end"} and set(m["clip3ms_continuous"]["times"]) == {
        "t_start",
        "t_end",
    }
    assert set(m["delta_v"]["times"]) == {"t_peak"} and set(m["delta_v_end"]["times"]) == {"t_end"}
    assert m["asi"]["extra"]["method"] == "en1317-2010"
    assert metrics(client, pid, asi_method="en1317-1998").json()["channels"]["acceleration"]["asi"]["extra"] == {
        "method": "en1317-1998",
        "method_choice": "requested",
        "limit": 12 * G0,
        "filter": "EN1317 50 ms moving average",
        "class": m["asi"]["extra"]["class"],
    }


def test_a_force_pulse_run_has_no_impact_speed(client):
    paper = post(client, {"simulation": {"end_time": 0.5, "output_interval": 0.001}}, wait="true").json()
    sev = client.get(f"/v1/simulations/{paper['id']}/severity")
    assert sev.status_code == 200, sev.text
    s = sev.json()
    assert s["impact_speed"] is None
    c = s["channels"]["chassis"]
    assert set(c) == set(SEVERITY_KEYS) - NEEDS_IMPACT_SPEED
    # one answer per quantity: the exact peak between samples, not the largest sample
    exact = paper["metrics"]["chassis"]
    assert c["peak_deceleration"]["value"] == exact["max_acceleration"]
    assert c["peak_deceleration"]["source"] == "exact"
    assert_close_to_scale(c["delta_v"]["value"], exact["max_velocity"], rel=SAME, what="delta-v, exact")
    assert_problem(client.get(f"/v1/simulations/{paper['id']}/severity", params={"body": "chasis"}), 422, "/body")
    assert (
        "did you mean 'chassis'"
        in client.get(f"/v1/simulations/{paper['id']}/severity", params={"body": "chasis"}).json()["detail"]
    )


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    dt=st.sampled_from([1e-5, 1e-4, 1e-3, 0.01, 0.039, 0.04, 0.1]),
    before=st.integers(0, 5),
    after=st.integers(1, 60),
    level=st.floats(-500, 500, allow_nan=False),
    jumps=st.booleans(),
    ragged=st.booleans(),
    params=st.sampled_from(
        [{}, {"filters": "none"}, {"filters": "none", "asi_method": "en1317-2010"}, {"asi_method": "en1317-1998"}]
    ),
)
@example(dt=1e-3, before=1, after=20, level=1e-300, jumps=False, ragged=False, params={})
def test_no_accepted_upload_answers_500(client, dt, before, after, level, jumps, ragged, params):
    t = np.arange(-before, after + 1) * dt
    if ragged:
        t = t + np.linspace(0, 0.3 * dt, t.size) ** 2 / dt
    a = np.where(t >= 0, level, 0.0)
    if jumps and t.size > 3:
        k = t.size // 2
        t, a = np.insert(t, k, t[k]), np.insert(a, k, -level)
    resp = upload(client, t, a, impact_speed=abs(level) * 0.01)
    assert resp.status_code in (201, 422), resp.text
    if resp.status_code == 201:
        got = metrics(client, resp.json()["id"], **params)
        assert got.status_code in (200, 422), got.text
        if got.status_code == 200:
            for m in got.json()["channels"]["acceleration"].values():
                assert m["value"] is None or math.isfinite(m["value"])
                assert m["value"] is not None or m["reason"] is not None or m["times"] == {}
