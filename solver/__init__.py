# SPDX-License-Identifier: BSD-3-Clause
"""crashlpm solver: exact response of lumped-parameter crash models.

Pure numpy/scipy, with numba kernels for the inner loops. One entry point, :func:`simulate`: a
:class:`LinearModel` gives a :class:`SimulationResult`, a :class:`NonlinearModel` (crush and contact
elements, a rigid barrier) a :class:`HybridResult`; both carry labelled time histories, exact peaks and
energy bookkeeping. :func:`simulate_adaptive` is the independent event-driven integrator.

Modules, by concern:

- ``model``: bodies, linear elements, loads, the linear network;
- ``laws``: the crush and contact element laws, their state codes, the nonlinear network;
- ``pulses``: force pulses, each shape with its piecewise and its batch (modal) form;
- ``exosystem``: pulse pieces as autonomous exosystems, shared by the linear and the event solver;
- ``results``: result types, labelled histories, extrema, energy, impact metrics;
- ``extrema``: the exact extremum search shared by the linear and the event solver, settling time;
- ``linear``: the exact linear solver (matrix exponentials over the pulse pieces);
- ``events``: the exact event-driven solver of piecewise-linear networks;
- ``adaptive``: ``solve_ivp`` with event functions, the independent cross-check of ``events``;
- ``dispatch``: :func:`simulate`, the solver of each model type (``METHODS``);
- ``batch``: exact peaks of many scenarios by modal sums;
- ``linalg``: compiled linear algebra (exponential, eigenvalues, Taylor series);
- ``modal``: modal analysis;
- ``signal``: CFC filters, bias, time zero, exact integration;
- ``crash_severity``: crash-severity metrics (HIC, clips, OLC, ASI) and the severity report;
- ``presets``: the paper's model and the crash presets.
"""

from .adaptive import AdaptiveResult, simulate_adaptive
from .batch import BATCH_PULSES, BatchPeaks, batch_peaks
from .crash_severity.asi import (
    ASI,
    ASI_CLASSES,
    ASI_FILTER_HZ,
    ASI_LIMITS,
    ASI_METHODS,
    G0,
    acceleration_severity_index,
)
from .crash_severity.clip import Clip, clip
from .crash_severity.hic import HIC, hic, hic_reference
from .crash_severity.kinematics import forward_pulse
from .crash_severity.olc import OLC, occupant_load_criterion
from .crash_severity.report import (
    ASI_CHOICES,
    NEEDS_IMPACT_SPEED,
    SEVERITY_KEYS,
    SeverityMetric,
    SeverityResult,
    severity,
)
from .dispatch import simulate
from .laws import EVENT_KINDS, STATE_NAMES, Contact, ElasticPlastic, Event, NonlinearModel
from .modal import ModalResult, modal_analysis
from .model import BARRIER, GROUND, Body, Element, LinearModel, Load
from .presets import (
    CAMRY_10146,
    PAPER_ELEMENTS,
    PAPER_PARAMETERS,
    barrier_four_mass,
    camry_sdof,
    paper_model,
    sdof_stiffnesses,
)
from .pulses import PULSE_KINDS, HalfSine, Haversine, Pulse, Rectangular, Tabulated, Triangular, make_pulse
from .results import (
    BODY_QUANTITIES,
    PEAK_KEYS,
    EnergyHistory,
    Extremum,
    HybridResult,
    ImpactMetrics,
    Peaks,
    SimulationResult,
)
from .signal import (
    CFC_CLASSES,
    CORNER_CONSTANTS,
    cfc_coefficients,
    cfc_filter,
    detect_time_zero,
    integrate,
    remove_bias,
)

__all__ = [
    "AdaptiveResult",
    "BARRIER",
    "CAMRY_10146",
    "Contact",
    "ElasticPlastic",
    "HybridResult",
    "ImpactMetrics",
    "NonlinearModel",
    "STATE_NAMES",
    "EVENT_KINDS",
    "Event",
    "barrier_four_mass",
    "camry_sdof",
    "sdof_stiffnesses",
    "simulate_adaptive",
    "BODY_QUANTITIES",
    "GROUND",
    "PAPER_ELEMENTS",
    "PAPER_PARAMETERS",
    "PEAK_KEYS",
    "PULSE_KINDS",
    "Body",
    "Element",
    "EnergyHistory",
    "Extremum",
    "HalfSine",
    "Haversine",
    "LinearModel",
    "Load",
    "Peaks",
    "Pulse",
    "Rectangular",
    "SimulationResult",
    "Tabulated",
    "Triangular",
    "BATCH_PULSES",
    "BatchPeaks",
    "ModalResult",
    "batch_peaks",
    "modal_analysis",
    "make_pulse",
    "paper_model",
    "simulate",
    "ASI",
    "ASI_CLASSES",
    "ASI_FILTER_HZ",
    "ASI_LIMITS",
    "ASI_METHODS",
    "CFC_CLASSES",
    "CORNER_CONSTANTS",
    "Clip",
    "G0",
    "HIC",
    "OLC",
    "SEVERITY_KEYS",
    "NEEDS_IMPACT_SPEED",
    "ASI_CHOICES",
    "SeverityMetric",
    "SeverityResult",
    "acceleration_severity_index",
    "cfc_coefficients",
    "cfc_filter",
    "clip",
    "detect_time_zero",
    "forward_pulse",
    "hic",
    "hic_reference",
    "integrate",
    "occupant_load_criterion",
    "remove_bias",
    "severity",
]
