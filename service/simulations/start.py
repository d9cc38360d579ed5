# SPDX-License-Identifier: BSD-3-Clause
"""The scenario a POST /v1/simulations asks for: its own, or a preset with overrides at dotted paths."""

from __future__ import annotations

from pydantic import ValidationError

from ..kit.problems import InvalidScenario, unknown_choice
from ..presets.catalog import PRESETS
from .parameters import UnknownParameter, lookup, parameters, set_values
from .schemas import Scenario, SimulationRequest


def _override_error(path: str, detail: str, code: str, **extra: object) -> InvalidScenario:
    pointer = "/overrides/" + path.replace("~", "~0").replace("/", "~1")
    return InvalidScenario(
        detail,
        errors=[
            {
                "source": "body",
                "pointer": pointer,
                "field": f"overrides.{path}",
                "detail": detail,
                "code": code,
                **extra,
            }
        ],
    )


def requested_scenario(req: SimulationRequest) -> Scenario:
    """The scenario to run; a preset's with each override set (422s name the unknown preset or path)."""
    if req.preset is None:
        return req.scenario()
    if req.preset not in PRESETS:
        raise unknown_choice(req.preset, sorted(PRESETS), what="preset", pointer="/preset", source="body")
    base = PRESETS[req.preset].scenario
    overrides = req.overrides or {}
    table = parameters(base)
    params = []
    for path in overrides:
        try:
            params.append(lookup(base, path, table))
        except UnknownParameter as exc:
            raise _override_error(
                path, str(exc), "unknown_path", choices=exc.choices, closest=exc.closest[0] if exc.closest else None
            ) from None
    for p, v in zip(params, overrides.values(), strict=True):
        if not p.bounds.contains(v):
            raise _override_error(
                p.path, f"{p.path} = {v:g} is outside [{p.bounds.lower:g}, {p.bounds.upper:g}] {p.unit}", "out_of_range"
            )
    doc = set_values(base.model_dump(mode="json"), params, list(overrides.values()))
    if "name" in req.model_fields_set:
        doc["name"] = req.name
    try:
        return Scenario.model_validate(doc)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(map(str, first["loc"]))
        raise _override_error(
            next(iter(overrides), ""), f"the overridden preset is not valid at {where}: {first['msg']}", "invalid"
        ) from None
