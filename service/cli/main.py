# SPDX-License-Identifier: BSD-3-Clause
"""``crashlpm``: run a scenario or a preset in-process (no server), pulse metrics, studies, serve; ``--url`` runs
the same commands against a server through :mod:`service.client`."""

from __future__ import annotations

import json
import os
import tempfile
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from ..client import ApiError, Client

app = typer.Typer(help="Exact lumped-parameter crash simulations: runs, pulse metrics, studies, the server.")
pulse_app = typer.Typer(help="Measured crash pulses.")
app.add_typer(pulse_app, name="pulse")
console = Console()
err = Console(stderr=True)

UrlOpt = Annotated[
    str | None, typer.Option("--url", envvar="CRASHLPM_URL", help="A server to run against (default: in-process)")
]
UnitsOpt = Annotated[str, typer.Option("--units", help="si or engineering (mm, ms, g, km/h, kN)")]


def parse_sets(items: list[str]) -> dict[str, float]:
    """``path=value`` pairs as overrides."""
    out = {}
    for item in items:
        path, sep, value = item.partition("=")
        if not sep:
            raise typer.BadParameter(f"{item!r}: expected path=value", param_hint="--set")
        try:
            out[path.strip()] = float(value)
        except ValueError:
            raise typer.BadParameter(f"{item!r}: {value!r} is not a number", param_hint="--set") from None
    return out


def request_body(scenario: Path | None, preset: str | None, sets: list[str]) -> dict[str, Any]:
    """The POST /v1/simulations body the options describe (a scenario file, or a preset with overrides)."""
    if (scenario is None) == (preset is None):
        raise typer.BadParameter("give a scenario file or --preset NAME", param_hint="SCENARIO")
    if scenario is not None:
        if sets:
            raise typer.BadParameter("--set applies to --preset", param_hint="--set")
        return dict(json.loads(scenario.read_text()))
    body: dict[str, Any] = {"preset": preset}
    if sets:
        body["overrides"] = parse_sets(sets)
    return body


def metrics_table(metrics: dict[str, Any] | None, units: str) -> Table:
    """The metrics as a table (group, metric, value, unit)."""
    from ..views.units import metric_rows

    table = Table("group", "metric", "value", "unit")
    for group, key, value, unit in metric_rows(metrics, units):  # type: ignore[arg-type]
        table.add_row(group, key, f"{value:.6g}" if isinstance(value, int | float) else str(value), unit)
    return table


def _fail(exc: Exception) -> typer.Exit:
    err.print(f"[red]error:[/red] {exc}")
    problem = getattr(exc, "problem", None)
    for e in (problem or {}).get("errors", [])[:5]:
        hint = f" (did you mean {e['closest']!r}?)" if e.get("closest") else ""
        err.print(f"  {e.get('pointer')}: {e.get('detail')}{hint}")
    return typer.Exit(2)


def _run_local(body: dict[str, Any], plot: Path | None, csv: Path | None, units: str, view: str) -> dict[str, Any]:
    """Solve in this process: the service's own request model, scenario map, solver and plots."""
    from pydantic import ValidationError

    from solver import simulate

    from ..kit.csv_export import csv_chunks
    from ..kit.problems import ProblemError
    from ..simulations.build import build_run
    from ..simulations.metrics import metrics_of
    from ..simulations.plausibility import scenario_warnings
    from ..simulations.schemas import SimulationRequest
    from ..simulations.start import requested_scenario
    from ..views import plots
    from ..views.units import channel_unit, label, scale_array

    try:
        sc = requested_scenario(SimulationRequest.model_validate(body))
    except ValidationError as exc:
        raise _fail(ApiError({"status": 422, "title": "Invalid scenario", "detail": str(exc)})) from None
    except ProblemError as exc:
        raise _fail(ApiError(exc.to_problem())) from None
    run = build_run(sc)
    res = simulate(run.model, run.end_time, run.output_interval)
    if not res.success:
        raise _fail(RuntimeError(res.message))
    channels = res.channels
    bodies = list(res.body_names)
    if plot is not None:
        if view == "elements":
            fig = plots.elements(res.t, channels, list(res.element_names), units, sc.name)  # type: ignore[arg-type]
        elif view == "energy":
            fig = plots.energy(res.t, channels, units, sc.name)  # type: ignore[arg-type]
        else:
            fig = plots.kinematics(res.t, channels, bodies, units, sc.name)  # type: ignore[arg-type]
        plot.write_bytes(plots.render(fig, "svg" if plot.suffix.lower() == ".svg" else "png"))
    if csv is not None:
        t, tu = scale_array(res.t, "s", units)  # type: ignore[arg-type]
        data, header = {}, [label("time", tu)]
        for k, v in channels.items():
            data[k], u = scale_array(v, channel_unit(k), units)  # type: ignore[arg-type]
            header.append(label(k, u))
        with open(csv, "w") as f:
            f.writelines(csv_chunks(t, data, header))
    return {
        "name": sc.name,
        "metrics": metrics_of(res),
        "warnings": [w.model_dump() for w in scenario_warnings(sc.model_dump(mode="json"))],
    }


