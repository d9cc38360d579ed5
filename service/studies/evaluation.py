# SPDX-License-Identifier: BSD-3-Clause
"""Evaluating a study's rows: vectorised by :func:`solver.batch_peaks` where the model allows, else run by run."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from solver import PEAK_KEYS, LinearModel, batch_peaks, simulate

from ..simulations.build import Run
from ..simulations.metrics import flat_metrics, metrics_of
from ..simulations.parameters import Parameter, apply, batch_columns

Columns = list[list[tuple[str, int]]]  # per parameter, the batch arrays and columns it sets


def batch_plan(run: Run, params: list[Parameter], metrics: tuple[str, ...]) -> Columns | None:
    """Where each parameter lands in :func:`solver.batch_peaks`' arrays, or None if the rows need full runs."""
    model = run.model
    if not isinstance(model, LinearModel):
        return None
    if any(m.split(".", 1)[0] not in model.body_names or m.split(".", 1)[1] not in PEAK_KEYS for m in metrics):
        return None
    if _base_arrays(model)["duration"][0] >= run.end_time:
        return None
    columns = [batch_columns(model, p) for p in params]
    if any(c is None for c in columns):
        return None
    return [c for c in columns if c is not None]


def _base_arrays(model: LinearModel) -> dict[str, np.ndarray]:
    pulses = [ld.pulse for ld in model.loads]
    return {
        "masses": model.masses,
        "stiffness": model.stiffnesses,
        "damping": model.dampings,
        "initial_displacement": model.x0,
        "initial_velocity": model.v0,
        "peak_force": np.array([float(getattr(p, "peak_force", np.nan)) for p in pulses]),
        "duration": np.array([float(getattr(pulses[0], "duration", np.nan))]) if pulses else np.zeros(1),
    }


@dataclass(frozen=True)
class Evaluator:
    """Metrics of the base run with parameter values set; sent to the workers with each chunk."""

    run: Run
    params: tuple[Parameter, ...]
    metrics: tuple[str, ...]
    columns: Columns | None

    @classmethod
    def of(cls, run: Run, params: list[Parameter], metrics: tuple[str, ...]) -> Evaluator:
        """The evaluator of a study: vectorised when :func:`batch_plan` finds a plan."""
        return cls(run, tuple(params), metrics, batch_plan(run, params, metrics))

    @property
    def vectorised(self) -> bool:
        """Whether rows go through :func:`solver.batch_peaks`."""
        return self.columns is not None

    def __call__(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Metrics (m, M) and success flags (m,) of parameter rows X (m, P)."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        return self._batch(X) if self.columns is not None else self._loop(X)

    def _batch(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        assert self.columns is not None and isinstance(self.run.model, LinearModel)
        m = X.shape[0]
        args = {k: np.repeat(v[None, :], m, axis=0) for k, v in _base_arrays(self.run.model).items()}
        for i, hits in enumerate(self.columns):
            for name, j in hits:
                args[name][:, j] = X[:, i]
        wanted: dict[str, set[str]] = {}
        for name in self.metrics:
            body, key = name.split(".", 1)
            wanted.setdefault(f"{body}.{key.rsplit('_', 1)[1]}", set()).add("max" if "max_" in key else "min")
        extrema = [next(iter(w)) if len(w) == 1 else "both" for w in wanted.values()]
        try:
            bp = batch_peaks(self.run.model, end_time=self.run.end_time, channels=list(wanted), extrema=extrema, **args)
        except ValueError:
            return self._loop(X)  # some rows are out of the batch evaluator's domain: one by one
        Y = np.empty((m, len(self.metrics)))
        for c, name in enumerate(self.metrics):
            body, key = name.split(".", 1)
            q = key.split("_")[-1]
            src = {"max_": bp.max, "t_max_": bp.t_max, "min_": bp.min, "t_min_": bp.t_min}[key[: -len(q)]]
            Y[:, c] = src[:, bp.column(f"{body}.{q}")]
        ok = np.all(np.isfinite(Y), axis=1)
        Y[~ok] = np.nan
        return Y, ok

    def _loop(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One full run per row; a row whose solve fails is not ok, a metric a run does not define is NaN."""
        Y = np.full((X.shape[0], len(self.metrics)), np.nan)
        ok = np.zeros(X.shape[0], bool)
        for r, x in enumerate(X):
            try:
                run = apply(self.run, self.params, x)
                res = simulate(run.model, run.end_time, run.output_interval)
                if not res.success:
                    continue
                flat = flat_metrics(metrics_of(res))
            except Exception:  # an invalid or unsolvable row fails alone, not the study
                continue
            Y[r] = [v if math.isfinite(v := flat.get(m, math.nan)) else math.nan for m in self.metrics]
            ok[r] = True
        return Y, ok


def evaluate_chunk(evaluator: Evaluator, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Worker entry point: metrics (m, M) and success flags (m,) of a chunk of parameter rows."""
    return evaluator(X)
