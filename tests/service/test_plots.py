# SPDX-License-Identifier: BSD-3-Clause
"""Plots by content: PNG size and non-blank pixels, SVG axis labels read back as text, units on every axis."""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET

from matplotlib.image import imread

from service.presets.catalog import PRESETS

from .test_api import assert_problem
from .test_calibration_api import request as calibration_request
from .test_calibration_api import wait_calibration
from .test_pulses_api import nhtsa, upload_ev5  # noqa: F401  (fixture)
from .test_studies_api import wait_study


def run(client, body=None):
    sim = client.post("/v1/simulations", params={"wait": "true"}, json=body or {}).json()
    assert sim["state"] == "succeeded", sim
    return sim["id"]


def barrier(client):
    return run(client, PRESETS["barrier-four-mass"].scenario.model_dump(mode="json"))


def png_ok(resp, min_width=400):
    assert resp.status_code == 200, resp.text
    assert resp.headers["content-type"] == "image/png"
    assert resp.content[:8] == b"\x89PNG\r\n\x1a\n" and len(resp.content) > 10_000
    img = imread(io.BytesIO(resp.content))
    assert img.shape[1] >= min_width and img.shape[0] >= 200
    rgb = img[..., :3].reshape(-1, 3)
    # not blank: many pixels are neither white nor one flat colour
    assert (rgb.std(axis=0) > 0.05).all() and (rgb.min(axis=1) < 0.5).mean() > 0.005
    return img


def svg_texts(resp) -> list[str]:
    assert resp.status_code == 200, resp.text
    assert resp.headers["content-type"].startswith("image/svg+xml")
    root = ET.fromstring(resp.content)
    return ["".join(t.itertext()).strip() for t in root.iter("{http://www.w3.org/2000/svg}text")]


def test_the_papers_three_chassis_figures(client):
    sid = run(client)
    png_ok(client.get(f"/v1/simulations/{sid}/plot", params={"view": "kinematics", "body": "chassis"}))
    texts = svg_texts(client.get(f"/v1/simulations/{sid}/plot", params={"body": "chassis", "format": "svg"}))
    for axis in ("displacement [m]", "velocity [m/s]", "acceleration [m/s^2]", "time [s]"):
        assert axis in texts, texts
    eng = svg_texts(
        client.get(f"/v1/simulations/{sid}/plot", params={"body": "chassis", "format": "svg", "units": "engineering"})
    )
    for axis in ("displacement [mm]", "velocity [km/h]", "acceleration [g]", "time [ms]"):
        assert axis in eng, eng


def test_element_loops_state_bands_and_energy_of_a_crush_run(client):
    sid = barrier(client)
    png_ok(client.get(f"/v1/simulations/{sid}/plot", params={"view": "elements"}))
    texts = svg_texts(client.get(f"/v1/simulations/{sid}/plot", params={"view": "elements", "format": "svg"}))
    assert {"force [N]", "deformation [m]", "time [s]", "beam_box_left"} <= set(texts)
    texts = svg_texts(client.get(f"/v1/simulations/{sid}/plot", params={"view": "energy", "format": "svg"}))
    assert {"energy [J]", "balance residual [J]", "kinetic", "dissipated"} <= set(texts)
    png_ok(client.get(f"/v1/simulations/{sid}/plot", params={"view": "energy", "start": 0.0, "end": 0.05}))


def test_unknown_names_in_plots_list_the_choices_and_the_closest(client):
    sid = run(client)
    body = assert_problem(client.get(f"/v1/simulations/{sid}/plot", params={"body": "chasis"}), 422, "/body")
    err = body["errors"][0]
    assert (
        err["closest"] == "chassis" and "bumper_beam" in err["choices"] and "did you mean 'chassis'" in body["detail"]
    )
    body = assert_problem(
        client.get(f"/v1/simulations/{sid}/plot", params={"view": "channels", "channels": "chassis.acceleraton"}),
        422,
        "/channels",
    )
    assert body["errors"][0]["closest"] == "chassis.acceleration"
    assert_problem(client.get(f"/v1/simulations/{sid}/plot", params={"view": "side"}), 422)
    empty = {"view": "energy", "start": 3.0, "end": 4.0}
    assert_problem(client.get(f"/v1/simulations/{sid}/plot", params=empty), 422, "/start")
    assert_problem(client.get("/compare", params={"simulations": ","}), 422, "/simulations")
    assert_problem(client.get("/v1/simulations/nope/plot"), 404)


def test_compare_overlays_runs_and_a_measured_pulse(client, nhtsa):  # noqa: F811
    a, b = run(client), run(client, {"impact": {"peak_force": 50000}})
    texts = svg_texts(
        client.get(
            "/v1/compare/plot", params={"simulations": f"{a},{b}", "channels": "chassis.displacement", "format": "svg"}
        )
    )
    assert "chassis.displacement [m]" in texts and sum("unnamed" in t for t in texts) == 2
    crash = barrier(client)
    pid = upload_ev5(client, nhtsa).json()["id"]
    resp = client.get(
        "/v1/compare/plot",
        params={"simulations": crash, "channels": "chassis.acceleration", "pulse": pid, "units": "engineering"},
    )
    png_ok(resp)
    body = assert_problem(client.get("/v1/compare/plot", params={"simulations": f"{a},{b}", "channels": "x.y"}), 422)
    assert "chassis.displacement" in body["errors"][0]["choices"]


