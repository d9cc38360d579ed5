# SPDX-License-Identifier: BSD-3-Clause
"""Warnings on scenarios that are valid but implausible (a unit slip, most often): the run goes on, and its
resource says where and why."""

from __future__ import annotations

from typing import Any

from ..kit.schemas import Advice

BUMPER_MASS = 100.0  # kg: a bumper beam weighs a few kg
BODY_MASS = 1e5  # kg: 100 t, heavier than any road vehicle
MASS_RATIO = 1e6  # heaviest to lightest body
CRASH_SPEED = 40.0  # m/s: 144 km/h, above any crash test


def _speed(value: float, pointer: str, what: str) -> Advice:
    return Advice(
        code="implausible_speed",
        pointer=pointer,
        message=f"{what} {value:g} m/s is {value * 3.6:g} km/h, faster than any crash test",
        hint=f"speeds are in m/s; if you meant {value:g} km/h, give {value / 3.6:.4g}",
    )


def _masses(doc: dict[str, Any]) -> list[tuple[str, float]]:
    """(pointer, mass [kg]) of every body of the scenario document."""
    if doc.get("model"):
        return [(f"/model/bodies/{i}/mass", float(b["mass"])) for i, b in enumerate(doc["model"]["bodies"])]
    vehicle = doc.get("vehicle") or {}
    return [(f"/vehicle/{name}/mass", float(part["mass"])) for name, part in vehicle.items() if "mass" in part]


def scenario_warnings(doc: dict[str, Any]) -> list[Advice]:
    """Implausible but valid values of a (normalised) scenario document."""
    out: list[Advice] = []
    masses = _masses(doc)
    for pointer, m in masses:
        if pointer == "/vehicle/bumper_beam/mass" and m > BUMPER_MASS:
            out.append(
                Advice(
                    code="implausible_mass",
                    pointer=pointer,
                    message=f"a bumper beam of {m:g} kg is far heavier than a real one (a few kg)",
                    hint="masses are in kg; grams typed as kilograms?",
                )
            )
        elif m > BODY_MASS:
            out.append(
                Advice(
                    code="implausible_mass",
                    pointer=pointer,
                    message=f"a body of {m:g} kg ({m / 1000:g} t) is heavier than any road vehicle",
                    hint="masses are in kg; grams typed as kilograms?",
                )
            )
    if len(masses) > 1:
        light = min(masses, key=lambda pm: pm[1])
        heavy = max(masses, key=lambda pm: pm[1])
        if heavy[1] > MASS_RATIO * light[1]:
            out.append(
                Advice(
                    code="mass_ratio",
                    pointer=light[0],
                    message=f"the heaviest body is {heavy[1] / light[1]:.3g} times the lightest ({heavy[0]})",
                    hint="check the units of both masses; such a ratio makes the model stiff and its light body "
                    "follows the heavy one",
                )
            )
    impact = doc.get("impact") or {}
    if impact.get("kind") == "rigid_barrier" and float(impact.get("speed") or 0.0) > CRASH_SPEED:
        out.append(_speed(float(impact["speed"]), "/impact/speed", "an impact speed of"))
    if abs(float(impact.get("initial_velocity") or 0.0)) > CRASH_SPEED:
        out.append(_speed(float(impact["initial_velocity"]), "/impact/initial_velocity", "an initial velocity of"))
    return out
