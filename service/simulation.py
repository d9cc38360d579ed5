"""Scenario to solver model, the worker entry point and the history codec (no web or database code)."""

from __future__ import annotations

import hashlib
import json
import math
import os
from typing import Any

import numpy as np
import zstandard

from solver import (
    BODY_QUANTITIES,
    PAPER_ELEMENTS,
    PEAK_KEYS,
    STATE_NAMES,
    Body,
    Contact,
    Element,
    EnergyHistory,
    HybridResult,
    LinearModel,
    Load,
    NonlinearModel,
    Pulse,
    SimulationResult,
    make_pulse,
    modal_analysis,
    simulate,
)

from .schemas import Scenario, to_solver_element

CODEC = "zstd+shuffle8/f8le"
ELEMENT_KEYS = tuple(f"{p}{q}" for q in ("force", "deformation") for p in ("max_", "t_max_", "min_", "t_min_")) + (
    "absorbed_energy", "dissipated_energy")
ENERGY_KEYS = ("external_work", "initial", "kinetic_final", "elastic_final", "dissipated_final",
               "max_external_work", "max_abs_residual")
IMPACT_KEYS = ("impact_speed", "time_of_contact", "dynamic_crush", "time_of_dynamic_crush", "time_of_separation",
               "rebound_velocity", "coefficient_of_restitution")
MAX_LISTED_EVENTS = 200
#: every metric key after ``<body|element|energy|impact>.``
METRIC_KEYS = frozenset((*PEAK_KEYS, "settling_time", *ELEMENT_KEYS, "plastic_energy", "permanent_set",
                         *ENERGY_KEYS, "plastic_final", *IMPACT_KEYS))


def canonical_hash(scenario: Scenario) -> str:
    """SHA-256 of the physics of a scenario (defaults filled, name excluded)."""
    body = scenario.model_dump(mode="json", exclude={"name"})
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _side(component: Any, side: str) -> tuple[float, float]:
    over = getattr(component, side, None)
    k = over.stiffness if over is not None and over.stiffness is not None else component.stiffness
    c = over.damping if over is not None and over.damping is not None else component.damping
    return float(k), float(c)


def _pulse(scenario: Scenario) -> Pulse:
    imp = scenario.impact
    return make_pulse(imp.pulse, peak_force=imp.peak_force, duration=imp.duration,
                      samples=[list(p) for p in imp.samples] if imp.samples else None)


def scenario_model(scenario: Scenario) -> LinearModel | NonlinearModel:
    """The solver model of a scenario: the four-mass vehicle, or its free topology.

    Linear elements under a force pulse give a :class:`LinearModel`; crush or contact laws, or a
    rigid-barrier impact, a :class:`NonlinearModel`.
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


def _vehicle_model(scenario: Scenario) -> LinearModel:
    """The paper's four-mass model with the scenario's parameters."""
    v, imp = scenario.vehicle, scenario.impact
    assert v is not None
    vel = float(imp.initial_velocity)
    bodies = [Body(name, float(getattr(v, name).mass), 0.0, vel)
              for name in ("bumper_beam", "crash_box_left", "crash_box_right", "chassis")]
    values = {
        "beam_box_left": _side(v.bumper_beam, "left"), "beam_box_right": _side(v.bumper_beam, "right"),
        "box_chassis_left": (v.crash_box_left.stiffness, v.crash_box_left.damping),
        "box_chassis_right": (v.crash_box_right.stiffness, v.crash_box_right.damping),
        "chassis_ground_left": _side(v.chassis, "left"), "chassis_ground_right": _side(v.chassis, "right"),
    }
    elements = [Element(name, front, rear, *values[name]) for name, (front, rear, _, _) in PAPER_ELEMENTS.items()]
    return LinearModel(bodies, elements, [Load("bumper_beam", _pulse(scenario))])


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
        "external_work": work, "initial": en.initial, "kinetic_final": float(en.kinetic[-1]),
        "elastic_final": float(en.elastic_total[-1]), "dissipated_final": float(en.dissipated_total[-1]),
        "max_external_work": float(np.max(en.external_work)),
        "max_abs_residual": float(np.max(np.abs(en.residual))),
    }
    assert tuple(out["energy"]) == ENERGY_KEYS
    if isinstance(res, HybridResult):
        out["energy"]["plastic_final"] = float(en.plastic_total[-1])
        im = res.impact
        if im is not None:
            out["impact"] = {k: getattr(im, k) for k in IMPACT_KEYS} | {"reference_body": im.reference_body}
        out["events"] = {"count": len(res.events), "first": [
            {"time": float(t), "element": e, "from": a, "to": b} for t, e, a, b in res.events[:MAX_LISTED_EVENTS]]}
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


def pack(channels: dict[str, np.ndarray]) -> tuple[list[str], bytes]:
    """Channels (equal length) as one byte-shuffled, zstd-compressed float64 matrix."""
    names = list(channels)
    X = np.ascontiguousarray(np.vstack([channels[k] for k in names]), dtype="<f8")
    shuffled = np.ascontiguousarray(X.view(np.uint8).reshape(-1, 8).T)
    return names, zstandard.ZstdCompressor(level=1).compress(shuffled.tobytes())


def unpack(data: bytes, n_channels: int, n_samples: int) -> np.ndarray:
    """Inverse of :func:`pack`: array (n_channels, n_samples)."""
    raw = np.frombuffer(zstandard.ZstdDecompressor().decompress(data), dtype=np.uint8)
    return np.ascontiguousarray(raw.reshape(8, -1).T).view("<f8").reshape(n_channels, n_samples)


def stored_channels(res: SimulationResult | HybridResult) -> dict[str, np.ndarray]:
    """The independent histories: body kinematics, per-damper dissipation and external work (crush models: all)."""
    if isinstance(res, HybridResult):
        return res.channels
    out = {f"{b}.{q}": getattr(res, q)[i] for q in BODY_QUANTITIES for i, b in enumerate(res.body_names)}
    en = res.energy
    out.update({f"energy.dissipated.{e}": en.dissipated[e] for e in res.element_names})
    out["energy.external_work"] = en.external_work
    return out


def expand_channels(model: LinearModel | NonlinearModel, stored: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Every channel of :attr:`SimulationResult.channels`, derived from the stored ones with the same arithmetic."""
    if isinstance(model, NonlinearModel):
        return stored
    bodies, elements = model.body_names, model.element_names
    X = np.vstack([stored[f"{b}.displacement"] for b in bodies])
    V = np.vstack([stored[f"{b}.velocity"] for b in bodies])
    k = model.stiffnesses
    deformation = model.element_deformation(X)
    force = model.element_force(X, V)
    out = {f"{b}.{q}": stored[f"{b}.{q}"] for q in BODY_QUANTITIES for b in bodies}
    out.update({f"{e}.deformation": deformation[j] for j, e in enumerate(elements)})
    out.update({f"{e}.force": force[j] for j, e in enumerate(elements)})
    masses = np.diag(model.M)
    energy = EnergyHistory(
        kinetic=0.5 * masses @ V**2,
        elastic={e: 0.5 * k[j] * deformation[j] ** 2 for j, e in enumerate(elements)},
        dissipated={e: stored[f"energy.dissipated.{e}"] for e in elements},
        external_work=stored["energy.external_work"],
        initial=model.initial_energy)
    out.update({f"energy.{name}": v for name, v in energy.as_channels().items()})
    return out


