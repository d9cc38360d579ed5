# SPDX-License-Identifier: BSD-3-Clause
"""Crash-severity reports of measured channels and of simulated bodies."""

from __future__ import annotations

from typing import Any

import numpy as np

from solver import NEEDS_IMPACT_SPEED, cfc_coefficients, remove_bias, severity

from .models import Pulse
from .parsing import invalid
from .schemas import SeverityOptions
from .service import mean_of, samples, select_channels


def _is_uniform(t: np.ndarray) -> bool:
    steps = np.diff(t)
    return bool(steps.min() > 0 and np.allclose(steps, steps.mean(), rtol=1e-6, atol=0))


def _check_filters(label: str, t: np.ndarray, classes: dict[str, int | None], options: SeverityOptions) -> None:
    """A 422 for a filter the record cannot take (no uniform grid, a class above its Nyquist limit)."""
    uniform = _is_uniform(t)
    dt = float(np.diff(t).mean())
    needs_grid = [k for k, c in classes.items() if c is not None]
    if options.asi_method == "en1317-2010":
        needs_grid.append("asi_method")
    if needs_grid and not uniform:
        param = needs_grid[0]
        advice = "asi_method=auto or en1317-1998" if param == "asi_method" else "filters=none"
        raise invalid(
            f"{label}: {param} filters, which needs uniformly sampled data (this record is not, or has a jump); "
            f"use {advice}",
            f"/{param}",
            param,
            "non_uniform",
            "query",
        )
    for param, c in classes.items():
        if c is None:
            continue
        try:
            cfc_coefficients(c, dt, options.constants)
        except ValueError as exc:
            raise invalid(
                f"{label}: CFC {c} cannot be applied at a {dt:g} s sample interval ({exc}); "
                "choose a lower class or 'none'",
                f"/{param}",
                param,
                "invalid_filter",
                "query",
            ) from exc


def severity_report(
    series: dict[str, tuple[np.ndarray, np.ndarray]],
    *,
    impact_speed: float | None,
    options: SeverityOptions,
    bias: bool,
    source: dict[str, str],
    exact: dict[str, dict[str, dict[str, Any]]] | None = None,
) -> dict[str, Any]:
    """Severity metrics of each (time, forward acceleration) series; ``exact`` replaces metrics per label.

    Filters a record cannot take are 422s naming the parameter; a metric a record does not define is null with
    its reason.
    """
    classes = options.classes()
    out: dict[str, Any] = {}
    removed: dict[str, float] = {}
    for label, (t, a0) in series.items():
        _check_filters(label, t, classes, options)
        a = a0
        if bias and np.any(t < 0):
            a, removed[label] = remove_bias(t, a0)
        try:
            res = severity(
                t,
                a,
                impact_speed=impact_speed,
                constants=options.constants,
                asi_method=options.asi_method,
                cfc=classes["cfc"],
                integration_cfc=classes["integration_cfc"],
                clip_cfc=classes["clip_cfc"],
                hic_cfc=classes["hic_cfc"],
                asi_cfc=classes["asi_cfc"],
            )
        except ValueError as exc:
            raise invalid(f"{label}: {exc}", "/channels", "channels", "unusable_record", "query") from exc
        metrics = {k: m.as_dict() | {"source": "samples"} for k, m in res.metrics.items()}
        for name, replacement in (exact or {}).get(label, {}).items():
            if name in metrics and (metrics[name]["value"] is not None or name not in NEEDS_IMPACT_SPEED):
                metrics[name] |= replacement | {"source": "exact"}
        out[label] = metrics
    settings: dict[str, Any] = dict(classes)
    settings |= {"filters": options.filters, "asi_method": options.asi_method}
    settings |= {"constants": options.constants, "bias_removed": removed}
    return {"source": source, "impact_speed": impact_speed, "settings": settings, "channels": out}


def pulse_severity(
    p: Pulse, *, channels: list[str] | None, mean: bool, options: SeverityOptions, bias: bool
) -> dict[str, Any]:
    """Metrics of the selected channels of a pulse and, with ``mean``, of their mean."""
    chans = select_channels(p, channels)
    series = {c.name: samples(c) for c in chans}
    if mean:
        series["mean"] = mean_of(chans)
    return severity_report(series, impact_speed=p.impact_speed, options=options, bias=bias, source={"pulse": p.id})


def exact_body_metrics(
    extrema: dict[str, Any], classes: dict[str, int | None], *, first: dict[str, float], last_velocity: float
) -> dict[str, dict[str, Any]]:
    """The severity metrics of a simulated body that its exact extrema give, where they are unfiltered.

    ``extrema`` are the body's stored metrics, ``first`` its displacement and velocity at t = 0. The solver's
    axes point rearward: the forward acceleration is ``-a``, the forward velocity ``-v``, the crush ``x(0) - x``.
    """
    m = extrema
    out: dict[str, dict[str, Any]] = {}
    if classes["cfc"] is None:
        out["peak_deceleration"] = {"value": m["max_acceleration"], "times": {"t_peak": m["t_max_acceleration"]}}
    if classes["integration_cfc"] is not None:
        return out
    v0 = -first["velocity"]
    out["delta_v"] = {"value": v0 + m["max_velocity"], "times": {"t_peak": m["t_max_velocity"]}}
    out["delta_v_end"] = {"value": last_velocity - first["velocity"]}
    crush = first["displacement"] - m["min_displacement"]
    out["dynamic_crush"] = {"value": crush, "times": {"t_peak": m["t_min_displacement"]}}
    if crush > 0:
        out["equivalent_square_wave"] = {"value": v0 * v0 / (2 * crush)}
    if m["t_max_velocity"] >= m["t_min_displacement"]:  # the fastest rebound comes after the crush
        rebound = max(0.0, m["max_velocity"])
        out["rebound_velocity"] = {"value": rebound, "times": {"t_peak": m["t_max_velocity"]} if rebound else {}}
        if v0 > 0:
            out["coefficient_of_restitution"] = {"value": rebound / v0}
    return out