def test_pulse_plot_marks_the_severity_windows(client, nhtsa):  # noqa: F811
    pid = upload_ev5(client, nhtsa).json()["id"]
    png_ok(client.get(f"/v1/pulses/{pid}/plot"))
    texts = svg_texts(client.get(f"/v1/pulses/{pid}/plot", params={"format": "svg", "units": "engineering"}))
    assert {
        "acceleration (forward) [g]",
        "time [ms]",
        "3 ms clip",
        "HIC15 window",
        "OLC t1",
        "peak deceleration",
    } <= set(texts), texts
    assert_problem(client.get(f"/v1/pulses/{pid}/plot", params={"channels": "095"}), 422)


def test_calibration_plot_shows_measured_against_fitted(client, nhtsa):  # noqa: F811
    pid = upload_ev5(client, nhtsa).json()["id"]
    cal = client.post("/v1/calibrations", json=calibration_request(pid)).json()
    done = wait_calibration(client, cal["id"])
    assert done["state"] == "succeeded", done
    png_ok(client.get(f"/v1/calibrations/{cal['id']}/plot"))
    texts = svg_texts(client.get(f"/v1/calibrations/{cal['id']}/plot", params={"format": "svg"}))
    assert {"crush [m]", "time [s]", "measured", "fitted model", "fitted window"} <= set(texts)


def test_study_charts(client):
    body = {
        "kind": "sensitivity",
        "preset": "paper-2026",
        "n": 64,
        "seed": 1,
        "metrics": ["chassis.max_displacement", "chassis.max_acceleration"],
        "parameters": [
            {"path": "impact.peak_force", "lower": 36000, "upper": 108000},
            {"path": "vehicle.chassis.damping", "lower": 2500, "upper": 7500},
        ],
    }
    done = wait_study(client, client.post("/v1/studies", json=body).json()["id"])
    assert done["state"] == "succeeded", done
    sid = done["id"]
    texts = svg_texts(
        client.get(f"/v1/studies/{sid}/plot", params={"kind": "scatter", "x": "impact.peak_force", "format": "svg"})
    )
    assert {"impact.peak_force [N]", "chassis.max_displacement [m]"} <= set(texts)
    texts = svg_texts(
        client.get(
            f"/v1/studies/{sid}/plot",
            params={"kind": "histogram", "y": "chassis.max_acceleration", "units": "engineering", "format": "svg"},
        )
    )
    assert "chassis.max_acceleration [g]" in texts
    for kind in ("tornado", "sobol"):
        png_ok(client.get(f"/v1/studies/{sid}/plot", params={"kind": kind}))
    body = assert_problem(client.get(f"/v1/studies/{sid}/plot", params={"kind": "convergence"}), 422, "/kind")
    assert "optimize" in body["detail"]
    body = assert_problem(client.get(f"/v1/studies/{sid}/plot", params={"y": "chassis.max_displacment"}), 422, "/y")
    assert body["errors"][0]["closest"] == "chassis.max_displacement"


def test_a_reused_figure_draws_what_a_new_one_would():
    from service.views import plots
    from solver import barrier_four_mass, paper_model, simulate

    a, b = simulate(paper_model()), simulate(barrier_four_mass(), 0.1, 1e-4)
    first = plots.render(plots.kinematics(a.t, a.channels, ["chassis"], "si", "a"), "png")
    plots.render(plots.kinematics(b.t, b.channels, list(b.body_names), "engineering", "b"), "png")
    again = plots.render(plots.kinematics(a.t, a.channels, ["chassis"], "si", "a"), "png")
    assert again == first
    plots._REUSED.__dict__.clear()
    fresh = plots.render(plots.kinematics(a.t, a.channels, ["chassis"], "si", "a"), "png")
    assert fresh == first


def test_an_optimisation_draws_its_convergence(client):
    body = {
        "kind": "optimize",
        "preset": "paper-2026",
        "seed": 3,
        "max_iterations": 5,
        "parameters": [{"path": "impact.peak_force", "lower": 10000, "upper": 100000}],
        "objective": {"metric": "chassis.max_acceleration", "absolute": True},
    }
    done = wait_study(client, client.post("/v1/studies", json=body).json()["id"])
    assert done["state"] == "succeeded", done
    texts = svg_texts(client.get(f"/v1/studies/{done['id']}/plot", params={"kind": "convergence", "format": "svg"}))
    assert "evaluations [count]" in texts
    assert_problem(client.get(f"/v1/studies/{done['id']}/plot", params={"kind": "tornado"}), 422, "/kind")
