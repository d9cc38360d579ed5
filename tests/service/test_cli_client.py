# SPDX-License-Identifier: BSD-3-Clause
"""The ``crashlpm`` command line (in-process and against a server) and the Python client against a live uvicorn."""

from __future__ import annotations

import asyncio
import json

import numpy as np
import pytest
from matplotlib.image import imread
from typer.testing import CliRunner

from service.cli.main import app
from service.client import ApiError, AsyncClient, Client

from ..accuracy import SAME, assert_close_to_scale
from ..conftest import LiveServer
from .test_pulses_api import DATA

runner = CliRunner()


def cli(*args: str):
    result = runner.invoke(app, list(args))
    return result


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    from service.kit.migrations import upgrade

    url = "sqlite:///" + str(tmp_path_factory.mktemp("client") / "client.db")
    upgrade(url)
    srv = LiveServer(url, CRASHLPM_WORKERS="2").start()
    try:
        yield srv.url
    finally:
        srv.stop()


def test_run_a_preset_in_process_with_a_plot_and_a_csv(tmp_path):
    png, csv = tmp_path / "out.png", tmp_path / "out.csv"
    result = cli(
        "run",
        "--preset",
        "paper-2026",
        "--set",
        "impact.peak_force=50000",
        "--plot",
        str(png),
        "--csv",
        str(csv),
        "--json",
    )
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    assert out["name"] == "paper-2026" and out["metrics"]["chassis"]["max_displacement"] > 0
    img = imread(str(png))
    assert img.shape[0] > 500 and img[..., :3].std() > 0.05
    lines = csv.read_text().splitlines()
    assert lines[0].startswith("time [s],bumper_beam.displacement [m]") and len(lines) == 2002
    # the same numbers as the service's (same scenario map and solver)
    from service.simulations.build import build_run
    from service.simulations.metrics import metrics_of
    from service.simulations.schemas import Scenario
    from solver import simulate

    run = build_run(Scenario.model_validate({"impact": {"peak_force": 50000}}))
    want = metrics_of(simulate(run.model, run.end_time, run.output_interval))["chassis"]["max_displacement"]
    assert_close_to_scale(out["metrics"]["chassis"]["max_displacement"], want, rel=SAME)


def test_run_mistakes_name_the_closest_choice(tmp_path):
    result = cli("run", "--preset", "paper-2062")
    assert result.exit_code == 2 and "paper-2026" in result.output
    result = cli("run", "--preset", "paper-2026", "--set", "impact.peak_forc=1")
    assert result.exit_code == 2 and "impact.peak_force" in result.output
    assert cli("run", "--preset", "paper-2026", "--set", "impact.peak_force").exit_code == 2
    assert cli("run").exit_code == 2
    scenario = tmp_path / "s.json"
    scenario.write_text(json.dumps({"vehicle": {"bumper_beam": {"mass": 2000, "stiffness": 5e4, "damping": 300}}}))
    result = cli("run", str(scenario))
    assert result.exit_code == 0 and "grams" in result.output


def test_the_client_round_trips_against_a_live_server(live, tmp_path):
    with Client(live) as c:
        sim = c.simulate(preset="barrier-four-mass", overrides={"impact.speed": 12.0}, name="client run")
        assert sim.state == "succeeded" and sim.scenario.impact.speed == 12.0
        t, ch = c.timeseries(sim.id, channels=["chassis.displacement", "chassis.velocity"])
        assert (
            isinstance(t, np.ndarray) and t.size == ch["chassis.velocity"].size and ch["chassis.velocity"][0] == -12.0
        )
        eng = c.simulation(sim.id, units="engineering")
        assert_close_to_scale(
            eng.metrics["impact"]["dynamic_crush"], sim.metrics["impact"]["dynamic_crush"] * 1e3, rel=SAME
        )
        png = c.plot(sim.id, tmp_path / "p.png", view="elements")
        assert png[:4] == b"\x89PNG" and (tmp_path / "p.png").stat().st_size == len(png)
        path = c.csv(sim.id, tmp_path / "r.csv", channels=["chassis.acceleration"], units="engineering")
        assert path.read_text().splitlines()[0] == "time [ms],chassis.acceleration [g]"
        with pytest.raises(ApiError) as info:
            c.simulate(preset="nope")
        assert info.value.status == 422 and info.value.problem["errors"][0]["pointer"] == "/preset"
        seen = []
        c.wait(sim.id, progress=seen.append)
        assert seen and seen[-1]["state"] == "succeeded"

    async def both():
        async with AsyncClient(live) as ac:
            sims = await asyncio.gather(*(ac.simulate({"impact": {"peak_force": f}}) for f in (40e3, 60e3)))
            series = await ac.timeseries(sims[0].id, channels=["chassis.displacement"], max_points=100)
            return sims, series

    sims, (t, ch) = asyncio.run(both())
    assert [s.state for s in sims] == ["succeeded", "succeeded"] and len(t) <= 102


def test_cli_against_a_server_run_pulse_metrics_and_a_study(live, tmp_path):
    png = tmp_path / "o.svg"
    result = cli("run", "--preset", "paper-2026", "--plot", str(png), "--url", live, "--units", "engineering")
    assert result.exit_code == 0, result.output
    assert "displacement [mm]" in png.read_text() and "mm" in result.output
    result = cli(
        "pulse", "metrics", str(DATA / "v10146.EV5"), str(DATA / "v10146.093"), str(DATA / "v10146.094"), "--url", live
    )
    assert result.exit_code == 0, result.output
    assert "dynamic_crush" in result.output and "hic15" in result.output
    spec = tmp_path / "study.json"
    spec.write_text(
        json.dumps(
            {
                "name": "cli grid",
                "kind": "grid",
                "preset": "paper-2026",
                "metrics": ["chassis.max_displacement"],
                "parameters": [{"path": "impact.peak_force", "values": [40000, 60000, 80000]}],
            }
        )
    )
    result = cli("study", str(spec), "--url", live)
    assert result.exit_code == 0, result.output
    assert "succeeded" in result.output and "chassis.max_displacement" in result.output


def test_pulse_metrics_in_process():
    files = [str(DATA / f) for f in ("v10146.EV5", "v10146.093", "v10146.094")]
    result = cli("pulse", "metrics", *files, "--mean", "--units", "engineering")
    assert result.exit_code == 0, result.output
    assert "mean" in result.output and "dynamic_crush" in result.output and " g " in result.output
    assert cli("pulse", "metrics", files[0], files[0]).exit_code == 2  # a header is no channel file


def test_a_study_in_process(tmp_path, monkeypatch):
    monkeypatch.delenv("CRASHLPM_DATABASE_URL", raising=False)
    spec = tmp_path / "grid.json"
    spec.write_text(
        json.dumps(
            {
                "name": "local grid",
                "kind": "grid",
                "preset": "paper-2026",
                "metrics": ["chassis.max_displacement"],
                "parameters": [{"path": "impact.peak_force", "values": [40000, 80000]}],
            }
        )
    )
    result = cli("study", str(spec))
    assert result.exit_code == 0, result.output
    assert "local grid" in result.output and "succeeded" in result.output
