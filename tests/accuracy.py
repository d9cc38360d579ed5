# SPDX-License-Identifier: BSD-3-Clause
"""The accuracy the product promises, by class, and the one helper every test compares values through.

A tolerance is always ``rel * scale``: ``scale`` is the reference channel's own scale (max |want| over the
channel) unless the test names another one (the channel's extremes, an energy scale, or a scale for a channel
that is near zero). No test may ask for more than the promise of its class; machines differ (Intel and AMD,
other BLAS kernels) in the last digits.

Set ``CRASHLPM_ACCURACY_LOG`` to a file name to append one JSON line per comparison (test, what, rel, and the
deviation measured in units of the scale) and so re-measure the margins on another machine.
"""

from __future__ import annotations

import json
import os

import numpy as np

SINGLE_RUN = 1e-10  # simulate, linear and event-driven (docs/model.md: a stiff body's 1 ms run "to 1e-10")
BATCH = 1e-9  # batch_peaks against single runs (README: "every peak within 1e-9 of the channel's scale")
ENERGY = 1e-8  # energy balance, of the energy scale (docs/model.md: "below 1e-8 of the initial kinetic energy")
ADAPTIVE = 1e-6  # simulate_adaptive (DOP853, rtol 1e-12) against the event solver (docs/model.md: the cross-check)
PULSE = 1e-9  # pulse metrics and filters against closed forms (docs/validation.md: "the trapezoid's ... to 1e-9")
KERNEL = 1e-11  # compiled kernels against 40 digits and LAPACK (docs/model.md: expm, eigenvalues, eigenvectors)
PINNED = 1e-6  # pins of the NHTSA 10146 metrics, relative (docs/validation.md: "pins the table below to 1e-6 relative")
SAME = 1e-11  # one number by two code paths (docs/validation.md: the service's values "equal ... to the last bit")


def _log(what: str, rel: float, measured: float) -> None:
    path = os.environ.get("CRASHLPM_ACCURACY_LOG")
    if not path:
        return
    test = os.environ.get("PYTEST_CURRENT_TEST", "").rsplit(" ", 1)[0]
    with open(path, "a", encoding="utf-8") as f:
        f.write(json.dumps({"test": test, "what": what, "rel": rel, "measured": measured}) + "\n")


def _measure(excess: np.ndarray, scale: np.ndarray) -> tuple[float, int]:
    """The largest excess in units of the scale, and the flat index where it is (with NaN as infinite)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        units = np.where(scale > 0, excess / scale, np.where(excess > 0, np.inf, 0.0))
    units = np.where(np.isnan(units), np.inf, units)
    k = int(np.argmax(units)) if units.size else 0
    return (float(units.flat[k]) if units.size else 0.0), k


def _check(kind: str, got, want, scale, rel: float, what: str, sign: int) -> None:
    got, want = np.asarray(got) + 0.0, np.asarray(want) + 0.0  # numbers (complex allowed), not None
    if scale is None:
        scale = np.max(np.abs(want)) if want.size else 0.0
    scale = np.abs(np.asarray(scale, dtype=float))
    got_b, want_b, scale_b = np.broadcast_arrays(got, want, scale)
    excess = np.abs(got_b - want_b) if sign == 0 else sign * (want_b - got_b)
    tol = rel * scale_b
    measured, k = _measure(excess, scale_b)
    _log(what, rel, measured)
    ok = np.all(excess <= tol) and not np.any(np.isnan(excess))
    if not ok:
        g, w, s = got_b.flat[k].item(), want_b.flat[k].item(), float(scale_b.flat[k])
        where = f" at index {tuple(int(i) for i in np.unravel_index(k, got_b.shape))}" if got_b.ndim else ""
        raise AssertionError(
            f"{what or 'comparison'}{where}: got {g!r}, {kind} {w!r}, difference {abs(g - w):.3e}, "
            f"tolerance {rel:.1e} x scale {s:.6e} = {rel * s:.3e} ({measured:.2e} of the scale)"
        )


def assert_close_to_scale(got, want, scale=None, rel: float = SINGLE_RUN, *, what: str = "") -> None:
    """|got - want| <= rel * scale everywhere; scale defaults to max |want| over the channel."""
    _check("want", got, want, scale, rel, what, 0)


def assert_not_below(got, bound, scale, rel: float, *, what: str = "") -> None:
    """got >= bound - rel * scale everywhere (e.g. an exact maximum against the sampled values)."""
    _check("bound", got, bound, scale, rel, what, 1)


def assert_not_above(got, bound, scale, rel: float, *, what: str = "") -> None:
    """got <= bound + rel * scale everywhere (e.g. an exact minimum against the sampled values)."""
    _check("bound", got, bound, scale, rel, what, -1)
