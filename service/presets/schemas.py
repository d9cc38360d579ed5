# SPDX-License-Identifier: BSD-3-Clause
"""A named scenario."""

from __future__ import annotations

from pydantic import BaseModel

from ..simulations.schemas import Scenario


class Preset(BaseModel):
    """A named scenario."""

    name: str
    description: str
    scenario: Scenario
