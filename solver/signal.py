# SPDX-License-Identifier: BSD-3-Clause
"""Crash-signal processing: SAE J211 / ISO 6487 CFC filtering, bias removal, time zero, exact integration.

Units are SI (time in s); the filters and integrators do not care about the unit of the signal itself.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal

Array = NDArray[np.float64]
Padding = Literal["odd", "even", "constant", "none"]

#: The standard channel frequency classes of SAE J211-1 and ISO 6487 [Hz]. Other positive classes are accepted.
CFC_CLASSES = (60, 180, 600, 1000)
#: ``omega_d = 2 pi CFC * constant``: SAE J211-1 Appendix C uses 2.0775, ISO 6487 1.25 * 5/3.
CORNER_CONSTANTS: dict[str, float] = {"j211": 2.0775, "iso6487": 1.25 * 5 / 3}
PADDINGS = ("odd", "even", "constant", "none")


def checked_array(name: str, x: ArrayLike) -> Array:
    """``x`` as a finite 1-D float array, or a ValueError naming ``name``."""
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a 1-D array of numbers") from exc
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (no nan or inf)")
    return arr


def checked_scalar(name: str, value: object, *, positive: bool = False, nonnegative: bool = False) -> float:
    """``value`` as a finite float (optionally > 0 or >= 0), or a ValueError naming ``name``."""
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and v <= 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if nonnegative and v < 0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return v


def checked_series(t: ArrayLike, x: ArrayLike, name: str, *, min_samples: int = 2) -> tuple[Array, Array]:
    """Validated time and signal arrays: same length, ``t`` non-decreasing, at least ``min_samples``."""
    tt = checked_array("t", t)
    xx = checked_array(name, x)
    if tt.size != xx.size:
        raise ValueError(f"t and {name} must have the same length, got {tt.size} and {xx.size}")
    if tt.size < min_samples:
        raise ValueError(f"t must have at least {min_samples} samples, got {tt.size}")
    if np.any(np.diff(tt) < 0):
        raise ValueError("t must be non-decreasing")
    return tt, xx


def butterworth_lowpass(corner_hz: float, dt: float, name: str) -> tuple[Array, Array]:
    """J211-1 Appendix C two-pole Butterworth with the (pre-warped) corner ``corner_hz``, as scipy ``(b, a)``."""
    half = math.pi * corner_hz * dt  # omega_d * dt / 2
    if half >= math.pi / 2:
        raise ValueError(
            f"{name}: the corner frequency {corner_hz:g} Hz is not below the Nyquist frequency "
            f"{0.5 / dt:g} Hz of dt = {dt:g} s; use a smaller dt or a lower cfc"
        )
    wa = math.tan(half)
    s2 = math.sqrt(2.0)
    den = 1.0 + s2 * wa + wa * wa
    a0 = wa * wa / den
    b1 = -2.0 * (wa * wa - 1.0) / den
    b2 = (-1.0 + s2 * wa - wa * wa) / den
    # J211: Y[t] = a0 X[t] + a1 X[t-1] + a2 X[t-2] + b1 Y[t-1] + b2 Y[t-2]
    return np.array([a0, 2.0 * a0, a0]), np.array([1.0, -b1, -b2])


def _check_cfc(cfc: object, constants: str) -> tuple[float, float]:
    """A checked CFC class and the corner constant of ``constants``."""
    c = checked_scalar("cfc", cfc, positive=True)
    if constants not in CORNER_CONSTANTS:
        raise ValueError(f"constants must be one of {sorted(CORNER_CONSTANTS)}, got {constants!r}")
    return c, CORNER_CONSTANTS[constants]


def cfc_coefficients(cfc: float, dt: float, constants: str = "j211") -> tuple[Array, Array]:
    """Coefficients of one pass of the SAE J211-1 / ISO 6487 channel-frequency-class filter.

    The two-pole Butterworth low pass of SAE J211-1 Appendix C: ``omega_d = 2 pi CFC k`` with
    ``k = CORNER_CONSTANTS[constants]``, ``omega_a = tan(omega_d dt / 2)``, and
    ``Y[t] = a0 X[t] + a1 X[t-1] + a2 X[t-2] + b1 Y[t-1] + b2 Y[t-2]``.

    Parameters
    ----------
    cfc : float
        Channel frequency class [Hz]; the standard classes are ``CFC_CLASSES`` (60, 180, 600, 1000), any
        positive value is accepted.
    dt : float
        Sample interval [s].
    constants : {"j211", "iso6487"}
        Corner constant ``k``: 2.0775 (SAE J211-1) or 1.25 * 5/3 (ISO 6487).

    Returns
    -------
    b, a : ndarray, shape (3,)
        Numerator ``[a0, a1, a2]`` and denominator ``[1, -b1, -b2]`` in the convention of
        ``scipy.signal.lfilter``. Their DC gain ``sum(b) / sum(a)`` is 1 (in floating point to about
        ``eps / a0``: 2e-12 for CFC 60 at 100 kHz).

    Raises
    ------
    ValueError
        If ``cfc`` or ``dt`` is not a positive number, ``constants`` is unknown, or the corner
        ``omega_d`` is at or above the Nyquist frequency (``omega_d dt / 2 >= pi / 2``).

    Examples
    --------
    >>> b, a = cfc_coefficients(60, 1e-4)
    >>> round(float(b.sum() / a.sum()), 12)
    1.0
    """
    c, k = _check_cfc(cfc, constants)
    step = checked_scalar("dt", dt, positive=True)
    return butterworth_lowpass(c * k, step, f"cfc {c:g} with dt")


def forward_backward(x: Array, b: Array, a: Array, dt: float, padding: str, pad_time: float) -> Array:
    """Forward-backward pass of ``(b, a)`` with the end treatment of :func:`cfc_filter`."""
    if padding not in PADDINGS:
        raise ValueError(f"padding must be one of {PADDINGS}, got {padding!r}")
    pad = checked_scalar("pad_time", pad_time, nonnegative=True)
    if x.size < 2:
        raise ValueError(f"x must have at least 2 samples, got {x.size}")
    if padding == "none":
        y = signal.lfilter(b, a, x)
        return np.asarray(signal.lfilter(b, a, y[::-1])[::-1], dtype=float)
    padlen = int(min(max(round(pad / dt), 1), x.size - 1))
    return np.asarray(signal.filtfilt(b, a, x, padtype=padding, padlen=padlen), dtype=float)


def cfc_filter(
    x: ArrayLike, dt: float, cfc: float, *, constants: str = "j211", padding: Padding = "odd", pad_time: float = 0.01
) -> Array:
    """Phaseless SAE J211-1 / ISO 6487 CFC filter: the two-pole Butterworth run forward, then backward.

    The two passes make a four-pole filter with zero phase. Its gain is ``|H(f)|^2`` of one pass,
    ``1 / (1 + (tan(pi f dt) / tan(omega_d dt / 2))^4)``: 1 at DC, about -0.45 dB at the class
    frequency ``F_H = CFC`` (less where the corner nears Nyquist: -0.28 dB for CFC 1000 at 10 kHz) and
    -3 dB near ``F_N = 5/3 CFC`` (100, 300, 1000, 1650 Hz for the standard classes), falling at
    24 dB/octave above.

    End treatment: both ends are extended by ``pad_time`` seconds (``round(pad_time / dt)`` samples, at
    least 1 and at most ``len(x) - 1``), and each pass starts in the steady state of its first
    (padded) value, i.e. the initial state of ``scipy.signal.lfilter_zi`` scaled by it. This is
    ``scipy.signal.filtfilt(b, a, x, padtype=padding, padlen=...)``. The extension is

    - ``"odd"``: point-symmetric reflection about the end value, ``2 x[0] - x[k]`` (default);
    - ``"even"``: mirror reflection, ``x[k]``;
    - ``"constant"``: the end value repeated;
    - ``"none"``: no extension, and each pass starts from a zero state (the bare J211 recursion).

    Parameters
    ----------
    x : array_like, shape (n,)
        Uniformly sampled signal, n >= 2.
    dt : float
        Sample interval [s].
    cfc : float
        Channel frequency class [Hz] (``CFC_CLASSES``: 60, 180, 600, 1000; any positive value).
    constants : {"j211", "iso6487"}
        Corner constant, see :func:`cfc_coefficients`.
    padding : {"odd", "even", "constant", "none"}
        End treatment, see above.
    pad_time : float
        Length of the end extensions [s] (default 10 ms, the minimum SAE J211-1 recommends).

    Returns
    -------
    ndarray, shape (n,)
        The filtered signal, in the unit of ``x``.

    Raises
    ------
    ValueError
        On non-finite or too short input, an unknown option, or a corner at or above Nyquist.

    Examples
    --------
    >>> y = cfc_filter([1.0] * 50, 1e-4, 60)
    >>> bool(np.allclose(y, 1.0, rtol=0, atol=1e-12))
    True
    """
    arr = checked_array("x", x)
    b, a = cfc_coefficients(cfc, dt, constants)
    return forward_backward(arr, b, a, float(dt), padding, pad_time)


def remove_bias(t: ArrayLike, x: ArrayLike, *, start: float | None = None, end: float = 0.0) -> tuple[Array, float]:
    """Subtract the mean of the pre-impact samples ``start <= t < end``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], non-decreasing.
    x : array_like, shape (n,)
        Signal.
    start : float, optional
        First time of the bias window [s] (default: the first sample).
    end : float
        End of the bias window, excluded [s] (default 0, first contact).

    Returns
    -------
    corrected : ndarray, shape (n,)
        ``x - bias``.
    bias : float
        The mean of ``x`` over the window, in the unit of ``x``.

    Raises
    ------
    ValueError
        On invalid input, or when no sample lies in the window.

    Examples
    --------
    >>> y, bias = remove_bias([-2.0, -1.0, 0.0, 1.0], [1.0, 3.0, 7.0, 9.0])
    >>> bias, y.tolist()
    (2.0, [-1.0, 1.0, 5.0, 7.0])
    """
    tt, xx = checked_series(t, x, "x", min_samples=1)
    hi = checked_scalar("end", end)
    mask = tt < hi
    if start is not None:
        mask &= tt >= checked_scalar("start", start)
    if not mask.any():
        raise ValueError(f"no sample of t lies in the bias window [start, end) = [{start}, {hi})")
    bias = float(xx[mask].mean())
    return xx - bias, bias


def detect_time_zero(t: ArrayLike, x: ArrayLike, *, threshold: float) -> float | None:
    """First time at which ``|x|`` reaches ``threshold``, on the linear interpolant of ``x``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], non-decreasing.
    x : array_like, shape (n,)
        Signal.
    threshold : float
        Level, > 0, in the unit of ``x``.

    Returns
    -------
    float or None
        The time [s], or None if ``|x|`` stays below ``threshold``.

    Examples
    --------
    >>> detect_time_zero([0.0, 1.0, 2.0], [0.0, -1.0, -4.0], threshold=2.0)
    1.3333333333333333
    """
    tt, xx = checked_series(t, x, "x", min_samples=1)
    thr = checked_scalar("threshold", threshold, positive=True)
    hits = np.flatnonzero(np.abs(xx) >= thr)
    if hits.size == 0:
        return None
    k = int(hits[0])
    if k == 0 or tt[k] == tt[k - 1]:
        return float(tt[k])
    target = math.copysign(thr, xx[k])
    frac = (target - xx[k - 1]) / (xx[k] - xx[k - 1])
    return float(tt[k - 1] + frac * (tt[k] - tt[k - 1]))


def integrate(t: ArrayLike, a: ArrayLike, *, v0: float = 0.0, x0: float = 0.0) -> tuple[Array, Array]:
    """Velocity and displacement of the piecewise-linear interpolant of an acceleration, exactly.

    On each cell of length ``h``: ``v[k+1] = v[k] + h (a[k] + a[k+1]) / 2`` and
    ``x[k+1] = x[k] + v[k] h + h^2 (2 a[k] + a[k+1]) / 6``. The grid may be non-uniform; a repeated
    time is a jump of ``a`` and its zero-length cell contributes nothing.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], non-decreasing.
    a : array_like, shape (n,)
        Acceleration [m/s^2].
    v0, x0 : float
        Velocity [m/s] and displacement [m] at ``t[0]``.

    Returns
    -------
    v : ndarray, shape (n,)
        Velocity [m/s] at the samples.
    x : ndarray, shape (n,)
        Displacement [m] at the samples.

    Examples
    --------
    >>> v, x = integrate([0.0, 1.0, 2.0], [-2.0, -2.0, -2.0], v0=2.0)
    >>> v.tolist(), x.tolist()
    ([2.0, 0.0, -2.0], [0.0, 1.0, 0.0])
    """
    tt, aa = checked_series(t, a, "a", min_samples=1)
    v_0 = checked_scalar("v0", v0)
    x_0 = checked_scalar("x0", x0)
    h = np.diff(tt)
    v = np.empty_like(aa)
    v[0] = v_0
    np.cumsum(h * (aa[:-1] + aa[1:]) / 2.0, out=v[1:])
    v[1:] += v_0
    x = np.empty_like(aa)
    x[0] = x_0
    np.cumsum(v[:-1] * h + h * h * (2.0 * aa[:-1] + aa[1:]) / 6.0, out=x[1:])
    x[1:] += x_0
    return v, x
