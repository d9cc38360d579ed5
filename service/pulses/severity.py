# SPDX-License-Identifier: BSD-3-Clause
"""Crash-severity reports of measured channels and of simulated bodies."""

from __future__ import annotations

from typing import Any

import numpy as np

from solver import cfc_coefficients, forward_pulse, remove_bias, severity

from .models import Pulse
from .parsing import invalid
from .service import mean_of, samples, select_channels


def cfc_value(raw: str) -> int | None:
    """A query-string filter class ('none' = unfiltered)."""
    return None if raw == "none" else int(raw)


def severity_report(
    series: dict[str, tuple[np.ndarray, np.ndarray]],
    *,
    impact_speed: float,
    cfcs: dict[str, str],
    constants: str,
    bias: bool,
    source: dict[str, str],
) -> dict[str, Any]:
    """Severity metrics of each (time, forward acceleration) series; bad filter settings are 422s."""
    out: dict[str, Any] = {}
    removed: dict[str, float] = {}
    for label, (t, a) in series.items():
        steps = np.diff(t)
        for param, raw in cfcs.items():
            if raw == "none":
                continue
            if not np.allclose(steps, steps.mean(), rtol=1e-6, atol=0):
                raise invalid(
                    f"{label}: filtering needs uniformly sampled data; use {param}=none",
                    f"/{param}",
                    param,
                    "non_uniform",
                    "query",
                )
            try:
                cfc_coefficients(int(raw), float(steps.mean()), constants)
            except ValueError as exc:
                raise invalid(
                    f"{label}: CFC {raw} cannot be applied at a {steps.mean():g} s sample interval "
                    f"({exc}); choose a lower class or 'none'",
                    f"/{param}",
                    param,
                    "invalid_filter",
                    "query",
                ) from exc
        if bias and np.any(t < 0):
            a, removed[label] = remove_bias(t, a)
        uniform = bool(np.allclose(steps, steps.mean(), rtol=1e-6, atol=0))
        c = {k: cfc_value(v) for k, v in cfcs.items()}
        res = severity(
            t,
            a,
            impact_speed=impact_speed,
            constants=constants,
            asi_method="en1317-2010" if uniform else "en1317-1998",
            cfc=c["cfc"],
            integration_cfc=c["integration_cfc"],
            clip_cfc=c["clip_cfc"],
            hic_cfc=c["hic_cfc"],
            asi_cfc=c["asi_cfc"],
        )
        out[label] = {k: m.as_dict() for k, m in res.metrics.items()}
    settings = {k: cfc_value(v) for k, v in cfcs.items()} | {"constants": constants, "bias_removed": removed}
    return {"source": source, "impact_speed": impact_speed, "settings": settings, "channels": out}


def pulse_severity(
    p: Pulse, *, channels: list[str] | None, mean: bool, cfcs: dict[str, str], constants: str, bias: bool
) -> dict[str, Any]:
    """Metrics of the selected channels of a pulse and, with ``mean``, of their mean."""
    chans = select_channels(p, channels)
    series = {c.name: samples(c) for c in chans}
    if mean:
        series["mean"] = mean_of(chans)
    return severity_report(
        series, impact_speed=p.impact_speed, cfcs=cfcs, constants=constants, bias=bias, source={"pulse": p.id}
    )


def simulation_series(
    channels: dict[str, np.ndarray], t: np.ndarray, body: str
) -> tuple[np.ndarray, np.ndarray, float]:
    """(time, forward acceleration, impact speed) of a simulated body."""
    a, v0 = forward_pulse(channels[f"{body}.acceleration"], channels[f"{body}.velocity"])
    return t, a, v0