def run_scenario(scenario_json: dict[str, Any]) -> dict[str, Any]:
    """Worker entry point: solve one scenario; returns results or a problem (never raises for a bad solve)."""
    scenario = Scenario.model_validate(scenario_json)
    model = scenario_model(scenario)
    res = simulate(model, scenario.simulation.end_time, scenario.simulation.output_interval)
    if not res.success:
        return {"ok": False, "pid": os.getpid(),
                "problem": {"type": "https://crashlpm.dev/problems/solver-failed", "title": "Solver failed",
                            "status": 422, "detail": res.message}}
    metrics = metrics_of(res)
    channels = stored_channels(res)
    if not all(np.all(np.isfinite(v)) for v in channels.values()) or not all(
            x is None or math.isfinite(x) for x in flat_metrics(metrics).values()):
        return {"ok": False, "pid": os.getpid(),
                "problem": {"type": "https://crashlpm.dev/problems/solver-failed", "title": "Solver failed",
                            "status": 422, "detail": "the response is not finite"}}
    names, data = pack(channels)
    return {"ok": True, "pid": os.getpid(), "metrics": metrics, "flat": flat_metrics(metrics),
            "history": {"n_samples": int(res.t.size), "output_interval": scenario.simulation.output_interval,
                        "channels": names, "codec": CODEC, "data": data}}


def modal_of(scenario: Scenario) -> dict[str, Any]:
    """Modes and poles of the scenario's model (linear models only)."""
    model = scenario_model(scenario)
    if isinstance(model, NonlinearModel):
        raise ValueError("modal analysis needs a linear model (crush and contact laws have no fixed modes)")
    m = modal_analysis(model)
    modes = [{"frequency_hz": float(f), "damping_ratio": float(z) if math.isfinite(z) else 1e308,
              "shape": {b: float(m.mode_shapes[i, j]) for i, b in enumerate(m.body_names)}}
             for j, (f, z) in enumerate(zip(m.frequencies_hz, m.damping_ratios, strict=True))]
    poles = [{"real": float(p.real), "imag": float(p.imag), "frequency_hz": float(f), "damping_ratio": float(z)}
             for p, f, z in zip(m.poles, m.pole_frequencies_hz, m.pole_damping_ratios, strict=True)]
    return {"modes": modes, "poles": poles}


def warm_up() -> None:
    """Import and exercise the numerics once in a fresh worker."""
    run_scenario(Scenario(simulation={"end_time": 0.05, "output_interval": 0.001}).model_dump(mode="json"))


def spec_of(model: NonlinearModel) -> dict[str, Any]:
    """The scenario ``model`` block of a solver model (inverse of :func:`scenario_model` for free models)."""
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
                law |= {"stiffness": e.stiffness, "yield_force": e.yield_force,
                        "hardening_stiffness": e.hardening_stiffness}
            elements.append(base | law)
    return {"bodies": [{"name": b.name, "mass": b.mass} for b in model.bodies], "elements": elements}


def barrier_scenario(name: str, model: NonlinearModel, speed: float, end_time: float,
                     output_interval: float) -> Scenario:
    """A rigid-barrier scenario of a solver model."""
    return Scenario.model_validate({
        "name": name, "model": spec_of(model),
        "impact": {"kind": "rigid_barrier", "speed": speed, "reference_body": model.reference_body},
        "simulation": {"end_time": end_time, "output_interval": output_interval}})
