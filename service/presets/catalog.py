# SPDX-License-Identifier: BSD-3-Clause
"""Named scenarios served under /v1/presets, usable as the base of studies and calibrations."""

from __future__ import annotations

from solver import CAMRY_10146, barrier_four_mass, camry_sdof

from ..simulations.build import barrier_scenario
from ..simulations.schemas import Scenario
from .schemas import Preset

PRESETS = {
    "paper-2026": Preset(
        name="paper-2026",
        description="Four-mass model of the 2026 Evergreen paper: Table 1, 72 kN half-sine over 0.2 s, zero initial "
        "conditions, 2 s at 1 ms (corrected equations; see docs/model.md)",
        scenario=Scenario(name="paper-2026"),
    ),
    "camry-2018-sdof": Preset(
        name="camry-2018-sdof",
        description="One-mass elastic-plastic model of the 1719 kg 2018 Toyota Camry of NHTSA test 10146 "
        "(56 km/h full frontal rigid barrier): loading stiffness from the measured dynamic crush, "
        "unloading stiffness from the measured rebound (docs/model.md)",
        scenario=barrier_scenario("camry-2018-sdof", camry_sdof(), CAMRY_10146["speed"], 0.2, 1e-4),
    ),
    "barrier-four-mass": Preset(
        name="barrier-four-mass",
        description="The paper's topology as a free vehicle (no ground springs) hitting a rigid wall at 15.6 m/s: "
        "bumper contact, crash boxes and rails as crush elements (docs/model.md)",
        scenario=barrier_scenario("barrier-four-mass", barrier_four_mass(), 15.6, 0.15, 1e-4),
    ),
}
