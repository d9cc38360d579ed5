# SPDX-License-Identifier: BSD-3-Clause
"""The scenario a calibration fits: its base document, the body compared with the pulse, the parameters."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..kit.problems import field_problem
from ..presets.catalog import PRESETS
from ..simulations.build import solver_model
from ..simulations.parameters import Parameter, UnknownParameter, lookup, parameters, path_problem, value_of
from ..simulations.schemas import Scenario
from .schemas import CalibrationRequest


def base_document(req: CalibrationRequest, impact_speed: float) -> dict[str, Any]:
    """The scenario document being fitted (a preset or the request's), at the pulse's impact speed."""
    sc = PRESETS[req.preset].scenario if req.preset is not None else req.scenario
    assert sc is not None
    doc = sc.model_dump(mode="json")
    if req.match_impact_speed and doc["impact"]["kind"] == "rigid_barrier":
        doc["impact"]["speed"] = impact_speed
    return doc


def body_of(req: CalibrationRequest, scenario: Scenario) -> str:
    """The model body compared with the pulse: the request's, else the impact reference body, else chassis."""
    names = list(solver_model(scenario).body_names)
    body = req.body or scenario.impact.reference_body
    if body is None:
        body = "chassis" if "chassis" in names else names[-1]
    return body


def start_values(req: CalibrationRequest, doc: dict[str, Any], params: list[Parameter]) -> list[float]:
    """Each parameter's start: the request's ``initial``, else the scenario's value clipped to the bounds."""
    return [
        p.initial if p.initial is not None else float(np.clip(value_of(doc, q), p.lower, p.upper))
        for p, q in zip(req.parameters, params, strict=True)
    ]


def fitted_parameters(req: CalibrationRequest, scenario: Scenario) -> list[Parameter]:
    """The map's parameter of each fitted path; 422s for unknown paths and bounds outside a field's range."""
    table = parameters(scenario)
    out = []
    for i, p in enumerate(req.parameters):
        try:
            q = lookup(scenario, p.path, table)
        except UnknownParameter as exc:
            raise path_problem(f"/parameters/{i}/path", exc) from None
        for label in ("lower", "upper", "initial"):
            v = getattr(p, label)
            if v is not None and not q.bounds.contains(v):
                raise field_problem(
                    f"/parameters/{i}/{label}",
                    f"{p.path} = {v:g} is outside its range [{q.bounds.lower:g}, {q.bounds.upper:g}] {q.unit}",
                    "out_of_range",
                )
        out.append(q)
    return out
