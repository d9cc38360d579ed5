# SPDX-License-Identifier: BSD-3-Clause
"""The public entry point :func:`simulate`: validates the grid and dispatches by model type through ``METHODS``."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, overload

from .events import simulate_events
from .laws import NonlinearModel
from .linear import simulate_linear
from .model import LinearModel
from .results import HybridResult, SimulationResult

#: The solver of each model type, ``solver(model, end_time, output_interval, *, max_samples)``.
METHODS: dict[type, Callable[..., Any]] = {LinearModel: simulate_linear, NonlinearModel: simulate_events}


@overload
def simulate(
    model: LinearModel, end_time: float = ..., output_interval: float = ..., *, max_samples: int = ...
) -> SimulationResult: ...
@overload
def simulate(
    model: NonlinearModel, end_time: float = ..., output_interval: float = ..., *, max_samples: int = ...
) -> HybridResult: ...


def simulate(
    model: LinearModel | NonlinearModel,
    end_time: float = 2.0,
    output_interval: float = 1e-3,
    *,
    max_samples: int = 10_000_000,
) -> SimulationResult | HybridResult:
    """Exact response of a lumped model to its loads and initial conditions.

    A :class:`LinearModel` is propagated with matrix exponentials over the pulse pieces. A
    :class:`NonlinearModel` (crush and contact elements, a barrier) is piecewise linear: every
    switching event is located to rounding and the response continues exactly from it
    (a :class:`HybridResult`, with element states and impact metrics).

    Parameters
    ----------
    model : LinearModel or NonlinearModel
        Bodies, elements and loads.
    end_time : float
        Last time of the grid [s], > 0.
    output_interval : float
        Grid spacing h [s], 0 < h <= end_time.
    max_samples : int
        Refuse grids with more samples than this.

    Returns
    -------
    SimulationResult or HybridResult
        Time histories on ``0, h, ..., end_time``; ``peaks`` and ``energy`` are computed on access.

    Raises
    ------
    ValueError
        On invalid times or a grid larger than ``max_samples``.
    TypeError
        For a model of another type.

    Examples
    --------
    >>> from solver import paper_model, simulate
    >>> r = simulate(paper_model(), 2.0, 1e-3)
    >>> round(r.peaks.max["chassis.displacement"].value, 5)
    0.33708
    """
    end_time, h = float(end_time), float(output_interval)
    if not (math.isfinite(end_time) and end_time > 0):
        raise ValueError(f"end_time must be finite and > 0, got {end_time!r}")
    if not (math.isfinite(h) and 0 < h <= end_time):
        raise ValueError(f"output_interval must be finite, > 0 and <= end_time, got {h!r}")
    for kind, method in METHODS.items():
        if isinstance(model, kind):
            result: SimulationResult | HybridResult = method(model, end_time, h, max_samples=max_samples)
            return result
    raise TypeError(f"simulate needs a LinearModel or a NonlinearModel, got {type(model).__name__}")
