# SPDX-License-Identifier: BSD-3-Clause
"""The one map from scenario fields to solver parameters, used by simulations, studies and calibrations.

Every number of a scenario that a study or a calibration may vary has a dotted path (list items by name:
``model.elements.front_structure.stiffness``; an index such as ``model.bodies.0.mass`` names the same field), the
solver quantity it sets (:class:`Target`: a body's, an element's or the load's attribute, or the output grid), its
unit and its bounds (the schema's own, :mod:`service.simulations.schemas`). :func:`apply` sets values on a solver
run without building a scenario again, and :func:`batch_columns` says where a parameter lands in
:func:`solver.batch_peaks`' arrays.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from solver import BATCH_PULSES, Element, LinearModel, Load, NonlinearModel, Tabulated, make_pulse

from ..kit.problems import InvalidScenario, field_problem
from . import schemas as sch
from .build import VEHICLE_BODIES, VEHICLE_LINKS, Model, Run
from .schemas import Bounds, ContactSpec, ElasticPlasticSpec, LinearSpec, Scenario

TargetKind = Literal["body", "element", "load", "grid"]
Values = Sequence[float] | NDArray[np.float64]


@dataclass(frozen=True)
class Target:
    """One solver quantity a parameter sets: ``sign * value`` into ``attribute`` of a body, element or the load."""

    kind: TargetKind
    name: str  # body or element name; "" for the load and the grid
    attribute: str  # e.g. mass, stiffness, peak_force, end_time; curve.<i>.<0|1>, samples.<i>.<0|1>
    sign: float = 1.0


@dataclass(frozen=True)
class Parameter:
    """A scenario number: where it is in the document, what it sets in the solver, its unit and bounds."""

    path: str
    location: tuple[str | int, ...]  # keys into the scenario document
    bounds: Bounds
    targets: tuple[Target, ...]

    @property
    def unit(self) -> str:
        """SI unit of the value."""
        return self.bounds.unit

    @property
    def quantity(self) -> str:
        """The solver quantity it sets (``mass``, ``stiffness``, ``initial_velocity``...)."""
        return self.targets[0].attribute.split(".")[0]


def _component(v: sch.Vehicle, name: str) -> Iterator[Parameter]:
    part = getattr(v, name)
    yield Parameter(f"vehicle.{name}.mass", ("vehicle", name, "mass"), sch.MASS, (Target("body", name, "mass"),))
    links = [(el, side) for el, (comp, side) in VEHICLE_LINKS.items() if comp == name]
    for attr, bounds in (("stiffness", sch.STIFFNESS), ("damping", sch.DAMPING)):
        # a side with its own value keeps it: the component's value sets the other side only
        free = tuple(
            Target("element", el, attr)
            for el, side in links
            if side is None or getattr(getattr(part, side, None), attr, None) is None
        )
        if free:
            yield Parameter(f"vehicle.{name}.{attr}", ("vehicle", name, attr), bounds, free)
        for el, side in links:
            over = getattr(part, side, None) if side else None
            if side is not None and over is not None and getattr(over, attr) is not None:
                yield Parameter(
                    f"vehicle.{name}.{side}.{attr}",
                    ("vehicle", name, side, attr),
                    bounds,
                    (Target("element", el, attr),),
                )


def _element(i: int, e: LinearSpec | ElasticPlasticSpec | ContactSpec) -> Iterator[Parameter]:
    at = ("model", "elements", i)
    base = f"model.elements.{e.name}"

    def one(attr: str, bounds: Bounds) -> Parameter:
        return Parameter(f"{base}.{attr}", (*at, attr), bounds, (Target("element", e.name, attr),))

    yield one("damping", sch.DAMPING)
    if isinstance(e, LinearSpec | ContactSpec):
        yield one("stiffness", sch.STIFFNESS)
    if isinstance(e, ContactSpec):
        yield one("gap", sch.DEFORMATION)
    if isinstance(e, ElasticPlasticSpec):
        for attr, bounds in (
            ("stiffness", sch.POSITIVE_STIFFNESS),
            ("yield_force", sch.POSITIVE_FORCE),
            ("unloading_stiffness", sch.POSITIVE_STIFFNESS),
        ):
            if isinstance(getattr(e, attr), float | int):
                yield one(attr, bounds)
        if e.curve is None:
            yield one("hardening_stiffness", sch.STIFFNESS)
        for k in range(len(e.curve or ())):
            for j, bounds in enumerate((sch.DEFORMATION, sch.CRUSH_FORCE)):
                yield Parameter(
                    f"{base}.curve.{k}.{j}",
                    (*at, "curve", k, j),
                    bounds,
                    (Target("element", e.name, f"curve.{k}.{j}"),),
                )


def _impact(scenario: Scenario, bodies: Sequence[str]) -> Iterator[Parameter]:
    imp = scenario.impact
    if imp.kind == "rigid_barrier":
        yield Parameter(
            "impact.speed",
            ("impact", "speed"),
            sch.IMPACT_SPEED,
            tuple(Target("body", b, "initial_velocity", -1.0) for b in bodies),
        )
        return
    yield Parameter(
        "impact.initial_velocity",
        ("impact", "initial_velocity"),
        sch.SPEED,
        tuple(Target("body", b, "initial_velocity") for b in bodies),
    )
    if imp.pulse == "tabulated":
        for k in range(len(imp.samples or ())):
            for j, bounds in enumerate((sch.TIME, sch.FORCE)):
                yield Parameter(
                    f"impact.samples.{k}.{j}",
                    ("impact", "samples", k, j),
                    bounds,
                    (Target("load", "", f"samples.{k}.{j}"),),
                )
        return
    yield Parameter("impact.peak_force", ("impact", "peak_force"), sch.FORCE, (Target("load", "", "peak_force"),))
    yield Parameter("impact.duration", ("impact", "duration"), sch.DURATION, (Target("load", "", "duration"),))


def parameters(scenario: Scenario) -> dict[str, Parameter]:
    """Every number of ``scenario`` that can be set, by its dotted path."""
    out: list[Parameter] = []
    if scenario.model is None:
        assert scenario.vehicle is not None
        for name in VEHICLE_BODIES:
            out += _component(scenario.vehicle, name)
        bodies: Sequence[str] = VEHICLE_BODIES
    else:
        bodies = [b.name for b in scenario.model.bodies]
        out += [
            Parameter(
                f"model.bodies.{b.name}.mass",
                ("model", "bodies", i, "mass"),
                sch.MASS,
                (Target("body", b.name, "mass"),),
            )
            for i, b in enumerate(scenario.model.bodies)
        ]
        for i, e in enumerate(scenario.model.elements):
            out += _element(i, e)
    out += _impact(scenario, bodies)
    for attr in ("end_time", "output_interval"):
        out.append(Parameter(f"simulation.{attr}", ("simulation", attr), sch.DURATION, (Target("grid", "", attr),)))
    return {p.path: p for p in out}


def canonical_path(scenario: Scenario, path: str) -> str:
    """``path`` with list indices of bodies and elements replaced by their names."""
    parts = path.split(".")
    if scenario.model is not None and len(parts) > 2 and parts[0] == "model" and parts[2].isdigit():
        items = scenario.model.bodies if parts[1] == "bodies" else scenario.model.elements
        if parts[1] in ("bodies", "elements") and int(parts[2]) < len(items):
            parts[2] = items[int(parts[2])].name
    return ".".join(parts)


class UnknownParameter(KeyError):
    """A path that names no number of the scenario; ``choices`` are the valid paths, closest first."""

    def __init__(self, path: str, choices: list[str]) -> None:
        close = difflib.get_close_matches(path, choices, n=3, cutoff=0.5)
        hint = f"; did you mean {' or '.join(close)}?" if close else ""
        super().__init__(f"{path!r} is not a number of this scenario{hint}")
        self.path, self.closest, self.choices = path, close, choices

    def __str__(self) -> str:
        return str(self.args[0])


def path_problem(pointer: str, exc: UnknownParameter) -> InvalidScenario:
    """A 422 at ``pointer`` for an unknown path, naming the closest match and listing the valid paths."""
    closest = exc.closest[0] if exc.closest else None
    return field_problem(pointer, str(exc), "unknown_path", closest=closest, choices=exc.choices)


def lookup(scenario: Scenario, path: str, table: dict[str, Parameter] | None = None) -> Parameter:
    """The parameter at ``path``; raises :class:`UnknownParameter` with the closest valid paths."""
    table = table if table is not None else parameters(scenario)
    found = table.get(canonical_path(scenario, path))
    if found is None:
        raise UnknownParameter(path, sorted(table))
    return found


def value_of(doc: dict[str, Any], parameter: Parameter) -> float:
    """The parameter's value in a scenario document."""
    node: Any = doc
    for key in parameter.location:
        node = node[key]
    return float(node)


