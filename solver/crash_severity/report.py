# SPDX-License-Identifier: BSD-3-Clause
"""The crash-severity report of a pulse: every metric of ``SEVERITY_KEYS``, each on its own filtered signal."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..signal import (
    CORNER_CONSTANTS,
    PADDINGS,
    Padding,
    butterworth_lowpass,
    cfc_filter,
    checked_scalar,
    checked_series,
    forward_backward,
    integrate,
)
from .asi import ASI_FILTER_HZ, ASI_LIMITS, ASI_METHODS, G0, acceleration_severity_index
from .clip import clip
from .hic import hic
from .kinematics import Kinematics, from_zero
from .olc import occupant_load_criterion

Array = NDArray[np.float64]

#: The metrics that need an impact speed, omitted when there is none (a force-pulse run).
NEEDS_IMPACT_SPEED: frozenset[str] = frozenset(
    (
        "time_of_zero_velocity",
        "dynamic_crush",
        "rebound_velocity",
        "coefficient_of_restitution",
        "equivalent_square_wave",
        "olc",
    )
)
#: How :func:`severity` picks the ASI method.
ASI_CHOICES: tuple[str, ...] = ("auto", *ASI_METHODS)

#: Names of the metrics of :func:`severity`, in order.
SEVERITY_KEYS: tuple[str, ...] = (
    "peak_deceleration",
    "delta_v",
    "delta_v_end",
    "time_of_zero_velocity",
    "dynamic_crush",
    "rebound_velocity",
    "coefficient_of_restitution",
    "equivalent_square_wave",
    "olc",
    "clip3ms_continuous",
    "clip3ms_cumulative",
    "hic15",
    "hic36",
    "asi",
)


@dataclass(frozen=True)
class SeverityMetric:
    """One named metric of :func:`severity`.

    Attributes
    ----------
    name : str
        One of ``SEVERITY_KEYS``.
    value : float or None
        The metric in ``unit``; None when it does not exist for this record (``reason`` says why).
    unit : str
        SI unit ("m/s^2", "m/s", "m", "s", or "1" for dimensionless).
    cfc : int, float or None
        The channel frequency class of the signal it was computed from (None: unfiltered).
    times : dict of str to float
        Its named times [s]: ``t_peak`` (where a peak value occurs), ``t_start``/``t_end`` (a window: the 3 ms
        clip, the HIC window, the ASI's 50 ms average, the end of the record for ``delta_v_end``), ``t1``/``t2``
        (the OLC's free flight and restraint phases).
    extra : dict
        Further JSON-ready details (class, filter, method and how it was chosen).
    reason : str or None
        Why the value is None, when it is.
    """

    name: str
    value: float | None
    unit: str
    cfc: int | float | None
    times: dict[str, float] = field(default_factory=dict)
    extra: dict[str, object] = field(default_factory=dict)
    reason: str | None = None

    def as_dict(self) -> dict[str, object]:
        """Plain JSON-ready dict."""
        return {
            "name": self.name,
            "value": self.value,
            "unit": self.unit,
            "cfc": self.cfc,
            "times": dict(self.times),
            "extra": dict(self.extra),
            "reason": self.reason,
        }


@dataclass(frozen=True)
class SeverityResult:
    """The metrics of :func:`severity`, by name (``SEVERITY_KEYS``).

    Attributes
    ----------
    metrics : dict of str to SeverityMetric
        Every name of ``SEVERITY_KEYS``, less ``NEEDS_IMPACT_SPEED`` when there is no impact speed.
    impact_speed : float or None
        ``v0`` [m/s]; None for a record with no impact (a force-pulse run).
    constants : str
        The CFC corner constants used ("j211" or "iso6487").
    """

    metrics: dict[str, SeverityMetric]
    impact_speed: float | None
    constants: str

    def __getitem__(self, name: str) -> SeverityMetric:
        return self.metrics[name]

    def as_dict(self) -> dict[str, object]:
        """Plain JSON-ready nested dicts."""
        return {
            "impact_speed": self.impact_speed,
            "constants": self.constants,
            "metrics": {k: m.as_dict() for k, m in self.metrics.items()},
        }


def _cfc_arg(name: str, value: object) -> float | None:
    """A checked CFC [Hz], None kept (unfiltered)."""
    return None if value is None else checked_scalar(name, value, positive=True)


def _is_uniform(t: Array) -> bool:
    """Whether ``t`` is uniformly sampled to 1e-6 relative."""
    dt = (t[-1] - t[0]) / (t.size - 1)
    return bool(dt > 0 and np.max(np.abs(np.diff(t) - dt)) <= 1e-6 * dt)


def _uniform_dt(t: Array) -> float:
    """The uniform sample interval of ``t``, or a ValueError (filters need one)."""
    if not _is_uniform(t):
        raise ValueError(
            "t must be uniformly sampled (to 1e-6 relative) when a signal is filtered; "
            "pass cfc=None for every channel and asi_method='en1317-1998' for a non-uniform record"
        )
    return float((t[-1] - t[0]) / (t.size - 1))


def _asi_choice(t: Array, asi_method: str) -> tuple[str, str]:
    """The ASI method to use and how it was chosen."""
    if asi_method != "auto":
        return asi_method, "requested"
    if not _is_uniform(t):
        return "en1317-1998", "auto: the record is not uniformly sampled, so no 13 Hz filter"
    dt = float((t[-1] - t[0]) / (t.size - 1))
    try:
        butterworth_lowpass(ASI_FILTER_HZ, dt, "dt")
    except ValueError:
        return "en1317-1998", f"auto: a {dt:g} s sample interval is too coarse for the 13 Hz filter"
    return "en1317-2010", "auto: uniformly sampled"


# the public API: one keyword-only argument per filter class and option
def severity(  # noqa: PLR0913 (see above)
    t: ArrayLike,
    a: ArrayLike,
    *,
    impact_speed: float | None,
    cfc: float | None = 60,
    integration_cfc: float | None = 180,
    clip_cfc: float | None = 180,
    hic_cfc: float | None = 1000,
    asi_cfc: float | None = 180,
    asi_method: Literal["auto", "en1317-2010", "en1317-1998"] = "auto",
    constants: str = "j211",
    padding: Padding = "odd",
    pad_time: float = 0.01,
) -> SeverityResult:
    """Crash-severity metrics of a vehicle's longitudinal acceleration pulse.

    The whole record is filtered once per distinct CFC (:func:`solver.cfc_filter`), then every metric is
    computed from ``t = 0`` on, exactly for the piecewise-linear interpolant of its signal:

    - ``cfc``: ``peak_deceleration`` (max of ``-a``) at ``t_peak``;
    - ``integration_cfc``: ``v = v0 + int a``, ``x = int v`` (:func:`solver.integrate`); ``delta_v = v0 - min
      v``, the largest loss of forward speed, at ``t_peak``; ``delta_v_end = v0 - v(end)``, the change to the
      end of the record (``t_end``); and, with an impact speed: ``time_of_zero_velocity`` (first root of
      ``v``; None if never), ``dynamic_crush = max x`` at ``t_peak``, ``rebound_velocity = max(0, -min v after
      the crush)`` at ``t_peak``, ``coefficient_of_restitution = rebound / v0``, ``equivalent_square_wave =
      v0^2 / (2 dynamic_crush)`` (the constant deceleration that stops ``v0`` in the dynamic crush) and
      ``olc`` (:func:`occupant_load_criterion`, phases ``t1``, ``t2``);
    - ``clip_cfc``: ``clip3ms_continuous`` (window ``t_start``, ``t_end``) and ``clip3ms_cumulative`` of
      ``-a`` (:func:`clip`);
    - ``hic_cfc``: ``hic15`` and ``hic36`` of ``|a| / G0`` (:func:`hic`), window ``t_start``, ``t_end``;
    - ``asi_cfc``: ``asi`` (:func:`acceleration_severity_index`, x-axis limit 12 g) at ``t_peak``. With
      ``"en1317-2010"`` the signal is further low-passed at 13 Hz (two passes of the two-pole Butterworth,
      ends padded by 0.5 s) and not averaged; ``"en1317-1998"`` takes the 50 ms moving average instead (window
      ``t_start``, ``t_end``); ``"auto"`` takes 2010 for a uniformly sampled record fine enough for the filter
      and 1998 otherwise. ``extra`` names the method and how it was chosen; where the method cannot be applied
      (a record too coarse for the filter, or shorter than the average), the value is None with a reason.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], non-decreasing (a repeated time is a jump), ``t[0] <= 0 < t[-1]``; uniform (to 1e-6
        relative) when anything is filtered.
    a : array_like, shape (n,)
        Forward acceleration [m/s^2] (negative in a frontal crash), bias already removed.
    impact_speed : float or None
        ``v0 >= 0`` [m/s]; None for a record with no impact speed (a force-pulse run): its velocity starts at 0
        and the metrics of ``NEEDS_IMPACT_SPEED`` are omitted.
    cfc, integration_cfc, clip_cfc, hic_cfc, asi_cfc : float or None
        Channel frequency classes [Hz]; None is unfiltered.
    asi_method : {"auto", "en1317-2010", "en1317-1998"}
        ASI filtering, see above.
    constants : {"j211", "iso6487"}
        CFC corner constants (:func:`solver.cfc_coefficients`).
    padding : {"odd", "even", "constant", "none"}
        End treatment of every filter (:func:`solver.cfc_filter`).
    pad_time : float
        Length of the CFC filters' end extensions [s].

    Returns
    -------
    SeverityResult
        ``metrics[name]`` for every name of ``SEVERITY_KEYS`` (less ``NEEDS_IMPACT_SPEED`` with no impact
        speed); a metric that does not exist for the record (no zero velocity, no OLC before the end) has value
        None.

    Raises
    ------
    ValueError
        On invalid input: non-finite values, length mismatch, non-monotonic or (when filtering)
        non-uniform ``t``, no ``t = 0`` in the record, a negative ``impact_speed``, an invalid CFC or a
        CFC whose corner is not below Nyquist, a record after ``t = 0`` shorter than 3 ms.

    Examples
    --------
    >>> t = np.array([-0.01, 0.0, 0.1, 0.1, 0.2])  # 156 m/s^2 for 0.1 s, unfiltered
    >>> a = np.array([0.0, -156.0, -156.0, 0.0, 0.0])
    >>> r = severity(t, a, impact_speed=15.6, cfc=None, integration_cfc=None, clip_cfc=None, hic_cfc=None,
    ...              asi_cfc=None)
    >>> round(r["dynamic_crush"].value, 12), round(r["equivalent_square_wave"].value, 9), r["delta_v"].cfc
    (0.78, 156.0, None)
    >>> r["asi"].extra["method"], round(r["dynamic_crush"].times["t_peak"], 12)
    ('en1317-1998', 0.1)
    """
    tt, aa = checked_series(t, a, "a")
    v0 = None if impact_speed is None else checked_scalar("impact_speed", impact_speed, nonnegative=True)
    if constants not in CORNER_CONSTANTS:
        raise ValueError(f"constants must be one of {sorted(CORNER_CONSTANTS)}, got {constants!r}")
    if padding not in PADDINGS:
        raise ValueError(f"padding must be one of {PADDINGS}, got {padding!r}")
    if asi_method not in ASI_CHOICES:
        raise ValueError(f"asi_method must be one of {ASI_CHOICES}, got {asi_method!r}")
    if not (tt[0] <= 0.0 < tt[-1]):
        raise ValueError(f"t must contain first contact t = 0 (t[0] <= 0 < t[-1]), got [{tt[0]:g}, {tt[-1]:g}]")
    classes = {
        name: _cfc_arg(name, value)
        for name, value in (
            ("cfc", cfc),
            ("integration_cfc", integration_cfc),
            ("clip_cfc", clip_cfc),
            ("hic_cfc", hic_cfc),
            ("asi_cfc", asi_cfc),
        )
    }
    method, chosen = _asi_choice(tt, asi_method)
    needs_dt = any(c is not None for c in classes.values()) or method == "en1317-2010"
    dt = _uniform_dt(tt) if needs_dt else 0.0
    filtered: dict[float | None, Array] = {None: aa}
    for name, c in classes.items():
        if c is not None and c not in filtered:
            try:
                filtered[c] = cfc_filter(aa, dt, c, constants=constants, padding=padding, pad_time=pad_time)
            except ValueError as exc:
                raise ValueError(f"{name}: {exc}") from exc
    tz, _ = from_zero(tt, aa)
    if tz.size < 2 or tz[-1] - tz[0] < 0.003:
        raise ValueError(f"t must extend at least 3 ms after t = 0, got {tz[-1]:g} s")
    signals = _Signals(tt, tz, filtered, classes)
    out = [*_kinematic_metrics(signals, v0), *_clip_and_hic_metrics(signals)]
    out.append(_asi_metric(signals, method, chosen, dt, padding))
    metrics = {m.name: m for m in out if v0 is not None or m.name not in NEEDS_IMPACT_SPEED}
    return SeverityResult(metrics, v0, constants)


@dataclass(frozen=True)
class _Signals:
    """The record filtered once per class: the whole record, its part from t = 0, the classes of each metric."""

    t: Array  # every sample time
    tz: Array  # from t = 0
    filtered: dict[float | None, Array]  # by class (None: unfiltered), the whole record
    classes: dict[str, float | None]  # by argument name

    def pulse(self, name: str) -> Array:
        """The signal of class argument ``name`` from t = 0."""
        return from_zero(self.t, self.filtered[self.classes[name]])[1]

    def cfc_of(self, name: str) -> int | float | None:
        """The class of argument ``name`` as reported (an integer where it is one)."""
        c = self.classes[name]
        return None if c is None else (int(c) if float(c).is_integer() else c)


def _times(**named: float | None) -> dict[str, float]:
    """The named times that exist, as floats."""
    return {k: float(v) for k, v in named.items() if v is not None}


def _metric(name: str, value: float | None, unit: str, cfc: float | None, **times: float | None) -> SeverityMetric:
    """A metric with its named times."""
    return SeverityMetric(name, None if value is None else float(value), unit, cfc, _times(**times))


def _kinematic_metrics(sg: _Signals, v0: float | None) -> list[SeverityMetric]:
    """Peak deceleration, then the metrics of the integrated pulse: delta-v to OLC."""
    tz = sg.tz
    d = -sg.pulse("cfc")
    k = int(np.argmax(d))
    out = [_metric("peak_deceleration", d[k], "m/s^2", sg.cfc_of("cfc"), t_peak=tz[k])]
    ci = sg.cfc_of("integration_cfc")
    a_int = sg.pulse("integration_cfc")
    start = 0.0 if v0 is None else v0
    v, x = integrate(tz, a_int, v0=start)
    kin = Kinematics(tz, a_int, v, x)
    vtol = 1e-12 * max(start, float(np.abs(v).max()))
    vmin, tvmin = kin.v_min()
    out.append(_metric("delta_v", start - vmin, "m/s", ci, t_peak=tvmin))
    out.append(_metric("delta_v_end", start - v[-1], "m/s", ci, t_end=tz[-1]))
    if v0 is None:
        return out
    tzv = kin.first_zero(vtol)
    out.append(_metric("time_of_zero_velocity", tzv, "s", ci))
    crush: float | None = None
    t_crush: float | None = None
    rebound: float | None = None
    t_rebound: float | None = None
    if tzv is not None:
        crush, t_crush = kin.x_max()
        vafter, tafter = kin.v_min(after=t_crush)
        rebound = max(0.0, -vafter)
        if rebound <= vtol:
            rebound = 0.0
        else:
            t_rebound = tafter
    out.append(_metric("dynamic_crush", crush, "m", ci, t_peak=t_crush))
    out.append(_metric("rebound_velocity", rebound, "m/s", ci, t_peak=t_rebound))
    cor = rebound / v0 if rebound is not None and v0 > 0 else None
    out.append(_metric("coefficient_of_restitution", cor, "1", ci))
    esw = v0 * v0 / (2 * crush) if crush is not None and crush > 0 else None
    out.append(_metric("equivalent_square_wave", esw, "m/s^2", ci))
    olc = occupant_load_criterion(tz, v, x, v0=v0) if v0 > 0 else None
    if olc is None:
        out.append(_metric("olc", None, "m/s^2", ci))
    else:
        out.append(_metric("olc", olc.value, "m/s^2", ci, t1=olc.t1, t2=olc.t2))
    return out


def _clip_and_hic_metrics(sg: _Signals) -> list[SeverityMetric]:
    """The 3 ms clips of the deceleration and HIC15/36."""
    tz = sg.tz
    cc = sg.cfc_of("clip_cfc")
    cl = clip(tz, -sg.pulse("clip_cfc"), duration=0.003)
    out = [
        _metric("clip3ms_continuous", cl.continuous, "m/s^2", cc, t_start=cl.t_start, t_end=cl.t_start + cl.duration),
        _metric("clip3ms_cumulative", cl.cumulative, "m/s^2", cc),
    ]
    ch = sg.cfc_of("hic_cfc")
    a_g = sg.pulse("hic_cfc") / G0
    for name, w in (("hic15", 0.015), ("hic36", 0.036)):
        r = hic(tz, a_g, window=w)
        m = _metric(name, r.value, "1", ch, t_start=r.t1, t_end=r.t2)
        out.append(SeverityMetric(m.name, m.value, m.unit, m.cfc, m.times, {"window": w}))
    return out


def _asi_metric(sg: _Signals, method: str, chosen: str, dt: float, padding: str) -> SeverityMetric:
    """The ASI by the method of EN 1317-1:2010 (13 Hz low pass) or :1998 (50 ms moving average)."""
    ca = sg.cfc_of("asi_cfc")
    a_asi = sg.filtered[sg.classes["asi_cfc"]]
    extra: dict[str, object] = {"method": method, "method_choice": chosen, "limit": ASI_LIMITS["x"]}
    try:
        if method == "en1317-2010":
            b13, a13 = butterworth_lowpass(ASI_FILTER_HZ, dt, "the ASI's 13 Hz filter with dt")
            a_asi = forward_backward(a_asi, b13, a13, dt, padding, 0.5)
            asi = acceleration_severity_index(*from_zero(sg.t, a_asi), average=None)
            times = _times(t_peak=asi.time)
            extra["filter"] = "EN1317 13 Hz"
        else:
            asi = acceleration_severity_index(*from_zero(sg.t, a_asi), average=0.05)
            times = _times(t_start=asi.time, t_end=asi.time + 0.05)
            extra["filter"] = "EN1317 50 ms moving average"
    except ValueError as exc:
        return SeverityMetric("asi", None, "1", ca, {}, extra, f"{method} cannot be applied to this record: {exc}")
    extra["class"] = asi.class_
    return SeverityMetric("asi", float(asi.value), "1", ca, times, extra)
