# SPDX-License-Identifier: BSD-3-Clause
"""Solver benchmark: paper scenario against solve_ivp RK45 and odeint, and batch throughput.

Run: ``.venv/bin/python bench/solver.py`` (one core: BLAS threads are pinned to 1). The single-run ratios are
medians over nine rounds in which the three solvers alternate; the cost of the paper's peaks and energies (what a
stored run computes) is a median over nine rounds in which it alternates with the raw solve; the batch figures are
medians over five rounds in which the batch and the odeint loop alternate.
"""

from __future__ import annotations

import os
import sys

# this file is named like the package it measures: import the package, not this script
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != os.path.dirname(os.path.abspath(__file__))]
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import math  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import mpmath  # noqa: E402
import numpy as np  # noqa: E402
from scipy.integrate import odeint, solve_ivp  # noqa: E402

from solver import batch_peaks, paper_model, simulate  # noqa: E402

END, H = 2.0, 1e-3
F, T = 72_000.0, 0.2


def per_call(fn, repeat: int, number: int) -> float:
    """Median over ``repeat`` rounds of the mean time of ``number`` calls [s]."""
    rounds = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        rounds.append((time.perf_counter() - t0) / number)
    return statistics.median(rounds)


def baseline_problem(model):
    A, Bz = model.state_matrices()
    b = Bz[:, 0]
    w = math.pi / T

    def rhs(t, z):
        return A @ z + b * (F * math.sin(w * t) if t < T else 0.0)

    return A, b, rhs


def kinematics(model, Z, t):
    """Displacement, velocity and acceleration rows (12 x n_samples) from states."""
    A, b, _ = baseline_problem(model)
    n = len(model.bodies)
    u = np.where(t < T, F * np.sin(math.pi * t / T), 0.0)
    acc = A[n:] @ Z + np.outer(b[n:], u)
    return np.vstack([Z[:n], Z[n:], acc])


def worst_rel(a, ref):
    return float(np.max(np.max(np.abs(a - ref), axis=1) / np.max(np.abs(ref), axis=1)))


def mp_reference(model, idx, t):
    """40-digit states at grid indices ``idx`` from the augmented matrix exponential."""
    mpmath.mp.dps = 40
    A, b, _ = baseline_problem(model)
    n2 = A.shape[0]
    Aa = mpmath.zeros(n2 + 2, n2 + 2)
    for i in range(n2):
        for j in range(n2):
            Aa[i, j] = mpmath.mpf(A[i, j])
        Aa[i, n2] = mpmath.mpf(b[i]) * F
    w = mpmath.pi / mpmath.mpf(T)
    Aa[n2, n2 + 1], Aa[n2 + 1, n2] = w, -w
    za = mpmath.zeros(n2 + 2, 1)
    za[n2 + 1] = 1
    zT = mpmath.expm(Aa * mpmath.mpf(T)) * za
    free = Aa.copy()
    free[n2, n2 + 1] = free[n2 + 1, n2] = 0
    out = np.zeros((n2, len(idx)))
    for k, i in enumerate(idx):
        ti = mpmath.mpf(i) * mpmath.mpf(H)
        zi = mpmath.expm(Aa * ti) * za if ti < T else mpmath.expm(free * (ti - T)) * zT
        out[:, k] = [float(zi[r]) for r in range(n2)]
    return out