@app.command()
def run(
    scenario: Annotated[Path | None, typer.Argument(help="A scenario JSON file", exists=True, dir_okay=False)] = None,
    preset: Annotated[str | None, typer.Option(help="A preset name (paper-2026, barrier-four-mass, ...)")] = None,
    set_: Annotated[
        list[str] | None, typer.Option("--set", help="path=value override of the preset (repeatable), SI units")
    ] = None,
    plot: Annotated[Path | None, typer.Option(help="Write a plot here (.png or .svg)")] = None,
    csv: Annotated[Path | None, typer.Option(help="Write every channel here as CSV (headers with units)")] = None,
    view: Annotated[str, typer.Option(help="Plot view: kinematics, elements or energy")] = "kinematics",
    units: UnitsOpt = "si",
    as_json: Annotated[bool, typer.Option("--json", help="Print the metrics as JSON")] = False,
    url: UrlOpt = None,
) -> None:
    """Run a scenario file or a preset, print its metrics, optionally write a plot and a CSV."""
    body = request_body(scenario, preset, set_ or [])
    if url is None:
        out = _run_local(body, plot, csv, units, view)
    else:
        try:
            with Client(url) as c:
                sim = c.simulate(body)
                if plot is not None:
                    fmt = "svg" if plot.suffix.lower() == ".svg" else "png"
                    c.plot(sim.id, plot, view=view, units=units, format=fmt)
                if csv is not None:
                    c.csv(sim.id, csv, units=units)
                out = {"id": sim.id, "name": sim.name, "metrics": sim.metrics, "warnings": sim.model_dump()["warnings"]}
        except (ApiError, OSError) as exc:
            raise _fail(exc) from None
    if as_json:
        console.print_json(json.dumps(out, default=float))
        return
    console.print(f"[bold]{out['name']}[/bold]" + (f" ({out['id']})" if "id" in out else ""))
    for w in out["warnings"]:
        err.print(f"[yellow]warning[/yellow] {w['pointer']}: {w['message']} ({w['hint']})")
    console.print(metrics_table(out["metrics"], units))


@contextmanager
def _service(url: str | None) -> Iterator[Client]:
    """A client of ``url``, or of the service run in this process on a temporary SQLite database."""
    if url is not None:
        with Client(url) as c:
            yield c
        return
    with warnings.catch_warnings():  # starlette's notice about its httpx transport is no news to a CLI user
        warnings.simplefilter("ignore")
        from fastapi.testclient import TestClient

    from ..kit.migrations import upgrade
    from ..kit.settings import Settings
    from ..main import create_app

    with tempfile.TemporaryDirectory(prefix="crashlpm-") as tmp:
        db = os.environ.get("CRASHLPM_DATABASE_URL") or f"sqlite:///{tmp}/crashlpm.db"
        upgrade(db)
        settings = Settings(database_url=db, wait_timeout=60.0)
        with TestClient(create_app(settings)) as tc:
            yield Client("http://testserver", http=tc)


