# SPDX-License-Identifier: BSD-3-Clause
"""Every table, imported once so that the metadata (Alembic, tests) knows them all."""

from __future__ import annotations

from .calibrations.models import Calibration
from .kit.db import Base
from .pulses.models import Pulse, PulseChannel
from .simulations.models import Metric, Simulation, TimeHistory
from .studies.models import Study, StudyChunk

__all__ = ["Base", "Calibration", "Metric", "Pulse", "PulseChannel", "Simulation", "Study", "StudyChunk", "TimeHistory"]
