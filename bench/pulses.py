# SPDX-License-Identifier: BSD-3-Clause
"""Crash-pulse benchmark: every severity metric of a 3,500-sample channel, and exact HIC15 against the direct
all-windows reference.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/pulses.py`` (one core: BLAS threads are pinned to 1).

Data: NHTSA test 10146 channel 093 (the copy in ``tests/data/nhtsa-10146/``, or ``CRASHLPM_NHTSA_10146``); without it a
synthetic pulse of the same length is used (and the output says so).

- ``severity_3500``: one :func:`solver.severity` call on the 3,500-sample channel (bias already removed): the
  four filters (CFC 60, 180, 1000 and the ASI's 13 Hz) and all thirteen metrics, HIC15 and HIC36 exact.
- ``hic15_speed``: HIC15 of a 10,000-sample pulse (the magnitude of the channel at CFC 1000, in g, its first
  100 ms resampled linearly at 100 kHz, so a 15 ms window spans 1,500 samples): :func:`solver.hic` against
  :func:`solver.hic_reference`, the direct double loop over every window with sample ends.
- ``hic15_exact``: ``hic`` also finds windows whose ends lie between samples, so it is >= the reference (their
  gap is printed). The goal compares ``hic`` with the same direct reference run on the grid with ``hic``'s
  window ends inserted as samples (the interpolant unchanged): they must agree.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != os.path.dirname(os.path.abspath(__file__))]
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import math  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from solver import G0, SEVERITY_KEYS, cfc_filter, clip, hic, hic_reference, remove_bias, severity  # noqa: E402

DATA = Path(
    os.environ.get("CRASHLPM_NHTSA_10146") or Path(__file__).resolve().parents[1] / "tests" / "data" / "nhtsa-10146"
)
V0 = 57.09 / 3.6  # test 10146's impact speed [m/s]


def per_call(fn, repeat: int, number: int) -> float:
    """Median over ``repeat`` rounds of the mean time of ``number`` calls [s]."""
    rounds = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        rounds.append((time.perf_counter() - t0) / number)
    return statistics.median(rounds)


def channel() -> tuple[np.ndarray, np.ndarray, str]:
    """Time [s] and forward acceleration [m/s^2] of NHTSA 10146 channel 093, or a synthetic stand-in."""
    path = DATA / "v10146.093"
    if path.is_file():
        data = np.loadtxt(path)
        return data[:, 0], data[:, 1] * G0, f"NHTSA 10146 channel 093 ({path})"
    rng = np.random.default_rng(10146)
    t = (np.arange(3500) - 500) * 1e-4
    pulse = -400.0 * np.sin(math.pi * np.clip(t, 0.0, 0.08) / 0.08) ** 2
    return t, pulse + rng.normal(0.0, 20.0, t.size), "SYNTHETIC (NHTSA data missing): haversine 400 m/s^2 + noise"


def main() -> None:
    t, raw, label = channel()
    a, _ = remove_bias(t, raw)
    dt = float(np.mean(np.diff(t)))
    after = t >= 0

    def run() -> object:
        return severity(t, a, impact_speed=V0)

    res = severity(t, a, impact_speed=V0)
    t_sev = per_call(run, repeat=7, number=10)
    tz = t[after]
    a1000 = cfc_filter(a, dt, 1000)[after] / G0
    a180 = cfc_filter(a, dt, 180)[after]
    parts = {
        "3 CFC filters (60, 180, 1000)": lambda: [cfc_filter(a, dt, c) for c in (60, 180, 1000)],
        "HIC15 + HIC36 (exact)": lambda: (hic(tz, a1000, window=0.015), hic(tz, a1000, window=0.036)),
        "3 ms clips (CFC 180)": lambda: clip(tz, -a180),
    }
    print(f"Channel: {label}, {t.size} samples at {dt * 1e6:.0f} us")
    print(f"  severity(): 4 filters + {len(SEVERITY_KEYS)} metrics    {t_sev * 1e3:8.2f} ms per call")
    for name, fn in parts.items():
        print(f"    of which {name:<28s} {per_call(fn, repeat=5, number=5) * 1e3:8.2f} ms")
    print(
        "  "
        + ", ".join(
            f"{k} {m.value:.6g}"
            for k, m in res.metrics.items()
            if k in ("peak_deceleration", "dynamic_crush", "hic15", "hic36", "asi")
        )
    )

    # HIC15 over 10,000 samples: |CFC 1000 channel| in g from t = 0 (HIC interpolates the magnitudes of the
    # samples), resampled linearly at 100 kHz: the same interpolant as its 10 kHz samples
    n = 10_000
    tf = np.arange(n) * 1e-5
    af = np.interp(tf, tz, np.abs(a1000))
    exact = hic(tf, af, window=0.015)
    ref = hic_reference(tf, af, window=0.015)
    t_hic = per_call(lambda: hic(tf, af, window=0.015), repeat=7, number=3)
    t_ref = per_call(lambda: hic_reference(tf, af, window=0.015), repeat=3, number=1)
    assert exact.t1 is not None and exact.t2 is not None and ref.t1 is not None
    gap = (exact.value - ref.value) / exact.value
    tt = np.sort(np.concatenate((tf, [exact.t1, exact.t2])))
    ref_at = hic_reference(tt, np.interp(tt, tf, af), window=0.015)
    rel = abs(exact.value - ref_at.value) / exact.value
    keep = tz <= 0.1 + 1e-12
    same = hic(tz[keep], a1000[keep], window=0.015)  # the same interpolant on its 10 kHz samples
    rel_grid = abs(same.value - exact.value) / exact.value
    speed = t_ref / t_hic
    print(f"HIC15 of a {n}-sample pulse (first 100 ms of |CFC 1000 channel| in g, resampled at 100 kHz)")
    print(
        f"  hic (exact, continuous windows)  {t_hic * 1e3:8.2f} ms   HIC15 {exact.value:.10f} "
        f"[{exact.t1 * 1e3:.5f}, {exact.t2 * 1e3:.5f}] ms"
    )
    print(
        f"  hic_reference (sample windows)   {t_ref * 1e3:8.2f} ms   HIC15 {ref.value:.10f} "
        f"[{ref.t1 * 1e3:.5f}, {ref.t2 * 1e3:.5f}] ms   ratio {speed:.1f}x"
    )
    print(f"  hic - hic_reference: {gap:.2e} relative (>= 0: the best window ends between samples)")
    print(f"  hic_reference with hic's window ends as samples: HIC15 {ref_at.value:.10f}, rel diff {rel:.2e}")
    print(f"  hic on the 10 kHz samples of the same interpolant ({int(keep.sum())} samples): rel diff {rel_grid:.2e}")
    sev_ms = t_sev * 1e3
    print(f"GOAL hic15_exact: {rel:.2e} (goal <= 1e-9) {'met' if rel <= 1e-9 and gap >= -1e-12 else 'missed'}")
    print(f"GOAL hic15_speed: {speed:.1f}x (goal >= 10x) {'met' if speed >= 10 else 'missed'}")
    print(f"GOAL severity_3500: {sev_ms:.2f} ms (goal <= 50 ms) {'met' if sev_ms <= 50 else 'missed'}")


if __name__ == "__main__":
    main()
