# SPDX-License-Identifier: BSD-3-Clause
"""Offline docs, the landing page, plots, unit systems and windowed, decimated histories."""

from __future__ import annotations

import re

import numpy as np
import pytest

from service.presets.catalog import PRESETS
from service.views.decimate import minmax_indices, window
from service.views.units import STANDARD_GRAVITY, channel_unit, metric_unit

from ..accuracy import SAME, assert_close_to_scale


def close(got, want):
    """One number by two code paths: a unit conversion is one multiplication."""
    assert_close_to_scale(got, want, rel=SAME, what="unit conversion")
    return True


ASSET = re.compile(r"""(?:src|href)\s*=\s*["']([^"']+)["']""")


def local_only(html: str) -> list[str]:
    """Every src/href of a page; each must be a path on this server."""
    urls = ASSET.findall(html)
    off = [u for u in urls if re.match(r"^(https?:)?//", u)]
    assert not off, off
    return urls


@pytest.mark.parametrize("path", ["/docs", "/redoc"])
def test_docs_pages_load_every_asset_from_the_service(client, path):
    resp = client.get(path)
    assert resp.status_code == 200 and resp.headers["content-type"].startswith("text/html")
    urls = local_only(resp.text)
    assert any(u.endswith(".js") for u in urls)
    for u in urls:
        asset = client.get(u)
        assert asset.status_code == 200 and len(asset.content) > 1000, u
    assert "fonts.googleapis" not in resp.text and "cdn.jsdelivr" not in resp.text


def test_landing_page_links_docs_presets_and_recent_runs(client):
    sim = client.post("/v1/simulations", params={"wait": "true"}, json={"name": "landing run"}).json()
    resp = client.get("/")
    assert resp.status_code == 200
    local_only(resp.text)
    for needle in ('href="/docs"', 'href="/redoc"', "paper-2026", "barrier-four-mass", f"/simulations/{sim['id']}"):
        assert needle in resp.text


def test_min_max_decimation_keeps_every_peak_and_both_ends():
    t = np.linspace(0.0, 1.0, 100_001)
    y = np.sin(40 * t) + 0.3 * np.sin(900 * t)
    y[31_337] = 5.0  # a one-sample spike
    z = -np.cos(7 * t)
    keep = minmax_indices([y, z], 500)
    assert keep[0] == 0 and keep[-1] == t.size - 1 and keep.size <= 502
    assert np.all(np.diff(keep) > 0)
    for ch in (y, z):
        assert ch[keep].max() == ch.max() and ch[keep].min() == ch.min()
    assert 31_337 in keep
    s = window(t, 0.25, 0.5)
    assert t[s][0] >= 0.25 and t[s][-1] <= 0.5 and t[s.start - 1] < 0.25 and t[s.stop] > 0.5
    assert minmax_indices([y], 10**6).size == t.size


def test_units_of_channels_and_metrics():
    assert channel_unit("chassis.acceleration") == "m/s^2" and channel_unit("energy.elastic.beam_box_left") == "J"
    assert channel_unit("front.state") == ""
    assert metric_unit("t_max_displacement") == "s" and metric_unit("coefficient_of_restitution") == ""
    assert metric_unit("impact_speed") == "m/s" and metric_unit("permanent_set") == "m"


def test_reads_in_engineering_units_windowed_and_decimated(client):
    sim = client.post("/v1/simulations", params={"wait": "true"}, json={}).json()
    url = f"/v1/simulations/{sim['id']}"
    si = sim["metrics"]["chassis"]
    eng = client.get(url, params={"units": "engineering"}).json()["metrics"]
    assert close(eng["chassis"]["max_displacement"], si["max_displacement"] * 1e3)
    assert close(eng["chassis"]["max_acceleration"], si["max_acceleration"] / STANDARD_GRAVITY)
    assert close(eng["chassis"]["t_max_displacement"], si["t_max_displacement"] * 1e3)
    assert close(eng["chassis"]["max_velocity"], si["max_velocity"] * 3.6)
    assert eng["units"]["chassis"]["max_velocity"] == "km/h" and eng["units"]["energy"]["initial"] == "kJ"
    assert eng["units"]["elements"]["beam_box_left"]["max_force"] == "kN"
    assert "units" not in client.get(url).json()["metrics"]
    full = client.get(f"{url}/timeseries", params={"channels": "chassis.acceleration"}).json()
    part = client.get(
        f"{url}/timeseries",
        params={"channels": "chassis.acceleration", "start": 0.1, "end": 0.5, "max_points": 50, "units": "engineering"},
    ).json()
    assert part["units"] == {"time": "ms", "chassis.acceleration": "g"}
    assert 100.0 <= part["time"][0] and part["time"][-1] <= 500.0 and len(part["time"]) <= 52
    a = np.array(full["channels"]["chassis.acceleration"])
    t = np.array(full["time"])
    inside = a[(t >= 0.1) & (t <= 0.5)]
    got = np.array(part["channels"]["chassis.acceleration"]) * STANDARD_GRAVITY
    assert close(got.max(), inside.max()) and close(got.min(), inside.min())
    csv = client.get(
        f"{url}/timeseries", params={"format": "csv", "units": "engineering", "channels": "chassis.velocity"}
    )
    assert csv.headers["content-type"].startswith("text/csv")
    assert csv.text.splitlines()[0] == "time [ms],chassis.velocity [km/h]" and len(csv.text.splitlines()) == 2002


