# SPDX-License-Identifier: BSD-3-Clause
"""Plot use cases: gather a resource's data (histories, pulse channels, a calibration's fit, a study's rows) and
draw it; names that are not valid answer 422s listing the choices."""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from sqlalchemy.orm import Session

from solver import cfc_filter, integrate, remove_bias

from ..calibrations import service as cal_svc
from ..calibrations.fitting import Fit, measured
from ..calibrations.schemas import CalibrationRequest
from ..kit.jobs import JobState
from ..kit.problems import InvalidScenario, NotReady, unknown_choice
from ..pulses import service as pulse_svc
from ..pulses.schemas import SeverityOptions
from ..pulses.severity import pulse_severity
from ..simulations import service as sim_svc
from ..simulations.models import Simulation
from ..studies import service as study_svc
from ..studies.schemas import StudyRequest
from ..studies.table import iter_rows
from . import charts, plots
from .decimate import window
from .plots import Format, render
from .units import UnitSystem

View = Literal["kinematics", "elements", "energy", "channels"]
StudyKind = Literal["scatter", "histogram", "tornado", "sobol", "convergence"]


def names_of(every: dict[str, np.ndarray]) -> tuple[list[str], list[str]]:
    """Bodies and elements of a run, from its channel names."""
    bodies = [c.removesuffix(".displacement") for c in every if c.endswith(".displacement")]
    elements = [c.removesuffix(".force") for c in every if c.endswith(".force")]
    return bodies, elements


def pick(given: list[str] | None, choices: list[str], *, what: str, pointer: str) -> list[str]:
    """The named items (all when none are named), or a 422 listing the valid ones and the closest match."""
    if not given:
        return choices
    for g in given:
        if g not in choices:
            raise unknown_choice(g, choices, what=what, pointer=pointer)
    return given


def split(raw: str | None) -> list[str] | None:
    """A comma-separated query value as a list (None when absent or empty)."""
    out = [p.strip() for p in raw.split(",") if p.strip()] if raw else []
    return out or None


