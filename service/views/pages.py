# SPDX-License-Identifier: BSD-3-Clause
"""Server-rendered report pages (Jinja2): the landing page, recent runs, and one page per resource. Each shows
its static plots (<img>, so it reads with JavaScript off) and, with JavaScript, interactive uPlot charts."""

from __future__ import annotations

import json
from typing import Annotated, Any, Literal

import numpy as np
from fastapi import APIRouter, Path, Query
from fastapi.responses import HTMLResponse
from markupsafe import Markup

from ..calibrations import service as cal_svc
from ..kit.deps import SessionDep
from ..kit.jobs import JobState
from ..kit.problems import InvalidScenario
from ..presets.catalog import PRESETS
from ..pulses import service as pulse_svc
from ..pulses.schemas import SeverityOptions
from ..pulses.severity import pulse_severity
from ..simulations import repository as sim_repo
from ..simulations import service as sim_svc
from ..simulations.parameters import parameters, value_of
from ..simulations.schemas import Scenario
from ..studies import service as study_svc
from . import service as plot_svc
from .templating import render
from .units import UnitSystem, convert, label, metric_rows, metric_unit, scale_severity

router = APIRouter(include_in_schema=False)
ID = Annotated[str, Path(max_length=64)]
UnitsQ = Annotated[UnitSystem, Query()]
CHART_POINTS = 1500


def chart(spec: dict[str, Any]) -> Markup:
    """A ``data-chart`` attribute value (JSON, escaped for an attribute)."""
    return Markup.escape(json.dumps(spec))


def scenario_rows(doc: dict[str, Any]) -> list[tuple[str, Any, str]]:
    """(dotted path, value, SI unit) of every number of a scenario, after its kind and names."""
    sc = Scenario.model_validate(doc)
    rows: list[tuple[str, Any, str]] = [("name", doc.get("name"), "")]
    imp = doc.get("impact") or {}
    rows += [(f"impact.{k}", imp[k], "") for k in ("kind", "pulse", "reference_body", "body") if imp.get(k)]
    if doc.get("model"):
        rows += [
            (f"model.elements.{e['name']}", f"{e['law']}: {e['front']} -> {e['rear']}", "")
            for e in doc["model"]["elements"]
        ]
    rows += [(p.path, value_of(doc, p), p.unit) for p in parameters(sc).values()]
    return rows


@router.get("/")
def landing(session: SessionDep) -> HTMLResponse:
    """What the service is, links to the docs and presets, the newest runs."""
    runs = sim_repo.list_simulations(session=session, limit=10)
    return render("index.html", presets=list(PRESETS.values()), runs=runs)


@router.get("/simulations")
def run_list(
    session: SessionDep,
    state: Annotated[Literal["queued", "running", "succeeded", "failed"] | None, Query()] = None,
    name: Annotated[str | None, Query(max_length=200)] = None,
) -> HTMLResponse:
    """Recent runs, filtered by state and name (a plain form: it works without JavaScript)."""
    runs = sim_repo.list_simulations(
        session=session, state=JobState(state) if state else None, name=name or None, limit=100
    )
    return render("runs.html", runs=runs, state=state or "", name=name or "")


@router.get("/simulations/{sim_id}")
def simulation_page(sim_id: ID, session: SessionDep, units: UnitsQ = "si") -> HTMLResponse:
    """A run: its scenario, metrics with units, events, plots and charts, links to JSON and CSV."""
    row = sim_svc.read_simulation(session=session, sim_id=sim_id)
    res = sim_svc.to_resource(row)
    metrics = res["metrics"]
    bodies = [k for k, v in (metrics or {}).items() if isinstance(v, dict) and "max_displacement" in v]
    body = "chassis" if "chassis" in bodies else (bodies[-1] if bodies else "")
    base = f"/v1/simulations/{sim_id}/timeseries?max_points={CHART_POINTS}&units={units}&channels="
    _, tu = convert("s", units)
    charts = [
        chart(
            {
                "kind": "timeseries",
                "src": base + ",".join(f"{b}.{q}" for b in bodies),
                "title": q,
                "ylabel": label(q, convert(metric_unit(q), units)[0]),
            }
        )
        for q in ("displacement", "velocity", "acceleration")
    ]
    return render(
        "simulation.html",
        sim=res,
        units=units,
        body=body,
        scenario=scenario_rows(res["scenario"]),
        metrics=metric_rows(metrics, units),
        events=((metrics or {}).get("events") or {}).get("first", []),
        event_count=((metrics or {}).get("events") or {}).get("count", 0),
        crush="impact" in (metrics or {}),
        charts=charts if metrics else [],
        time_factor=tu,
    )


