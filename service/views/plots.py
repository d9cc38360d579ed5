# SPDX-License-Identifier: BSD-3-Clause
"""Figures of simulations with matplotlib's headless Agg backend: kinematics, element loops, energy, channels,
and runs overlaid; rendered to PNG or SVG (text kept as text, so axis labels can be read back)."""

from __future__ import annotations

import io
import threading
from collections.abc import Sequence
from typing import Literal

import matplotlib

matplotlib.use("Agg")
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from .units import UnitSystem, channel_unit, convert, label, scale_array

Format = Literal["png", "svg"]
MEDIA = {"png": "image/png", "svg": "image/svg+xml"}
matplotlib.rcParams.update({"svg.fonttype": "none", "svg.hashsalt": "crashlpm", "path.simplify": True})
QUANTITIES = ("displacement", "velocity", "acceleration")
Series = dict[str, np.ndarray]


def render(fig: Figure, fmt: Format) -> bytes:
    """The figure as PNG (fast zlib level) or SVG bytes."""
    buf = io.BytesIO()
    if fmt == "png":
        fig.savefig(buf, format="png", dpi=fig.dpi, pil_kwargs={"compress_level": 1})
    else:
        fig.savefig(buf, format="svg", metadata={"Date": None})
    return buf.getvalue()