def set_values(doc: dict[str, Any], params: Sequence[Parameter], values: Values) -> dict[str, Any]:
    """A copy of the scenario document with the values written at the parameters' locations."""
    import copy

    out = copy.deepcopy(doc)
    for p, v in zip(params, values, strict=True):
        node: Any = out
        for key in p.location[:-1]:
            node = node[key]
        node[p.location[-1]] = float(v)
    return out


def apply(run: Run, params: Sequence[Parameter], values: Values) -> Run:
    """The run with the values set, built from the solver model directly (the solver checks each value)."""
    sets: dict[tuple[TargetKind, str], dict[str, float]] = {}
    for p, v in zip(params, values, strict=True):
        for t in p.targets:
            sets.setdefault((t.kind, t.name), {})[t.attribute] = t.sign * float(v)
    model = run.model
    bodies = [
        replace(b, **sets[("body", b.name)]) if ("body", b.name) in sets else b  # type: ignore[arg-type]
        for b in model.bodies
    ]
    elements = [
        _set_element(e, sets[("element", e.name)]) if ("element", e.name) in sets else e for e in model.elements
    ]
    loads = [_set_load(ld, sets[("load", "")]) if ("load", "") in sets else ld for ld in model.loads]
    grid = sets.get(("grid", ""), {})
    new: Model
    if isinstance(model, LinearModel):
        new = LinearModel(bodies, elements, loads)  # type: ignore[arg-type]
    else:
        new = NonlinearModel(bodies, elements, loads, reference_body=model.reference_body)
    return Run(new, grid.get("end_time", run.end_time), grid.get("output_interval", run.output_interval))