@router.get("/compare")
def compare_page(
    session: SessionDep,
    simulations: Annotated[str, Query(max_length=1000)],
    channel: Annotated[str, Query(max_length=200)] = "chassis.displacement",
    units: UnitsQ = "si",
) -> HTMLResponse:
    """Runs side by side: their key metrics, the overlaid plot and an interactive overlay."""
    ids = plot_svc.split(simulations) or []
    if not ids:
        raise InvalidScenario(
            "name the runs to compare: ?simulations=a,b",
            errors=[{"source": "query", "pointer": "/simulations", "field": "simulations", "detail": "no ids"}],
        )
    runs = [sim_svc.to_resource(sim_svc.read_simulation(session=session, sim_id=i)) for i in ids[:10]]
    rows = {r["id"]: dict(((g, k), (v, u)) for g, k, v, u in metric_rows(r["metrics"], units)) for r in runs}
    keys = [(g, k) for g, k, _, _ in metric_rows(runs[0]["metrics"], units)] if runs else []
    spec = {
        "kind": "overlay",
        "srcs": [
            f"/v1/simulations/{r['id']}/timeseries?channels={channel}&max_points={CHART_POINTS}&units={units}"
            for r in runs
        ],
        "channel": channel,
        "labels": [f"{r['name']} ({r['id'][:8]})" for r in runs],
        "title": channel,
        "ylabel": label(channel, convert(metric_unit(channel.rsplit(".", 1)[-1]), units)[0]),
    }
    return render(
        "compare.html",
        runs=runs,
        rows=rows,
        keys=keys,
        ids=",".join(r["id"] for r in runs),
        channel=channel,
        units=units,
        chart=chart(spec),
    )


@router.get("/pulses/{pulse_id}")
def pulse_page(pulse_id: ID, session: SessionDep, units: UnitsQ = "si") -> HTMLResponse:
    """A measured pulse: its test data, channels, severity metrics with their filter classes, plots."""
    p = pulse_svc.get(session=session, pulse_id=pulse_id)
    res = pulse_svc.to_resource(p)
    report = scale_severity(pulse_severity(p, channels=None, mean=False, options=SeverityOptions(), bias=True), units)
    t_shown = convert("s", units)[0]
    rows = []
    for ch, metrics in report["channels"].items():
        for name, m in metrics.items():
            times = ", ".join(f"{k} {v:.5g} {t_shown}" for k, v in (m.get("times") or {}).items())
            rows.append((ch, name, m["value"], "" if m["unit"] == "1" else m["unit"], m["cfc"], times, m.get("reason")))
    spec = {
        "kind": "pulse",
        "src": f"/v1/pulses/{pulse_id}/data",
        "title": "acceleration (as stored)",
        "xlabel": "time [s]",
        "ylabel": "acceleration [m/s^2]",
    }
    return render("pulse.html", pulse=res, rows=rows, units=units, chart=chart(spec))


@router.get("/calibrations/{cal_id}")
def calibration_page(cal_id: ID, session: SessionDep, units: UnitsQ = "si") -> HTMLResponse:
    """A calibration: its request, fitted parameters with standard errors, correlation, metrics and plot."""
    cal = cal_svc.to_resource(cal_svc.get(session=session, cal_id=cal_id))
    return render("calibration.html", cal=cal, result=cal["result"] or {}, units=units)


@router.get("/studies/{study_id}")
def study_page(study_id: ID, session: SessionDep, units: UnitsQ = "si") -> HTMLResponse:
    """A study: its request, progress, per-metric statistics, best rows, charts."""
    row = study_svc.get(session=session, study_id=study_id)
    res = study_svc.to_resource(row)
    params = list((row.columns or {}).get("parameters", []))
    metrics = list((row.columns or {}).get("metrics", []))
    spec = None
    if params and metrics and row.rows_done:
        X, Y = plot_svc.rows_of(session, row)
        keep = np.linspace(0, len(X) - 1, min(len(X), 2000)).astype(int) if len(X) else np.zeros(0, int)
        spec = chart(
            {
                "kind": "scatter",
                "x": X[keep, 0].tolist(),
                "y": Y[keep, 0].tolist(),
                "xlabel": params[0],
                "ylabel": metrics[0],
                "title": f"{metrics[0]} against {params[0]} (SI)",
            }
        )
    kinds = ["scatter", "histogram"] + {"sensitivity": ["tornado"], "optimize": ["convergence"]}.get(
        res["request"].get("kind", ""), []
    )
    if res["request"].get("kind") == "sensitivity" and res["request"].get("n"):
        kinds.append("sobol")
    return render("study.html", study=res, params=params, metrics=metrics, kinds=kinds, units=units, chart=spec)