def histories(
    session: Session, sim: Simulation, start: float | None, end: float | None
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Every channel of a succeeded run within [start, end] [s]."""
    t, every = sim_svc.timeseries(session=session, sim=sim, channels=None)
    w = window(t, start, end)
    if w.stop - w.start < 2:
        raise InvalidScenario(
            f"fewer than two samples between start and end; the run spans 0 to {t[-1]:g} s",
            errors=[
                {
                    "source": "query",
                    "pointer": "/start",
                    "field": "start",
                    "detail": f"start and end [s] must enclose at least two samples of 0 to {t[-1]:g} s",
                    "code": "empty_window",
                }
            ],
        )
    return t[w], {k: v[w] for k, v in every.items()}


def simulation_plot(
    *,
    session: Session,
    sim_id: str,
    view: View,
    body: list[str] | None,
    channels: list[str] | None,
    system: UnitSystem,
    fmt: Format,
    span: tuple[float | None, float | None] = (None, None),
) -> bytes:
    """One named view of a succeeded run."""
    sim = sim_svc.get_simulation(session=session, sim_id=sim_id)
    t, every = histories(session, sim, *span)
    bodies, elements = names_of(every)
    title = f"{sim.name} ({view})"
    if view == "kinematics":
        fig = plots.kinematics(t, every, pick(body, bodies, what="body", pointer="/body"), system, title)
    elif view == "elements":
        fig = plots.elements(t, every, pick(channels, elements, what="element", pointer="/channels"), system, title)
    elif view == "energy":
        fig = plots.energy(t, every, system, title)
    else:
        names = pick(channels, list(every), what="channel", pointer="/channels")
        fig = plots.channels(t, every, names if channels else [f"{b}.displacement" for b in bodies], system, title)
    return render(fig, fmt)


def compare_plot(
    *,
    session: Session,
    sim_ids: list[str],
    channels: list[str] | None,
    pulse: tuple[str, str | None] | None,
    system: UnitSystem,
    fmt: Format,
) -> bytes:
    """The same channels of several runs (and a measured pulse's acceleration) overlaid."""
    runs = []
    for sid in sim_ids:
        sim = sim_svc.get_simulation(session=session, sim_id=sid)
        t, every = histories(session, sim, None, None)
        runs.append((f"{sim.name} ({sid[:8]})", t, every))
    common = [c for c in runs[0][2] if all(c in r[2] for r in runs[1:])]
    default = ["chassis.displacement"] if "chassis.displacement" in common else common[:1]
    names = pick(channels, common, what="channel", pointer="/channels") if channels else default
    measured_series = None
    if pulse is not None:
        p = pulse_svc.get(session=session, pulse_id=pulse[0])
        ch = pulse_svc.select_channels(p, [pulse[1]] if pulse[1] else None, pointer="/pulse_channel")[0]
        mt, ma = pulse_svc.samples(ch)
        # the measured acceleration is along the forward axis; the model's is positive rearward
        measured_series = (f"{p.name} {ch.name} (measured)", mt, -ma)
    return render(plots.compare(runs, names, system, measured_series), fmt)


def pulse_plot(
    *, session: Session, pulse_id: str, channels: list[str] | None, cfc: str, system: UnitSystem, fmt: Format
) -> bytes:
    """Raw and CFC-filtered channels of a stored pulse with its severity marks (peak, clip, HIC, OLC)."""
    p = pulse_svc.get(session=session, pulse_id=pulse_id)
    chans = pulse_svc.select_channels(p, channels)
    options = SeverityOptions(cfc=cfc)
    report = pulse_severity(p, channels=[c.name for c in chans[:1]], mean=False, options=options, bias=True)
    raw, filt = {}, {}
    t = pulse_svc.samples(chans[0])[0]
    for c in chans:
        tc, a = pulse_svc.samples(c)
        if tc.size != t.size:
            continue  # another grid: only channels on the first one's grid are drawn together
        if np.any(tc < 0):
            a, _ = remove_bias(tc, a)
        raw[c.name] = a
        if cfc != "none" and c.sample_interval:
            filt[c.name] = cfc_filter(a, c.sample_interval, int(cfc))
    return render(charts.pulse(t, raw, filt, report, system, f"{p.name}: CFC {cfc}"), fmt)


def calibration_plot(*, session: Session, cal_id: str, system: UnitSystem, fmt: Format) -> bytes:
    """The measured target against the fitted model's (the same preparation the fit used)."""
    cal = cal_svc.get(session=session, cal_id=cal_id)
    if cal.state != JobState.succeeded or not cal.result:
        raise NotReady(f"calibration {cal_id} is {cal.state.value}")
    req = CalibrationRequest.model_validate(cal.request)
    m = measured(req, session)
    if m is None:
        raise NotReady(f"the pulse of calibration {cal_id} is gone")
    fit = Fit(req, m, lambda _: None)
    values = np.array([p["value"] for p in cal.result["parameters"]])
    sim = fit.simulated(values, float(m.t[-1]))
    target = m.acceleration if req.target == "acceleration" else integrate(m.t, m.acceleration, v0=m.impact_speed)[1]
    fitted = None
    if sim is not None:
        ts, acc, v0 = sim
        fitted = (ts, acc if req.target == "acceleration" else integrate(ts, acc, v0=v0)[1])
    r2 = cal.result.get("correlation", {}).get("r_squared")
    title = f"{cal.name}: {req.target}, R^2 = {r2:.4f}" if r2 is not None else cal.name
    fig = charts.calibration(m.t, target, fitted, (req.window.start, req.window.end), req.target, system, title)
    return render(fig, fmt)


def study_plot(
    *, session: Session, study_id: str, kind: StudyKind, x: str | None, y: str | None, system: UnitSystem, fmt: Format
) -> bytes:
    """A chart of a study: metric against parameter, a metric's histogram, tornado, Sobol indices, convergence."""
    row = study_svc.get(session=session, study_id=study_id)
    if row.columns is None or not row.rows_done:
        raise NotReady(f"study {study_id} has no stored rows yet")
    params, metrics = list(row.columns["parameters"]), list(row.columns["metrics"])
    ym = pick([y] if y else None, metrics, what="metric", pointer="/y")[0]
    ylabel = charts.metric_label(ym, system)
    title = f"{row.name} ({kind})"
    if kind in ("scatter", "histogram"):
        X, Y = rows_of(session, row)
        yv = Y[:, metrics.index(ym)]
        if kind == "histogram":
            return render(charts.histogram(yv, ylabel, title), fmt)
        xname = pick([x] if x else None, params + metrics, what="parameter or metric", pointer="/x")[0]
        if xname in params:
            unit = _parameter_unit(row, xname)
            xv, xl = X[:, params.index(xname)], charts.parameter_label(xname, unit, system)
        else:
            xv, xl = Y[:, metrics.index(xname)], charts.metric_label(xname, system)
        return render(charts.scatter(xv, yv, xl, ylabel, title), fmt)
    result = row.result or {}
    if kind == "tornado" and "local" in result:
        return render(charts.tornado(result["local"][ym], ylabel, title), fmt)
    if kind == "sobol" and result.get("sobol", {}).get(ym):
        return render(charts.sobol(result["sobol"][ym], ym, title), fmt)
    if kind == "convergence" and result.get("history"):
        return render(charts.convergence(result["history"], title), fmt)
    raise _not_applicable(kind, row.request.get("kind", "?"))


def rows_of(session: Session, row: Any) -> tuple[np.ndarray, np.ndarray]:
    """Every successful row's parameters and metrics (at most 200,000 rows are drawn)."""
    xs, ys = [], []
    count = 0
    for _, X, Y, ok in iter_rows(session=session, row=row):
        keep = ok & np.all(np.isfinite(Y), axis=1)
        xs.append(X[keep])
        ys.append(Y[keep])
        count += int(keep.sum())
        if count >= 200_000:
            break
    P, M = len(row.columns["parameters"]), len(row.columns["metrics"])
    return (np.vstack(xs) if xs else np.zeros((0, P))), (np.vstack(ys) if ys else np.zeros((0, M)))


def _parameter_unit(row: Any, path: str) -> str:
    """SI unit of a study parameter (from the scenario map)."""
    plan = study_svc.plan_of(StudyRequest.model_validate(row.request))
    return next((p.unit for p in plan.params if p.path == path), "")


def _not_applicable(kind: str, study_kind: str) -> InvalidScenario:
    needs = {"tornado": "sensitivity", "sobol": "sensitivity with n", "convergence": "optimize"}
    return InvalidScenario(
        f"a {kind} chart needs a {needs.get(kind, '?')} study; this one is {study_kind!r}",
        errors=[
            {
                "source": "query",
                "pointer": "/kind",
                "field": "kind",
                "detail": f"not available for a {study_kind} study; scatter and histogram always are",
                "code": "not_applicable",
                "choices": ["scatter", "histogram"],
            }
        ],
    )