def _set_points(points: Sequence[Sequence[float]], changes: dict[str, float], prefix: str) -> list[list[float]]:
    """Points (a curve's or a tabulated pulse's) with the ``<prefix><i>.<j>`` changes applied."""
    out = [list(p) for p in points]
    for attr, v in changes.items():
        if attr.startswith(prefix):
            _, k, j = attr.split(".")
            out[int(k)][int(j)] = v
    return out


def _set_element(e: Any, changes: dict[str, float]) -> Any:
    plain: dict[str, Any] = {k: v for k, v in changes.items() if "." not in k}
    if any(k.startswith("curve.") for k in changes):
        plain["curve"] = tuple(map(tuple, _set_points(e.curve, changes, "curve.")))
    return replace(e, **plain)


def _set_load(ld: Load, changes: dict[str, float]) -> Load:
    pulse = ld.pulse
    if isinstance(pulse, Tabulated):
        points = _set_points(list(zip(pulse.times, pulse.forces, strict=True)), changes, "samples.")
        return Load(ld.body, make_pulse("tabulated", samples=points))
    return Load(ld.body, replace(pulse, **changes))  # type: ignore[type-var]


BATCH_ARRAYS = {
    ("body", "mass"): "masses",
    ("body", "initial_velocity"): "initial_velocity",
    ("element", "stiffness"): "stiffness",
    ("element", "damping"): "damping",
    ("load", "peak_force"): "peak_force",
    ("load", "duration"): "duration",
}


def batch_columns(model: Model, parameter: Parameter) -> list[tuple[str, int]] | None:
    """Where the parameter lands in :func:`solver.batch_peaks`' arrays (name, column); None if it has no place."""
    if not isinstance(model, LinearModel) or not model.loads:
        return None
    if any(ld.pulse.kind not in BATCH_PULSES for ld in model.loads):
        return None
    out = []
    for t in parameter.targets:
        array = BATCH_ARRAYS.get((t.kind, t.attribute))
        if array is None or t.sign != 1.0:
            return None
        if t.kind == "body":
            out.append((array, model.body_names.index(t.name)))
        elif t.kind == "element":
            j = model.element_names.index(t.name)
            if not isinstance(model.elements[j], Element):
                return None
            out.append((array, j))
        else:
            out += [(array, i) for i in range(len(model.loads) if array == "peak_force" else 1)]
    return out
