"""The paper's four-mass model (bumper beam, two crash boxes, chassis) as a preset."""

from __future__ import annotations

from ._model import GROUND, Body, Element, LinearModel, Load
from ._pulses import HalfSine, Pulse

#: Table 1 of the paper: masses [kg], stiffnesses [N/m], dampings [N s/m].
PAPER_PARAMETERS: dict[str, float] = {
    "M1": 2.0, "M2L": 0.3, "M2R": 0.3, "M3": 250.0,
    "k1L": 50_000.0, "k1R": 50_000.0, "B1L": 300.0, "B1R": 300.0,
    "k2L": 40_000.0, "k2R": 40_000.0, "B2L": 250.0, "B2R": 250.0,
    "k3L": 100_000.0, "k3R": 100_000.0, "B3L": 5_000.0, "B3R": 5_000.0,
}
#: The paper's pulse: 72 kN half-sine over 0.2 s on the bumper beam.
PAPER_PEAK_FORCE = 72_000.0
PAPER_DURATION = 0.2

#: Element name -> (front body, rear body, stiffness key, damping key).
PAPER_ELEMENTS: dict[str, tuple[str, str, str, str]] = {
    "beam_box_left": ("bumper_beam", "crash_box_left", "k1L", "B1L"),
    "beam_box_right": ("bumper_beam", "crash_box_right", "k1R", "B1R"),
    "box_chassis_left": ("crash_box_left", "chassis", "k2L", "B2L"),
    "box_chassis_right": ("crash_box_right", "chassis", "k2R", "B2R"),
    "chassis_ground_left": ("chassis", GROUND, "k3L", "B3L"),
    "chassis_ground_right": ("chassis", GROUND, "k3R", "B3R"),
}
PAPER_BODIES: dict[str, str] = {
    "bumper_beam": "M1", "crash_box_left": "M2L", "crash_box_right": "M2R", "chassis": "M3",
}


def paper_model(pulse: Pulse | None = None, *, initial_velocity: float = 0.0, **overrides: float) -> LinearModel:
    """The paper's four-mass model with the corrected equations of motion.

    Parameters
    ----------
    pulse : Pulse, optional
        Force on the bumper beam [N]; default the paper's 72 kN half-sine over 0.2 s.
    initial_velocity : float, optional
        Initial velocity of every body [m/s], positive rearward (default 0).
    **overrides : float
        Any of ``PAPER_PARAMETERS`` by its paper symbol (``k1L=60000``, ``M3=300``...).

    Returns
    -------
    LinearModel
        Bodies ``bumper_beam``, ``crash_box_left``, ``crash_box_right``, ``chassis`` and the six
        elements of ``PAPER_ELEMENTS``.

    Examples
    --------
    >>> paper_model(k2L=45000.0).elements[2].stiffness
    45000.0
    """
    unknown = set(overrides) - set(PAPER_PARAMETERS)
    if unknown:
        raise ValueError(f"unknown paper parameters {sorted(unknown)}; expected {sorted(PAPER_PARAMETERS)}")
    p = {**PAPER_PARAMETERS, **overrides}
    bodies = [Body(name, p[key], 0.0, initial_velocity) for name, key in PAPER_BODIES.items()]
    elements = [Element(name, a, b, p[k], p[c]) for name, (a, b, k, c) in PAPER_ELEMENTS.items()]
    load = Load("bumper_beam", pulse if pulse is not None else HalfSine(PAPER_PEAK_FORCE, PAPER_DURATION))
    return LinearModel(bodies, elements, [load])
