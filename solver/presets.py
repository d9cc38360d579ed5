# SPDX-License-Identifier: BSD-3-Clause
"""Preset models: the paper's four-mass model, the Camry of NHTSA test 10146, a four-mass barrier crash."""

from __future__ import annotations

from .laws import Contact, ElasticPlastic, NonlinearModel
from .model import BARRIER, GROUND, Body, Element, LinearModel, Load
from .pulses import HalfSine, Pulse

#: Table 1 of the paper: masses [kg], stiffnesses [N/m], dampings [N s/m].
PAPER_PARAMETERS: dict[str, float] = {
    "M1": 2.0,
    "M2L": 0.3,
    "M2R": 0.3,
    "M3": 250.0,
    "k1L": 50_000.0,
    "k1R": 50_000.0,
    "B1L": 300.0,
    "B1R": 300.0,
    "k2L": 40_000.0,
    "k2R": 40_000.0,
    "B2L": 250.0,
    "B2R": 250.0,
    "k3L": 100_000.0,
    "k3R": 100_000.0,
    "B3L": 5_000.0,
    "B3R": 5_000.0,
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
    "bumper_beam": "M1",
    "crash_box_left": "M2L",
    "crash_box_right": "M2R",
    "chassis": "M3",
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


#: NHTSA test 10146 (2018 Toyota Camry, 56 km/h full frontal rigid barrier): test mass [kg], impact speed
#: [m/s], and from the mean of channels 93/94 (rear-seat crossmember X, bias removed, CFC 60) the dynamic
#: crush [m] and the rebound velocity [m/s] at the end of barrier contact. docs/model.md has the derivation.
CAMRY_10146 = {"mass": 1719.0, "speed": 57.09 / 3.6, "dynamic_crush": 0.7460, "rebound_velocity": 2.606}


def sdof_stiffnesses(mass: float, speed: float, dynamic_crush: float, rebound_velocity: float) -> tuple[float, float]:
    """Loading and unloading stiffness [N/m] of a one-mass model that matches a test's crush and rebound.

    A mass ``m`` at ``v0`` on linear loading ``k`` crushes ``C = v0 sqrt(m/k)``; unloading along ``ku``
    returns ``e = sqrt(k/ku)`` of the speed. Hence ``k = m v0^2 / C^2`` and ``ku = k / e^2``.

    Examples
    --------
    >>> k, ku = sdof_stiffnesses(1000.0, 10.0, 0.5, 1.0)
    >>> round(k), round(ku)
    (400000, 40000000)
    """
    k = mass * speed**2 / dynamic_crush**2
    e = rebound_velocity / speed
    return k, k / e**2


def camry_sdof(speed: float | None = None) -> NonlinearModel:
    """``camry-2018-sdof``: the 1719 kg Camry of NHTSA test 10146 as one elastic-plastic mass on the barrier.

    Parameters
    ----------
    speed : float, optional
        Impact speed [m/s]; default the test's 15.86 m/s.

    Returns
    -------
    NonlinearModel
        Body ``vehicle``, element ``front_structure`` (barrier to vehicle), linear loading and unloading
        stiffnesses from :func:`sdof_stiffnesses` on the test's measured crush and rebound.
    """
    p = CAMRY_10146
    k, ku = sdof_stiffnesses(p["mass"], p["speed"], p["dynamic_crush"], p["rebound_velocity"])
    v = p["speed"] if speed is None else float(speed)
    return NonlinearModel(
        [Body("vehicle", p["mass"], 0.0, -v)],
        [ElasticPlastic("front_structure", BARRIER, "vehicle", stiffness=k, unloading_stiffness=ku)],
        reference_body="vehicle",
    )


#: ``barrier-four-mass`` masses [kg]: a mid-size car's chassis and cabin, a steel bumper beam, two crash boxes.
BARRIER_MASSES = {"bumper_beam": 8.0, "crash_box_left": 4.0, "crash_box_right": 4.0, "chassis": 1500.0}
#: Backbone curves (deformation [m], force [N]): each crash box crushes at about 85 kN over 0.12 m, then
#: bottoms out; each longitudinal rail (box to chassis) crushes at a rising 90 to 350 kN.
CRASH_BOX_CURVE = ((0.0, 0.0), (0.004, 80e3), (0.12, 90e3), (0.14, 400e3))
RAIL_CURVE = ((0.0, 0.0), (0.008, 90e3), (0.3, 140e3), (0.55, 350e3))
BARRIER_UNLOADING = 3.0e7  # N/m, elastic spring-back of crushed steel structures
BUMPER_CONTACT = (1.0e8, 5.0e3)  # barrier contact stiffness [N/m] and damping [N s/m]
STRUCTURE_DAMPING = 2.0e3  # N s/m in every crush element


def barrier_four_mass(speed: float = 15.6) -> NonlinearModel:
    """``barrier-four-mass``: the paper's topology as a free vehicle hitting a rigid wall.

    No ground springs; the bumper beam meets the wall through a stiff contact, the bumper-to-box
    and box-to-chassis links are crush elements (``CRASH_BOX_CURVE``, ``RAIL_CURVE``).

    Parameters
    ----------
    speed : float
        Impact speed [m/s] (default 15.6 m/s, 56 km/h).
    """
    bodies = [Body(name, m, 0.0, -float(speed)) for name, m in BARRIER_MASSES.items()]
    elements: list[Element | ElasticPlastic | Contact] = [
        Contact("barrier_bumper", BARRIER, "bumper_beam", *BUMPER_CONTACT),
        *(
            ElasticPlastic(
                f"beam_box_{s}",
                "bumper_beam",
                f"crash_box_{s}",
                curve=CRASH_BOX_CURVE,
                unloading_stiffness=BARRIER_UNLOADING,
                damping=STRUCTURE_DAMPING,
            )
            for s in ("left", "right")
        ),
        *(
            ElasticPlastic(
                f"box_chassis_{s}",
                f"crash_box_{s}",
                "chassis",
                curve=RAIL_CURVE,
                unloading_stiffness=BARRIER_UNLOADING,
                damping=STRUCTURE_DAMPING,
            )
            for s in ("left", "right")
        ),
    ]
    return NonlinearModel(bodies, elements, reference_body="chassis")