def test_a_simulation_starts_from_a_preset_with_overrides(client):
    resp = client.post(
        "/v1/simulations",
        params={"wait": "true"},
        json={"preset": "barrier-four-mass", "overrides": {"impact.speed": 12.0}, "name": "slower"},
    )
    assert resp.status_code == 201, resp.text
    sim = resp.json()
    assert sim["name"] == "slower" and sim["scenario"]["impact"]["speed"] == 12.0
    assert sim["metrics"]["impact"]["impact_speed"] == 12.0
    same = PRESETS["barrier-four-mass"].scenario.model_dump(mode="json")
    same["impact"]["speed"] = 12.0
    same["name"] = "slower"
    assert sim["scenario"] == same
    plain = client.post("/v1/simulations", params={"wait": "true"}, json={"preset": "paper-2026"}).json()
    assert plain["name"] == "paper-2026" and plain["scenario"] == PRESETS["paper-2026"].scenario.model_dump(mode="json")
    indexed = client.post(
        "/v1/simulations",
        params={"wait": "true"},
        json={"preset": "camry-2018-sdof", "overrides": {"model.elements.0.stiffness": 8e5}},
    ).json()
    assert indexed["scenario"]["model"]["elements"][0]["stiffness"] == 8e5


@pytest.mark.parametrize(
    ("body", "pointer", "closest"),
    [
        ({"preset": "barrier-4-mass"}, "/preset", "barrier-four-mass"),
        (
            {"preset": "paper-2026", "overrides": {"impact.peak_forse": 1.0}},
            "/overrides/impact.peak_forse",
            "impact.peak_force",
        ),
        (
            {"preset": "paper-2026", "overrides": {"vehicle.chassis.mass": -1.0}},
            "/overrides/vehicle.chassis.mass",
            None,
        ),
        ({"preset": "paper-2026", "vehicle": {}}, "/vehicle", None),
        ({"overrides": {"impact.duration": 0.1}}, "/overrides", None),
    ],
)
def test_preset_mistakes_answer_422_and_store_nothing(client, body, pointer, closest):
    resp = client.post("/v1/simulations", json=body)
    assert resp.status_code == 422 and resp.headers["content-type"].startswith("application/problem+json"), resp.text
    err = resp.json()["errors"][0]
    assert err["pointer"] == pointer, err
    if closest:
        assert err["closest"] == closest and closest in err["choices"]
    assert client.get("/v1/simulations").json()["simulations"] == []


def test_report_pages_render_without_javascript_and_link_their_data(client):
    a = client.post("/v1/simulations", params={"wait": "true"}, json={"name": "page run"}).json()
    b = client.post("/v1/simulations", params={"wait": "true"}, json={"preset": "barrier-four-mass"}).json()
    page = client.get(f"/simulations/{b['id']}", params={"units": "engineering"})
    assert page.status_code == 200
    urls = local_only(page.text)
    assert sum("/plot?" in u for u in urls) == 4 and f"/v1/simulations/{b['id']}/timeseries?format=csv" in page.text
    assert "dynamic_crush" in page.text and "Events (" in page.text and "<td>mm</td>" in page.text
    assert "impact.speed" in page.text and "m/s" in page.text
    both = client.get("/compare", params={"simulations": f"{a['id']},{b['id']}"})
    assert both.status_code == 200 and "page run" in both.text and "barrier-four-mass" in both.text
    local_only(both.text)
    assert client.get("/simulations/nope").status_code == 404
    assert client.get("/studies/nope").headers["content-type"].startswith("application/problem+json")


def test_severity_reports_in_engineering_units(client):
    from .test_pulses_api import DATA, upload_ev5

    pid = upload_ev5(client, DATA).json()["id"]
    si = client.get(f"/v1/pulses/{pid}/metrics").json()["channels"]["093"]
    eng = client.get(f"/v1/pulses/{pid}/metrics", params={"units": "engineering"}).json()
    m = eng["channels"]["093"]
    assert (
        m["peak_deceleration"]["unit"] == "g" and m["dynamic_crush"]["unit"] == "mm" and m["delta_v"]["unit"] == "km/h"
    )
    assert close(m["peak_deceleration"]["value"], si["peak_deceleration"]["value"] / STANDARD_GRAVITY)
    assert close(m["dynamic_crush"]["times"]["t_peak"], si["dynamic_crush"]["times"]["t_peak"] * 1e3)
    assert close(m["hic15"]["extra"]["window"], 15.0) and m["hic15"]["value"] == si["hic15"]["value"]
    csv = client.get(f"/v1/pulses/{pid}/data", params={"format": "csv", "channels": "093", "units": "engineering"})
    assert csv.text.splitlines()[0] == "time [ms],093 [g]"
    sim = client.post("/v1/simulations", params={"wait": "true"}, json={"preset": "barrier-four-mass"}).json()
    sev = client.get(f"/v1/simulations/{sim['id']}/severity", params={"units": "engineering"}).json()
    assert sev["channels"]["chassis"]["dynamic_crush"]["unit"] == "mm" and sev["units"] == {"time": "ms"}


def test_study_csv_headers_carry_units(client):
    from .test_studies_api import wait_study

    body = {
        "kind": "grid",
        "preset": "barrier-four-mass",
        "metrics": ["impact.dynamic_crush", "chassis.min_acceleration", "energy.max_abs_residual"],
        "parameters": [{"path": "impact.speed", "values": [12.0, 15.6]}],
    }
    done = wait_study(client, client.post("/v1/studies", json=body).json()["id"])
    header = client.get(f"/v1/studies/{done['id']}/rows.csv").text.splitlines()[0]
    assert header == (
        "index,ok,impact.speed [m/s],impact.dynamic_crush [m],chassis.min_acceleration [m/s^2],"
        "energy.max_abs_residual [J]"
    )
