# SPDX-License-Identifier: BSD-3-Clause
"""Sensitivity of a study's metrics: local elasticities and swings at the base, Sobol indices (SALib)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .design import LOCAL_STEP, Space, salib_problem


def local_sensitivity(
    space: Space, base: np.ndarray, metrics: tuple[str, ...], Y: np.ndarray, ok: np.ndarray
) -> dict[str, Any]:
    """Elasticities (central differences) and one-at-a-time swings at the base scenario (tornado data)."""
    P = space.dim
    step = np.where(base != 0, LOCAL_STEP * np.abs(base), LOCAL_STEP * (space.upper - space.lower))
    out: dict[str, Any] = {}
    for c, m in enumerate(metrics):
        y0 = Y[0, c]
        rows: dict[str, Any] = {}
        for i, path in enumerate(space.paths):
            lo_r, hi_r = 1 + 2 * i, 2 + 2 * i
            sw_lo, sw_hi = 1 + 2 * P + 2 * i, 2 + 2 * P + 2 * i
            deriv = (Y[hi_r, c] - Y[lo_r, c]) / (2 * step[i]) if ok[lo_r] and ok[hi_r] else math.nan
            elast = deriv * base[i] / y0 if ok[0] and y0 != 0 and math.isfinite(deriv) else math.nan
            rows[path] = {
                "derivative": finite(deriv),
                "elasticity": finite(elast),
                "at_lower": finite(Y[sw_lo, c]) if ok[sw_lo] else None,
                "at_upper": finite(Y[sw_hi, c]) if ok[sw_hi] else None,
            }
        swing = {
            p: abs(r["at_upper"] - r["at_lower"]) if r["at_upper"] is not None and r["at_lower"] is not None else -1.0
            for p, r in rows.items()
        }  # an undefined swing ranks last
        out[m] = {
            "base": finite(y0) if ok[0] else None,
            "parameters": rows,
            "ranking": sorted(rows, key=lambda p: -swing[p]),
        }
    return out


def sobol_indices(
    space: Space, n: int, metrics: tuple[str, ...], Y: np.ndarray, ok: np.ndarray, seed: int
) -> dict[str, Any]:
    """First-order and total Sobol indices with 95 % bootstrap confidence half-widths (SALib)."""
    from SALib.analyze import sobol as sobol_analyze

    out: dict[str, Any] = {}
    for c, m in enumerate(metrics):
        if not np.all(ok & np.isfinite(Y[:, c])):
            out[m] = None  # the estimators need every row of the design
            continue
        res = sobol_analyze.analyze(
            salib_problem(space), Y[:, c], calc_second_order=False, num_resamples=200, conf_level=0.95, seed=seed
        )
        out[m] = {
            p: {
                "S1": finite(res["S1"][i]),
                "S1_conf": finite(res["S1_conf"][i]),
                "ST": finite(res["ST"][i]),
                "ST_conf": finite(res["ST_conf"][i]),
            }
            for i, p in enumerate(space.paths)
        }
    return out


def finite(x: float) -> float | None:
    """``x`` as a float, None when it is not finite (JSON has no NaN)."""
    x = float(x)
    return x if math.isfinite(x) else None
