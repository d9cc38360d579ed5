# SPDX-License-Identifier: BSD-3-Clause
"""Metrics of a solved run (nested for the resource, flat for the metrics table) and its stored channels."""

from __future__ import annotations

from typing import Any

import numpy as np

from solver import BODY_QUANTITIES, PEAK_KEYS, STATE_NAMES, EnergyHistory, HybridResult, LinearModel, SimulationResult

from .build import Model

ELEMENT_KEYS = tuple(f"{p}{q}" for q in ("force", "deformation") for p in ("max_", "t_max_", "min_", "t_min_")) + (
    "absorbed_energy",
    "dissipated_energy",
)
ENERGY_KEYS = (
    "external_work",
    "initial",
    "kinetic_final",
    "elastic_final",
    "dissipated_final",
    "max_external_work",
    "max_abs_residual",
)
IMPACT_KEYS = (
    "impact_speed",
    "time_of_contact",
    "dynamic_crush",
    "time_of_dynamic_crush",
    "time_of_separation",
    "rebound_velocity",
    "coefficient_of_restitution",
    "permanent_crush",
    "peak_deceleration",
    "time_of_peak_deceleration",
    "absorbed_energy",
    "time_of_absorbed_energy",
)
MAX_LISTED_EVENTS = 200
#: every metric key after ``<body|element|energy|impact>.``
METRIC_KEYS = frozenset(
    (
        *PEAK_KEYS,
        "settling_time",
        *ELEMENT_KEYS,
        "plastic_energy",
        "permanent_set",
        *ENERGY_KEYS,
        "plastic_final",
        *IMPACT_KEYS,
    )
)


def metrics_of(res: SimulationResult | HybridResult) -> dict[str, dict[str, Any]]:
    """Nested metrics: per body, 'elements' and 'energy'; crush models add 'impact' and 'events'."""
    pk, en = res.peaks, res.energy
    out: dict[str, dict[str, Any]] = {}
    for b in res.body_names:
        m: dict[str, Any] = dict(pk.body(b))
        m["settling_time"] = pk.settling_time[b]
        out[b] = m
    elements: dict[str, Any] = {}
    for e in res.element_names:
        em: dict[str, Any] = {}
        for q in ("force", "deformation"):
            hi, lo = pk.max[f"{e}.{q}"], pk.min[f"{e}.{q}"]
            em.update({f"max_{q}": hi.value, f"t_max_{q}": hi.time, f"min_{q}": lo.value, f"t_min_{q}": lo.time})
        em["absorbed_energy"] = pk.absorbed_energy[e]
        em["dissipated_energy"] = pk.dissipated_energy[e]
        assert tuple(em) == ELEMENT_KEYS
        if isinstance(res, HybridResult):
            em["plastic_energy"] = pk.plastic_energy[e]
            em["permanent_set"] = pk.permanent_set.get(e)
            em["final_state"] = STATE_NAMES[int(res.state[res.element_names.index(e), -1])]
        elements[e] = em
    out["elements"] = elements
    work = float(en.external_work[-1])
    out["energy"] = {
        "external_work": work,
        "initial": en.initial,
        "kinetic_final": float(en.kinetic[-1]),
        "elastic_final": float(en.elastic_total[-1]),
        "dissipated_final": float(en.dissipated_total[-1]),
        "max_external_work": pk.max_external_work.value if pk.max_external_work else float(np.max(en.external_work)),
        "max_abs_residual": float(np.max(np.abs(en.residual))),
    }
    assert tuple(out["energy"]) == ENERGY_KEYS
    if isinstance(res, HybridResult):
        out["energy"]["plastic_final"] = float(en.plastic_total[-1])
        im = res.impact
        if im is not None:
            out["impact"] = {k: getattr(im, k) for k in IMPACT_KEYS} | {
                "absorbed_energy_by_element": im.absorbed_energy_by_element,
                "reference_body": im.reference_body,
            }
        out["events"] = {
            "count": len(res.events),
            "first": [
                {
                    "time": ev.time,
                    "element": ev.element,
                    "from": ev.before,
                    "to": ev.after,
                    "kind": ev.kind,
                    "segment": ev.segment,
                }
                for ev in res.events[:MAX_LISTED_EVENTS]
            ],
        }
    return out


def flat_metrics(metrics: dict[str, dict[str, Any]]) -> dict[str, float]:
    """``<body>.<key>``, ``<element>.<key>``, ``energy.<key>`` and ``impact.<key>`` numbers for the metrics table."""
    flat: dict[str, float] = {}

    def num(x: Any) -> bool:
        return isinstance(x, int | float) and not isinstance(x, bool)

    for group, values in metrics.items():
        if group == "elements":
            for e, em in values.items():
                flat.update({f"{e}.{k}": float(x) for k, x in em.items() if num(x)})
        elif group != "events":
            flat.update({f"{group}.{k}": float(x) for k, x in values.items() if num(x)})
    return flat


def stored_channels(res: SimulationResult | HybridResult) -> dict[str, np.ndarray]:
    """The independent histories: body kinematics, per-damper dissipation and external work (crush models: all)."""
    if isinstance(res, HybridResult):
        return res.channels
    out = {f"{b}.{q}": getattr(res, q)[i] for q in BODY_QUANTITIES for i, b in enumerate(res.body_names)}
    en = res.energy
    out.update({f"energy.dissipated.{e}": en.dissipated[e] for e in res.element_names})
    out["energy.external_work"] = en.external_work
    return out


def derivation_of(model: Model) -> dict[str, Any] | None:
    """What :func:`expand_channels` needs besides the stored channels (None: every channel is stored)."""
    if not isinstance(model, LinearModel):
        return None
    return {
        "bodies": list(model.body_names),
        "elements": list(model.element_names),
        "D": model.D.tolist(),
        "stiffness": model.stiffnesses.tolist(),
        "damping": model.dampings.tolist(),
        "masses": model.masses.tolist(),
        "initial_energy": model.initial_energy,
    }


def expand_channels(stored: dict[str, np.ndarray], derivation: dict[str, Any] | None) -> dict[str, np.ndarray]:
    """Every channel of the run, the element and energy channels derived from the stored ones (the same arithmetic
    as :attr:`solver.SimulationResult.channels`)."""
    if derivation is None:
        return stored
    bodies, elements = derivation["bodies"], derivation["elements"]
    D = np.asarray(derivation["D"], dtype=float).reshape(len(elements), len(bodies))
    k, c = np.asarray(derivation["stiffness"], dtype=float), np.asarray(derivation["damping"], dtype=float)
    X = np.vstack([stored[f"{b}.displacement"] for b in bodies])
    V = np.vstack([stored[f"{b}.velocity"] for b in bodies])
    deformation = D @ X
    force = k[:, None] * deformation + c[:, None] * (D @ V)
    out = {f"{b}.{q}": stored[f"{b}.{q}"] for q in BODY_QUANTITIES for b in bodies}
    out.update({f"{e}.deformation": deformation[j] for j, e in enumerate(elements)})
    out.update({f"{e}.force": force[j] for j, e in enumerate(elements)})
    energy = EnergyHistory(
        kinetic=0.5 * np.asarray(derivation["masses"], dtype=float) @ V**2,
        elastic={e: 0.5 * k[j] * deformation[j] ** 2 for j, e in enumerate(elements)},
        dissipated={e: stored[f"energy.dissipated.{e}"] for e in elements},
        external_work=stored["energy.external_work"],
        initial=float(derivation["initial_energy"]),
    )
    out.update({f"energy.{name}": v for name, v in energy.as_channels().items()})
    return out
