# SPDX-License-Identifier: BSD-3-Clause
"""Figures of measured pulses, calibrations and studies (same Agg figures and unit systems as :mod:`.plots`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from .plots import new_figure, time_axis
from .units import UnitSystem, convert, label, metric_unit


def pulse(
    t: np.ndarray,
    raw: dict[str, np.ndarray],
    filtered: dict[str, np.ndarray],
    report: dict[str, Any],
    system: UnitSystem,
    title: str,
) -> Figure:
    """Raw and CFC-filtered acceleration of each channel, with the peak, the 3 ms clip, the HIC window and the
    OLC's occupant phases marked on the report's first channel (forward axis, t = 0 at first contact)."""
    fig, (ax,) = new_figure(1, height=4.5)
    tt, tlabel = time_axis(t, system)
    unit, factor = convert("m/s^2", system)
    for name, a in raw.items():
        ax.plot(tt, a * factor, lw=0.6, alpha=0.45, label=f"{name} raw")
    for name, a in filtered.items():
        ax.plot(tt, a * factor, lw=1.3, label=f"{name} filtered")
    first: dict[str, Any] = next(iter(report.get("channels", {}).values()), {})
    _, tf = convert("s", system)
    _marks(ax, first, tf, factor)
    ax.set_xlabel(tlabel)
    ax.set_ylabel(label("acceleration (forward)", unit))
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    return fig


def _marks(ax: Any, metrics: dict[str, Any], tf: float, af: float) -> None:
    """Peak deceleration, 3 ms clip, HIC15 window and OLC phases of one channel's severity report."""
    peak = metrics.get("peak_deceleration") or {}
    t_peak = (peak.get("times") or {}).get("t_peak")
    if peak.get("value") is not None and t_peak is not None:
        ax.plot([t_peak * tf], [-peak["value"] * af], "rv", ms=8, label="peak deceleration")
    for key, colour, alpha, name in (
        ("clip3ms_continuous", "tab:orange", 0.25, "3 ms clip"),
        ("hic15", "tab:purple", 0.12, "HIC15 window"),
    ):
        times = (metrics.get(key) or {}).get("times") or {}
        if times.get("t_start") is not None and times.get("t_end") is not None:
            ax.axvspan(times["t_start"] * tf, times["t_end"] * tf, color=colour, alpha=alpha, label=name)
    olc = (metrics.get("olc") or {}).get("times") or {}
    for key, style in (("t1", ":"), ("t2", "--")):
        if olc.get(key) is not None:
            ax.axvline(olc[key] * tf, color="k", ls=style, lw=1.0, label=f"OLC {key}")


def calibration(
    t: np.ndarray,
    measured: np.ndarray,
    fitted: tuple[np.ndarray, np.ndarray] | None,
    window: tuple[float, float],
    quantity: str,
    system: UnitSystem,
    title: str,
) -> Figure:
    """The measured target (crush or acceleration) against the fitted model's, with the fitted window shaded."""
    si_unit = "m" if quantity == "crush" else "m/s^2"
    unit, factor = convert(si_unit, system)
    _, tf = convert("s", system)
    fig, (ax,) = new_figure(1, height=4.0)
    tt, tlabel = time_axis(t, system)
    ax.plot(tt, measured * factor, color="k", lw=1.2, label="measured")
    if fitted is not None:
        ax.plot(fitted[0] * tf, fitted[1] * factor, color="tab:red", lw=1.4, label="fitted model")
    ax.axvspan(window[0] * tf, window[1] * tf, color="tab:green", alpha=0.12, label="fitted window")
    ax.set_xlabel(tlabel)
    ax.set_ylabel(label(quantity, unit))
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return fig


def metric_label(metric: str, system: UnitSystem) -> tuple[str, float]:
    """An axis label of a study metric (``chassis.max_displacement [mm]``) and its factor from SI."""
    unit, factor = convert(metric_unit(metric.rsplit(".", 1)[-1]), system)
    return label(metric, unit), factor


def parameter_label(path: str, unit: str, system: UnitSystem) -> tuple[str, float]:
    """An axis label of a study parameter and its factor from SI."""
    shown, factor = convert(unit, system)
    return label(path, shown), factor


def scatter(x: np.ndarray, y: np.ndarray, xlabel: tuple[str, float], ylabel: tuple[str, float], title: str) -> Figure:
    """One metric against one parameter (or another metric), a point per successful row."""
    fig, (ax,) = new_figure(1, height=4.5)
    ax.plot(x * xlabel[1], y * ylabel[1], ".", ms=3, alpha=0.6)
    ax.set_xlabel(xlabel[0])
    ax.set_ylabel(ylabel[0])
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    return fig


def histogram(y: np.ndarray, ylabel: tuple[str, float], title: str) -> Figure:
    """The distribution of one metric over the successful rows."""
    fig, (ax,) = new_figure(1, height=4.0)
    ax.hist(y * ylabel[1], bins=min(60, max(5, int(np.sqrt(max(y.size, 1))))), color="tab:blue", alpha=0.8)
    ax.set_xlabel(ylabel[0])
    ax.set_ylabel("rows [count]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    return fig


def tornado(local: dict[str, Any], ylabel: tuple[str, float], title: str) -> Figure:
    """One-at-a-time swings of a metric about its base value, largest first."""
    order: Sequence[str] = local["ranking"]
    base = (local.get("base") or 0.0) * ylabel[1]
    fig, (ax,) = new_figure(1, height=max(2.5, 0.5 * len(order) + 1.5))
    for i, p in enumerate(reversed(order)):
        r = local["parameters"][p]
        for key, colour in (("at_lower", "tab:blue"), ("at_upper", "tab:red")):
            if r[key] is not None:
                ax.barh(i, r[key] * ylabel[1] - base, left=base, color=colour, alpha=0.8)
    ax.axvline(base, color="k", lw=1.0)
    ax.set_yticks(range(len(order)), list(reversed(order)))
    ax.set_xlabel(ylabel[0] + " (blue: parameter at lower bound, red: at upper bound)")
    ax.set_title(title)
    ax.grid(True, axis="x", alpha=0.3)
    return fig


def sobol(indices: dict[str, Any], metric: str, title: str) -> Figure:
    """First-order and total Sobol indices of each parameter with their 95 % confidence half-widths."""
    paths = list(indices)
    fig, (ax,) = new_figure(1, height=max(2.5, 0.5 * len(paths) + 1.5))
    y = np.arange(len(paths))
    for offset, key, colour in ((-0.2, "S1", "tab:blue"), (0.2, "ST", "tab:orange")):
        vals = [indices[p][key] or 0.0 for p in paths]
        errs = [indices[p][f"{key}_conf"] or 0.0 for p in paths]
        ax.barh(y + offset, vals, height=0.4, xerr=errs, color=colour, label=key)
    ax.set_yticks(y, paths)
    ax.set_xlabel(f"Sobol index of {metric} [1]")
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(True, axis="x", alpha=0.3)
    return fig


def convergence(history: list[dict[str, Any]], title: str) -> Figure:
    """The optimiser's best score against its evaluations."""
    fig, (ax,) = new_figure(1, height=4.0)
    ev = [h["evaluations"] for h in history]
    best = [h["best_score"] if h["best_score"] is not None else np.nan for h in history]
    ax.plot(ev, best, "o-", ms=3)
    ax.set_xlabel("evaluations [count]")
    ax.set_ylabel("best score (objective, penalised) [objective's unit]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    return fig