def new_figure(rows: int = 1, cols: int = 1, *, width: float = 8.0, height: float = 3.0) -> tuple[Figure, list[Axes]]:
    """A figure of ``rows`` x ``cols`` axes (flattened), not attached to pyplot's global state."""
    fig = Figure(figsize=(width, height * rows), dpi=90, layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    return fig, [ax for row in axes for ax in row]


_REUSED = threading.local()


def panels(rows: int) -> tuple[Figure, list[Axes]]:
    """A figure of ``rows`` stacked time-history panels, kept per thread and emptied for reuse.

    Creating a figure's axes, ticks and layout costs about twice its drawing; the panels' artists are removed,
    their labels and colour cycle reset, so a reused figure draws exactly what a new one would.
    """
    cache: dict[int, tuple[Figure, list[Axes]]] = _REUSED.__dict__.setdefault("panels", {})
    if rows not in cache:
        height = 3.0 * rows
        fig = Figure(figsize=(8.0, height), dpi=90)
        fig.subplots_adjust(left=0.11, right=0.97, bottom=0.5 / height, top=1 - 0.35 / height, hspace=0.35)
        cache[rows] = (fig, [row[0] for row in fig.subplots(rows, 1, squeeze=False)])
    fig, axes = cache[rows]
    for ax in axes:
        for artist in [*ax.lines, *ax.collections, *ax.patches, *ax.texts]:
            artist.remove()
        if ax.legend_ is not None:
            ax.legend_.remove()
        ax.set_title("")
        ax.set_xlabel("")
        ax.set_ylabel("")
        ax.set_prop_cycle(None)
    return fig, axes


def _rescale(axes: Sequence[Axes]) -> None:
    """Axis limits from the artists now on each panel (a reused panel keeps no old data limits)."""
    for ax in axes:
        ax.relim()
        ax.autoscale_view()


def time_axis(t: np.ndarray, system: UnitSystem) -> tuple[np.ndarray, str]:
    """Time values and their axis label in ``system``."""
    shown, unit = scale_array(t, "s", system)
    return shown, label("time", unit)


def kinematics(t: np.ndarray, data: Series, bodies: Sequence[str], system: UnitSystem, title: str) -> Figure:
    """Displacement, velocity and acceleration of ``bodies`` against time, one panel each (the paper's Figs 7-9)."""
    fig, axes = panels(3)
    tt, tlabel = time_axis(t, system)
    for ax, q in zip(axes, QUANTITIES, strict=True):
        unit = ""
        for b in bodies:
            y, unit = scale_array(data[f"{b}.{q}"], channel_unit(f"{b}.{q}"), system)
            ax.plot(tt, y, lw=1.2, label=b)
        ax.set_ylabel(label(q, unit))
        ax.grid(True, alpha=0.3)
        if len(bodies) > 1:
            ax.legend(fontsize=8, loc="best")
    _rescale(axes)
    axes[-1].set_xlabel(tlabel)
    axes[0].set_title(title)
    return fig


def channels(t: np.ndarray, data: Series, names: Sequence[str], system: UnitSystem, title: str) -> Figure:
    """The named channels against time, one panel per unit."""
    groups: dict[str, list[str]] = {}
    for n in names:
        groups.setdefault(channel_unit(n), []).append(n)
    fig, axes = panels(len(groups))
    tt, tlabel = time_axis(t, system)
    for ax, (unit, members) in zip(axes, groups.items(), strict=True):
        shown, factor = convert(unit, system)
        for n in members:
            ax.plot(tt, data[n] * factor, lw=1.2, label=n)
        ax.set_ylabel(label(", ".join(m.rsplit(".", 1)[-1] for m in members[:3]), shown))
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    _rescale(axes)
    axes[-1].set_xlabel(tlabel)
    axes[0].set_title(title)
    return fig


def elements(t: np.ndarray, data: Series, names: Sequence[str], system: UnitSystem, title: str) -> Figure:
    """Force against deformation of each element (its loop); beside it, its state over time where it has one."""
    with_state = [n for n in names if f"{n}.state" in data]
    fig, axes = new_figure(1, 2 if with_state else 1, width=6.0 if with_state else 8.0, height=4.0)
    ax = axes[0]
    d_unit = f_unit = ""
    for n in names:
        d, d_unit = scale_array(data[f"{n}.deformation"], "m", system)
        f, f_unit = scale_array(data[f"{n}.force"], "N", system)
        ax.plot(d, f, lw=1.2, label=n)
    ax.set_xlabel(label("deformation", d_unit))
    ax.set_ylabel(label("force", f_unit))
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    if with_state:
        _state_bands(axes[1], t, data, with_state, system)
    return fig


STATE_NAMES = ("open", "elastic", "plastic", "unloading", "locked")


def _state_bands(ax: Axes, t: np.ndarray, data: Series, names: Sequence[str], system: UnitSystem) -> None:
    """One horizontal band per element, coloured by its state code (0 open ... 4 locked) over time."""
    tt, tlabel = time_axis(t, system)
    colours = ("#d9d9d9", "#4c9be8", "#e8574c", "#f2b84b", "#6a4ce8")
    for row, n in enumerate(names):
        s = data[f"{n}.state"].astype(int)
        cuts = np.flatnonzero(np.diff(s)) + 1
        starts = np.concatenate(([0], cuts))
        ends = np.concatenate((cuts, [s.size - 1]))
        for a, b in zip(starts, ends, strict=True):
            code = int(s[a]) if 0 <= s[a] < len(colours) else 0
            ax.broken_barh([(tt[a], tt[b] - tt[a])], (row - 0.4, 0.8), facecolors=colours[code])
    ax.set_yticks(range(len(names)), list(names))
    ax.set_xlabel(tlabel)
    legend = ", ".join(f"{i} {s}" for i, s in enumerate(STATE_NAMES))
    ax.set_title("state: " + legend.replace(", 3", ",\n3"), fontsize=8)


def energy(t: np.ndarray, data: Series, system: UnitSystem, title: str) -> Figure:
    """Kinetic, elastic and dissipated energy stacked against the work put in, and the balance residual below."""
    fig, (top, bottom) = new_figure(2)
    tt, tlabel = time_axis(t, system)
    unit, factor = convert("J", system)
    terms = [k for k in ("kinetic", "elastic", "dissipated") if f"energy.{k}" in data]
    top.stackplot(tt, *[data[f"energy.{k}"] * factor for k in terms], labels=terms, alpha=0.8)
    supplied = data["energy.external_work"] + (data["energy.kinetic"][0] + data["energy.elastic"][0])
    top.plot(tt, supplied * factor, "k--", lw=1.2, label="initial + external work")
    top.set_ylabel(label("energy", unit))
    top.set_title(title)
    top.legend(fontsize=8, loc="best")
    top.grid(True, alpha=0.3)
    bottom.plot(tt, data["energy.residual"] * factor, lw=1.0, color="tab:red")
    bottom.set_ylabel(label("balance residual", unit))
    bottom.set_xlabel(tlabel)
    bottom.grid(True, alpha=0.3)
    return fig


def compare(
    runs: Sequence[tuple[str, np.ndarray, Series]],
    names: Sequence[str],
    system: UnitSystem,
    measured: tuple[str, np.ndarray, np.ndarray] | None = None,
) -> Figure:
    """The same channels of several runs overlaid on shared axes; a measured acceleration joins its panel."""
    fig, axes = new_figure(len(names))
    for ax, n in zip(axes, names, strict=True):
        unit = channel_unit(n)
        shown, factor = convert(unit, system)
        for run_label, t, data in runs:
            tt, tlabel = time_axis(t, system)
            ax.plot(tt, data[n] * factor, lw=1.2, label=run_label)
        if measured is not None and n.endswith(".acceleration"):
            m_label, mt, ma = measured
            mtt, tlabel = time_axis(mt, system)
            ax.plot(mtt, ma * factor, lw=1.0, color="k", alpha=0.6, label=m_label)
        ax.set_ylabel(label(n, shown))
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    axes[-1].set_xlabel(time_axis(np.zeros(1), system)[1])
    return fig