def _pulse_local(header: Path, channels: list[Path], mean: bool) -> dict[str, Any]:
    """Severity of an EV5 test in this process: the service's parser and report, nothing stored."""
    import numpy as np

    from ..kit.problems import ProblemError
    from ..kit.settings import Settings
    from ..pulses.parsing import from_ev5
    from ..pulses.schemas import SeverityOptions
    from ..pulses.severity import severity_report

    try:
        files = [(c.name, c.read_text(errors="replace")) for c in channels]
        parsed = from_ev5(header.read_text(errors="replace"), files, name=None, settings=Settings())
        series = {c.name: (c.time, c.acceleration) for c in parsed.channels}
        if mean and len(series) > 1:
            grids = [t for t, _ in series.values()]
            if any(g.size != grids[0].size or not np.allclose(g, grids[0]) for g in grids):
                raise typer.BadParameter("the channels are not on one time grid; their mean is undefined")
            series["mean"] = (grids[0], np.mean([a for _, a in series.values()], axis=0))
        return severity_report(
            series, impact_speed=parsed.impact_speed, options=SeverityOptions(), bias=True, source={"file": header.name}
        )
    except ProblemError as exc:
        raise ApiError(exc.to_problem()) from None


@pulse_app.command("metrics")
def pulse_metrics(
    header: Annotated[Path, typer.Argument(help="The EV5 header file", exists=True, dir_okay=False)],
    channels: Annotated[list[Path], typer.Argument(help="Channel files (.001, .093, ...)", exists=True)],
    mean: Annotated[bool, typer.Option(help="Also the mean of the channels")] = False,
    units: UnitsOpt = "si",
    url: UrlOpt = None,
) -> None:
    """Severity metrics (J211 filters) of an NHTSA EV5 test."""
    from ..views.units import convert

    try:
        if url is None:
            report = _pulse_local(header, list(channels), mean)
        else:
            with Client(url) as c:
                report = c.pulse_metrics(header, list(channels), mean=mean)
    except (ApiError, OSError) as exc:
        raise _fail(exc) from None
    table = Table("channel", "metric", "value", "unit", "CFC", "times")
    tu, tf = convert("s", units)  # type: ignore[arg-type]
    for ch, ms in report["channels"].items():
        for name, m in ms.items():
            unit, factor = convert("" if m["unit"] == "1" else m["unit"], units)  # type: ignore[arg-type]
            value = f"{m['value'] * factor:.6g}" if m["value"] is not None else f"- ({m.get('reason') or 'undefined'})"
            times = ", ".join(f"{k} {v * tf:.6g} {tu}" for k, v in (m.get("times") or {}).items() if v is not None)
            table.add_row(ch, name, value, unit, str(m["cfc"] or "none"), times)
    console.print(table)


@app.command()
def study(
    spec: Annotated[Path, typer.Argument(help="A study request JSON file", exists=True, dir_okay=False)],
    url: UrlOpt = None,
) -> None:
    """Run a study with a progress bar; print its per-metric statistics."""
    request = json.loads(spec.read_text())
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} rows"),
        TimeRemainingColumn(),
    )
    try:
        with _service(url) as c, Progress(*columns, console=err) as bar:
            task = bar.add_task(request.get("name", "study"), total=None)

            def progress(p: dict[str, Any]) -> None:
                bar.update(task, completed=p["done"], total=p["total"] or None)

            done = c.study(request, progress=progress)
    except (ApiError, OSError) as exc:
        raise _fail(exc) from None
    console.print(f"[bold]{done.name}[/bold] ({done.id}): {done.state}")
    table = Table("metric", "min", "mean", "max")
    for metric, stats in ((done.summary or {}).get("metrics") or {}).items():
        table.add_row(
            metric, *(f"{stats.get(k):.6g}" if stats.get(k) is not None else "-" for k in ("min", "mean", "max"))
        )
    console.print(table)


@app.command()
def serve(
    host: Annotated[str, typer.Option(help="Interface to listen on")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="Port")] = 8000,
) -> None:
    """Serve the HTTP API, the docs and the report pages (uvicorn)."""
    import uvicorn

    uvicorn.run("service.main:app", host=host, port=port)


if __name__ == "__main__":
    app()
