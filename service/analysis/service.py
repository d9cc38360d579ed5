# SPDX-License-Identifier: BSD-3-Clause
"""Modal analysis of a scenario's linear model (nothing is simulated)."""

from __future__ import annotations

import math
from typing import Any

from solver import NonlinearModel, modal_analysis

from ..simulations.build import solver_model
from ..simulations.schemas import Scenario


def modal_of(scenario: Scenario) -> dict[str, Any]:
    """Modes and poles of the scenario's model; ValueError for models without fixed modes."""
    model = solver_model(scenario)
    if isinstance(model, NonlinearModel):
        raise ValueError("modal analysis needs a linear model (crush and contact laws have no fixed modes)")
    m = modal_analysis(model)
    modes = [
        {
            "frequency_hz": float(f),
            "damping_ratio": float(z) if math.isfinite(z) else 1e308,
            "shape": {b: float(m.mode_shapes[i, j]) for i, b in enumerate(m.body_names)},
        }
        for j, (f, z) in enumerate(zip(m.frequencies_hz, m.damping_ratios, strict=True))
    ]
    poles = [
        {"real": float(p.real), "imag": float(p.imag), "frequency_hz": float(f), "damping_ratio": float(z)}
        for p, f, z in zip(m.poles, m.pole_frequencies_hz, m.pole_damping_ratios, strict=True)
    ]
    return {"modes": modes, "poles": poles}
