# SPDX-License-Identifier: BSD-3-Clause
"""A validated scenario as a solver run (model and output grid), and solver models back as scenarios."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any

import orjson

from solver import PAPER_ELEMENTS, Body, Contact, Element, LinearModel, Load, NonlinearModel, Pulse, make_pulse

from .schemas import Scenario, to_solver_element

Model = LinearModel | NonlinearModel
VEHICLE_BODIES = ("bumper_beam", "crash_box_left", "crash_box_right", "chassis")
#: which component's stiffness and damping each element of the four-mass vehicle takes, and from which side
VEHICLE_LINKS: dict[str, tuple[str, str | None]] = {
    "beam_box_left": ("bumper_beam", "left"),
    "beam_box_right": ("bumper_beam", "right"),
    "box_chassis_left": ("crash_box_left", None),
    "box_chassis_right": ("crash_box_right", None),
    "chassis_ground_left": ("chassis", "left"),
    "chassis_ground_right": ("chassis", "right"),
}


@dataclass(frozen=True)
class Run:
    """What the solver is asked: a model and its output grid ``0, h, ..., end_time`` [s]."""

    model: Model
    end_time: float
    output_interval: float


def canonical_hash(doc: dict[str, Any]) -> str:
    """SHA-256 of the physics of a normalised scenario document (defaults filled, name excluded)."""
    body = {k: v for k, v in doc.items() if k != "name"}
    return hashlib.sha256(orjson.dumps(body, option=orjson.OPT_SORT_KEYS)).hexdigest()


def link_value(component: Any, side: str | None, attribute: str) -> float:
    """A vehicle element's stiffness or damping: the side's override where given, else the component's."""
    over = getattr(component, side, None) if side else None
    value = getattr(over, attribute, None) if over is not None else None
    return float(getattr(component, attribute) if value is None else value)


def _pulse(scenario: Scenario) -> Pulse:
    imp = scenario.impact
    return make_pulse(
        imp.pulse,
        peak_force=imp.peak_force,
        duration=imp.duration,
        samples=[list(p) for p in imp.samples] if imp.samples else None,
    )


def _vehicle_model(scenario: Scenario) -> LinearModel:
    """The paper's four-mass model with the scenario's parameters."""
    v = scenario.vehicle
    assert v is not None
    vel = float(scenario.impact.initial_velocity)
    bodies = [Body(name, float(getattr(v, name).mass), 0.0, vel) for name in VEHICLE_BODIES]
    elements = []
    for name, (front, rear, _, _) in PAPER_ELEMENTS.items():
        component, side = VEHICLE_LINKS[name]
        part = getattr(v, component)
        elements.append(
            Element(name, front, rear, link_value(part, side, "stiffness"), link_value(part, side, "damping"))
        )
    return LinearModel(bodies, elements, [Load("bumper_beam", _pulse(scenario))])


def solver_model(scenario: Scenario) -> Model:
    """The solver model of a scenario: the four-mass vehicle, or its free topology.

    Linear elements under a force pulse give a :class:`~solver.LinearModel`; crush or contact laws, or a
    rigid-barrier impact, a :class:`~solver.NonlinearModel`. Raises ValueError where the solver refuses it.
    """
    imp = scenario.impact
    if scenario.model is None:
        return _vehicle_model(scenario)
    spec = scenario.model
    barrier = imp.kind == "rigid_barrier"
    vel = -float(imp.speed or 0.0) if barrier else float(imp.initial_velocity)
    bodies = [Body(b.name, float(b.mass), 0.0, vel) for b in spec.bodies]
    elements = [to_solver_element(e) for e in spec.elements]
    loads = [] if barrier else [Load(imp.body or spec.bodies[0].name, _pulse(scenario))]
    if not barrier and all(isinstance(e, Element) for e in elements):
        return LinearModel(bodies, elements, loads)
    return NonlinearModel(bodies, elements, loads, reference_body=imp.reference_body)


def build_run(scenario: Scenario) -> Run:
    """The solver run of a scenario."""
    sim = scenario.simulation
    return Run(solver_model(scenario), float(sim.end_time), float(sim.output_interval))


def spec_of(model: NonlinearModel) -> dict[str, Any]:
    """The scenario ``model`` block of a solver model (inverse of :func:`solver_model` for free models)."""
    elements: list[dict[str, Any]] = []
    for e in model.elements:
        base = {"name": e.name, "front": e.front, "rear": e.rear, "damping": e.damping}
        if isinstance(e, Element):
            elements.append(base | {"law": "linear", "stiffness": e.stiffness})
        elif isinstance(e, Contact):
            elements.append(base | {"law": "contact", "stiffness": e.stiffness, "gap": e.gap})
        else:
            ku: float | str = "rigid" if e.rigid_unloading else e.unloading_stiffness
            law: dict[str, Any] = {"law": "elastic_plastic", "unloading_stiffness": ku}
            if e.curve is not None:
                law["curve"] = [list(p) for p in e.curve]
            else:
                law |= {
                    "stiffness": e.stiffness,
                    "yield_force": e.yield_force,
                    "hardening_stiffness": e.hardening_stiffness,
                }
            elements.append(base | law)
    return {"bodies": [{"name": b.name, "mass": b.mass} for b in model.bodies], "elements": elements}


def barrier_scenario(
    name: str, model: NonlinearModel, speed: float, end_time: float, output_interval: float
) -> Scenario:
    """A rigid-barrier scenario of a solver model."""
    return Scenario.model_validate(
        {
            "name": name,
            "model": spec_of(model),
            "impact": {"kind": "rigid_barrier", "speed": speed, "reference_body": model.reference_body},
            "simulation": {"end_time": end_time, "output_interval": output_interval},
        }
    )
