"""crashlpm solver: exact response of linear lumped-parameter crash models.

Pure numpy/scipy. One entry point, :func:`simulate`, returns a :class:`SimulationResult`
with labelled time histories, exact peaks and energy bookkeeping.
"""

from ._batch import BATCH_PULSES, BatchPeaks, batch_peaks
from ._modal import ModalResult, modal_analysis
from ._model import GROUND, Body, Element, LinearModel, Load
from ._presets import PAPER_ELEMENTS, PAPER_PARAMETERS, paper_model
from ._pulses import PULSE_KINDS, HalfSine, Haversine, Pulse, Rectangular, Tabulated, Triangular, make_pulse
from ._simulate import BODY_QUANTITIES, PEAK_KEYS, EnergyHistory, Extremum, Peaks, SimulationResult, simulate

__all__ = [
    "BODY_QUANTITIES", "GROUND", "PAPER_ELEMENTS", "PAPER_PARAMETERS", "PEAK_KEYS", "PULSE_KINDS",
    "Body", "Element", "EnergyHistory", "Extremum", "HalfSine", "Haversine", "LinearModel", "Load", "Peaks",
    "Pulse", "Rectangular", "SimulationResult", "Tabulated", "Triangular",
    "BATCH_PULSES", "BatchPeaks", "ModalResult", "batch_peaks", "modal_analysis",
    "make_pulse", "paper_model", "simulate",
]
