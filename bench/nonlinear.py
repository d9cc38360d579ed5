# SPDX-License-Identifier: BSD-3-Clause
"""Crush-model benchmark: barrier-four-mass with the exact event solver against solve_ivp with event functions.

Run: ``.venv/bin/python bench/nonlinear.py`` (one core: BLAS threads are pinned to 1).

The baseline is :func:`solver.simulate_adaptive`: ``scipy.integrate.solve_ivp`` (RK45, rtol 1e-8, default atol)
integrating the element laws between terminal event functions, one per switching condition, plus an event on
the chassis velocity for the time of dynamic crush. The reference is the same integrator with DOP853 at
rtol 1e-13; its own uncertainty (its difference from rtol 1e-12) bounds how small an error can be resolved.
"""

from __future__ import annotations

import os
import sys

sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != os.path.dirname(os.path.abspath(__file__))]
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import statistics  # noqa: E402
import time  # noqa: E402

from solver import barrier_four_mass, simulate, simulate_adaptive  # noqa: E402

END, H = 0.15, 1e-4  # the barrier-four-mass preset's grid


def interleaved(fast, slow, rounds: int, number: int) -> tuple[float, float, float]:
    """Per-call times of ``fast`` (``number`` calls a round) and ``slow`` (one call), alternated round by round.

    Returns the median of each and the median of the per-round ratios: a machine whose speed drifts
    during the run moves both sides of a round together.
    """
    tf, ts, ratio = [], [], []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(number):
            fast()
        t1 = time.perf_counter()
        slow()
        t2 = time.perf_counter()
        tf.append((t1 - t0) / number)
        ts.append(t2 - t1)
        ratio.append(ts[-1] / tf[-1])
    return statistics.median(tf), statistics.median(ts), statistics.median(ratio)


def main() -> None:
    model = barrier_four_mass()

    def exact() -> float:
        res = simulate(model, END, H)
        assert res.impact is not None
        return res.impact.dynamic_crush

    def baseline() -> float:
        res = simulate_adaptive(model, END, H, method="RK45", rtol=1e-8, atol=None)
        assert res.dynamic_crush is not None
        return res.dynamic_crush

    crush = exact()
    crush_ivp = baseline()
    ref13 = simulate_adaptive(model, END, H, method="DOP853", rtol=1e-13, atol=1e-16)
    ref12 = simulate_adaptive(model, END, H, method="DOP853", rtol=1e-12, atol=1e-15)
    assert ref13.dynamic_crush is not None and ref12.dynamic_crush is not None
    ref = ref13.dynamic_crush
    ref_unc = abs(ref13.dynamic_crush - ref12.dynamic_crush)
    t_exact, t_ivp, speed = interleaved(exact, baseline, rounds=9, number=10)
    err_exact, err_ivp = abs(crush - ref), abs(crush_ivp - ref)
    res = simulate(model, END, H)
    print(f"barrier-four-mass, {END} s at {H * 1e3:g} ms ({res.t.size} samples), {len(res.events)} switching events")
    print(f"  exact event solver      {t_exact * 1e3:8.2f} ms/run   dynamic crush {crush:.15f} m")
    print(
        f"  solve_ivp RK45 1e-8     {t_ivp * 1e3:8.2f} ms/run   dynamic crush {crush_ivp:.15f} m   "
        f"(median ratio of 9 alternated rounds {speed:.1f}x)"
    )
    print(
        f"  reference DOP853 1e-13                       dynamic crush {ref:.15f} m "
        f"(uncertainty {ref_unc:.1e} m from rtol 1e-12)"
    )
    print(f"  difference in dynamic crush, solve_ivp - exact: {crush_ivp - crush:+.3e} m")
    print(f"  error vs reference: exact {err_exact:.1e} m, solve_ivp {err_ivp:.1e} m")
    accuracy = err_ivp / max(err_exact, ref_unc, 1e-300)
    print(f"GOAL speed_vs_solve_ivp_events: {speed:.1f}x (goal >= 20x) {'met' if speed >= 20 else 'missed'}")
    print(
        f"GOAL accuracy_vs_solve_ivp_events: {accuracy:.0f}x (goal >= 1000x) {'met' if accuracy >= 1000 else 'missed'}"
    )


if __name__ == "__main__":
    main()