def main() -> None:
    model = paper_model()
    t = np.arange(int(round(END / H)) + 1) * H
    n = len(model.bodies)
    A, b, rhs = baseline_problem(model)

    def ours():
        r = simulate(model, END, H)
        return r.displacement, r.velocity, r.acceleration

    def ours_with_model():
        r = simulate(paper_model(), END, H)
        return r.displacement, r.velocity, r.acceleration

    def rk45():
        s = solve_ivp(rhs, (0.0, END), np.zeros(2 * n), t_eval=t)
        return kinematics(model, s.y, t)

    def lsoda():
        y = odeint(lambda z, tt: rhs(tt, z), np.zeros(2 * n), t)
        return kinematics(model, y.T, t)

    ours()
    t_ours_model = per_call(ours_with_model, 7, 200)
    # the three alternate round by round, so that a drift in machine speed moves all sides of a ratio together
    rounds: dict[str, list[float]] = {"ours": [], "rk45": [], "odeint": []}
    for _ in range(9):
        for name, fn, number in (("ours", ours, 100), ("odeint", lsoda, 5), ("rk45", rk45, 1)):
            t0 = time.perf_counter()
            for _ in range(number):
                fn()
            rounds[name].append((time.perf_counter() - t0) / number)
    t_ours, t_rk45, t_odeint = (statistics.median(rounds[k]) for k in ("ours", "rk45", "odeint"))
    ratio_rk45 = statistics.median(b / a for a, b in zip(rounds["ours"], rounds["rk45"], strict=True))
    ratio_odeint = statistics.median(b / a for a, b in zip(rounds["ours"], rounds["odeint"], strict=True))

    def with_peaks():
        r = simulate(paper_model(), END, H)
        return r.peaks, r.energy

    with_peaks()
    # the solve with its exact peaks and energy integrals against the raw solve, alternating round by round
    peak_rounds: list[tuple[float, float]] = []
    for _ in range(9):
        peak_rounds.append((per_call(with_peaks, 1, 20), per_call(ours_with_model, 1, 100)))
    t_peaks = statistics.median(p for p, _ in peak_rounds)
    peaks_ratio = statistics.median(p / q for p, q in peak_rounds)

    r = simulate(model, END, H)
    mine = np.vstack([r.displacement, r.velocity, r.acceleration])
    err_rk45, err_odeint = worst_rel(rk45(), mine), worst_rel(lsoda(), mine)
    idx = [1, 37, 150, 199, 200, 201, 333, 777, 1500, 2000]
    ref = mp_reference(model, idx, t)
    u_idx = np.where(t[idx] < T, F * np.sin(math.pi * t[idx] / T), 0.0)
    ref_full = np.vstack([ref, A[n:] @ ref + np.outer(b[n:], u_idx)])
    scale = np.max(np.abs(mine), axis=1)
    err_ours = float(np.max(np.max(np.abs(mine[:, idx] - ref_full), axis=1) / scale))

    print("Paper scenario, 2 s at 1 ms (2001 samples), displacement/velocity/acceleration of 4 bodies")
    print(f"  crashlpm simulate        {t_ours * 1e6:9.1f} us   (model built per call: {t_ours_model * 1e6:.1f} us)")
    print(
        f"  solve_ivp RK45 default   {t_rk45 * 1e6:9.1f} us   ratio {ratio_rk45:7.1f}x   "
        f"worst rel. error {err_rk45:.2e}"
    )
    print(
        f"  odeint (LSODA) default   {t_odeint * 1e6:9.1f} us   ratio {ratio_odeint:7.1f}x   "
        f"worst rel. error {err_odeint:.2e}"
    )
    print(f"  crashlpm worst relative error against 40-digit matrix exponentials: {err_ours:.2e}")
    print(
        f"  with .peaks and .energy  {t_peaks * 1e6:9.1f} us   {peaks_ratio:.1f}x the raw solve (model built per call, "
        "median ratio of 9 rounds: " + ", ".join(f"{p / q:.1f}" for p, q in peak_rounds) + ")"
    )

    rng = np.random.default_rng(2026)
    S = 10_000
    f = lambda shape: rng.uniform(0.5, 2.0, shape)  # noqa: E731
    kw = {
        "masses": np.diag(model.M) * f((S, 4)),
        "stiffness": model.stiffnesses * f((S, 6)),
        "damping": model.dampings * f((S, 6)),
        "peak_force": F * f((S, 1)),
        "duration": T * f(S),
    }
    batch_peaks(model, **{k: v[:64] for k, v in kw.items()})
    loop_n = 200

    def odeint_loop() -> float:
        t0 = time.perf_counter()
        for s in range(loop_n):
            m = kw["masses"][s]
            K = np.einsum("ei,e,ej->ij", model.D, kw["stiffness"][s], model.D)
            C = np.einsum("ei,e,ej->ij", model.D, kw["damping"][s], model.D)
            As = np.block([[np.zeros((n, n)), np.eye(n)], [-K / m[:, None], -C / m[:, None]]])
            Fs, Ts = kw["peak_force"][s, 0], kw["duration"][s]
            bs = np.zeros(2 * n)
            bs[n] = 1.0 / m[0]

            def rhs_s(z, tt, As=As, bs=bs, Fs=Fs, Ts=Ts):
                return As @ z + bs * (Fs * math.sin(math.pi * tt / Ts) if tt < Ts else 0.0)

            y = odeint(rhs_s, np.zeros(2 * n), t)
            acc = As[n:] @ y.T + np.outer(bs[n:], np.where(t < Ts, Fs * np.sin(math.pi * t / Ts), 0.0))
            np.max(y, axis=0), np.min(y, axis=0), acc.max(axis=1), acc.min(axis=1)
        return (time.perf_counter() - t0) / loop_n

    # the batch and the odeint loop alternate round by round, like the single-run comparison above
    batch_rounds: list[tuple[float, float]] = []
    for _ in range(5):
        t0 = time.perf_counter()
        bp = batch_peaks(model, **kw)
        batch_rounds.append((time.perf_counter() - t0, odeint_loop()))
    t_batch = statistics.median(b for b, _ in batch_rounds)
    t_loop = statistics.median(lp for _, lp in batch_rounds)
    batch_ratio = statistics.median(S * lp / b for b, lp in batch_rounds)
    fallback = int(np.sum(bp.method != "modal"))
    rate = S / t_batch
    print(f"Batch: {S} random scenarios (each parameter x U(0.5, 2)), exact peaks of 12 body channels, one core")
    print(
        f"  batch_peaks              {t_batch:7.3f} s    {rate:9.0f} scenarios/s   ({fallback} fell back; "
        "median of 5 rounds: " + ", ".join(f"{S / b:.0f}" for b, _ in batch_rounds) + ")"
    )
    print(
        f"  odeint loop (first {loop_n}) {t_loop * 1e3:7.2f} ms/scenario  {1 / t_loop:9.0f} scenarios/s   "
        f"median ratio {batch_ratio:6.1f}x (" + ", ".join(f"{S * lp / b:.1f}" for b, lp in batch_rounds) + ")"
    )

    def goal(name, measured, target, ok, fmt):
        print(f"GOAL {name}: {fmt.format(measured)} (goal {target}) {'met' if ok else 'missed'}")

    goal("speedup_vs_odeint", ratio_odeint, ">= 30x", ratio_odeint >= 30, "{:.1f}x")
    goal("speedup_vs_rk45", ratio_rk45, ">= 500x", ratio_rk45 >= 500, "{:.1f}x")
    goal("worst_relative_error", err_ours, "< 1e-10", err_ours < 1e-10, "{:.2e}")
    goal("batch_throughput", rate, ">= 10000 scenarios/s/core", rate >= 10_000, "{:.0f} scenarios/s")
    goal("batch_vs_odeint_loop", batch_ratio, ">= 100x", batch_ratio >= 100, "{:.1f}x")


if __name__ == "__main__":
    main()
