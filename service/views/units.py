# SPDX-License-Identifier: BSD-3-Clause
"""Unit systems of reads: SI (as stored) or engineering (mm, ms, g, km/h, kN, kJ), by channel and metric name."""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

UnitSystem = Literal["si", "engineering"]
STANDARD_GRAVITY = 9.80665  # m/s^2 per g

#: SI unit -> (engineering unit, factor that turns an SI value into it)
ENGINEERING: dict[str, tuple[str, float]] = {
    "m": ("mm", 1e3),
    "s": ("ms", 1e3),
    "m/s": ("km/h", 3.6),
    "m/s^2": ("g", 1.0 / STANDARD_GRAVITY),
    "N": ("kN", 1e-3),
    "J": ("kJ", 1e-3),
}

_CHANNEL_UNITS = {
    "displacement": "m",
    "velocity": "m/s",
    "acceleration": "m/s^2",
    "force": "N",
    "deformation": "m",
    "state": "",
}

# metric name fragments and their SI unit, the first that matches wins (order matters: "time_of_x" is a time)
_METRIC_UNITS = (
    ("time", "s"),
    ("coefficient", ""),
    ("count", ""),
    ("state", ""),
    ("energy", "J"),
    ("residual", "J"),
    ("work", "J"),
    ("kinetic", "J"),
    ("potential", "J"),
    ("dissipated", "J"),
    ("plastic", "J"),
    ("force", "N"),
    ("acceleration", "m/s^2"),
    ("deceleration", "m/s^2"),
    ("velocity", "m/s"),
    ("speed", "m/s"),
    ("displacement", "m"),
    ("deformation", "m"),
    ("crush", "m"),
    ("permanent_set", "m"),
    ("gap", "m"),
)


def channel_unit(name: str) -> str:
    """SI unit of a history channel (``chassis.displacement`` -> m, ``energy.kinetic`` -> J)."""
    head, _, quantity = name.rpartition(".")
    if head == "energy" or head.startswith("energy."):
        return "J"
    return _CHANNEL_UNITS.get(quantity, "")


def metric_unit(key: str) -> str:
    """SI unit of a metric key (``max_displacement`` -> m, ``t_max_velocity`` -> s)."""
    if key.startswith("t_"):
        return "s"
    for fragment, unit in _METRIC_UNITS:
        if fragment in key:
            return unit
    return ""


def convert(unit: str, system: UnitSystem) -> tuple[str, float]:
    """The unit shown in ``system`` and the factor from SI."""
    if system == "si" or unit not in ENGINEERING:
        return unit, 1.0
    return ENGINEERING[unit]


def scale_array(values: np.ndarray, unit: str, system: UnitSystem) -> tuple[np.ndarray, str]:
    """Values converted from SI into ``system``, and their unit."""
    shown, factor = convert(unit, system)
    return (values * factor if factor != 1.0 else values), shown


def scale_metrics(metrics: dict[str, Any] | None, system: UnitSystem) -> dict[str, Any] | None:
    """A metrics document in ``system``, with ``units``: the unit of every number, in the same nesting."""
    if metrics is None:
        return None
    out, units = _scale(metrics, system, "")
    return out | {"units": units}


def _scale(values: Any, system: UnitSystem, inherited: str) -> tuple[Any, Any]:
    """A nested metric value converted, and its units (a dict's numbers take their key's unit, else the group's)."""
    if isinstance(values, dict):
        got: dict[str, Any] = {}
        units: dict[str, Any] = {}
        for key, v in values.items():
            got[key], u = _scale(v, system, metric_unit(key) or inherited)
            if u is not None:
                units[key] = u
        return got, units
    if isinstance(values, list):
        pairs = [_scale(v, system, inherited) for v in values]
        return [p[0] for p in pairs], [p[1] for p in pairs]
    if isinstance(values, int | float) and not isinstance(values, bool):
        shown, factor = convert(inherited, system)
        return values * factor, shown
    return values, None


def label(name: str, unit: str) -> str:
    """An axis or CSV header label: ``name [unit]`` (no brackets for a dimensionless quantity)."""
    return f"{name} [{unit}]" if unit else name


def metric_rows(metrics: dict[str, Any] | None, system: UnitSystem) -> list[tuple[str, str, Any, str]]:
    """(group, metric, value, unit) of a run's metrics in ``system``, events left out."""
    scaled = scale_metrics(metrics, system) or {}
    units = scaled.pop("units", {})
    out: list[tuple[str, str, Any, str]] = []

    def walk(group: str, values: dict[str, Any], u: dict[str, Any]) -> None:
        for k, v in values.items():
            if isinstance(v, dict):
                walk(f"{group}.{k}" if group else k, v, u.get(k, {}))
            elif not isinstance(v, list):
                out.append((group, k, v, u.get(k, "") if isinstance(u, dict) else ""))

    walk("", {k: v for k, v in scaled.items() if k != "events"}, units)
    return out


TIME_EXTRAS = frozenset({"window", "window_end"})  # durations [s] among a metric's extra details


def scale_severity(report: dict[str, Any], system: UnitSystem) -> dict[str, Any]:
    """A severity report with every metric's value, named times and unit in ``system``."""
    if system == "si":
        return report
    _, tf = convert("s", system)
    channels = {}
    for name, metrics in report["channels"].items():
        out = {}
        for key, m in metrics.items():
            unit, factor = convert(m["unit"], system)
            value = m["value"]
            times = {k: v * tf for k, v in (m.get("times") or {}).items() if v is not None}
            extra = {k: v * tf if k in TIME_EXTRAS and v is not None else v for k, v in (m.get("extra") or {}).items()}
            out[key] = m | {"value": value * factor if value is not None else None, "unit": unit}
            out[key] |= {"times": times, "extra": extra}
        channels[name] = out
    return report | {"channels": channels, "units": {"time": convert("s", system)[0]}}
