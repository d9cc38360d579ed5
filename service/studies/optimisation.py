# SPDX-License-Identifier: BSD-3-Clause
"""Optimisation studies: differential evolution under metric constraints, and a least-squares polish for targets."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import differential_evolution, least_squares

from ..kit.schemas import Advice
from .analysis import finite
from .design import Space
from .schemas import StudyRequest

Evaluate = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]  # X (m, P) -> (Y (m, M), ok (m,))


@dataclass
class OptimisationLog:
    """Every evaluated row (for the study table) and the best feasible point per generation."""

    history: list[dict[str, Any]] = field(default_factory=list)
    evaluations: int = 0
    best_x: np.ndarray | None = None
    best_y: np.ndarray | None = None
    best_score: float = math.inf


def penalised(req: StudyRequest, metrics: tuple[str, ...], Y: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Feasible rows score their objective; infeasible ones score above every feasible one, by violation."""
    m = Y.shape[0]
    if req.targets:
        err = np.zeros(m)
        for t in req.targets:
            scale = abs(t.value) if t.value != 0 else 1.0
            err += ((Y[:, metrics.index(t.metric)] - t.value) / scale) ** 2
        score = err
    else:
        assert req.objective is not None
        f = Y[:, metrics.index(req.objective.metric)]
        f = np.abs(f) if req.objective.absolute else f
        score = f if req.objective.sense == "min" else -f
    viol = np.zeros(m)
    for con in req.constraints:
        g = Y[:, metrics.index(con.metric)]
        scale = abs(con.value) if con.value != 0 else 1.0
        viol += np.maximum(0.0, (g - con.value) / scale if con.op == "<=" else (con.value - g) / scale)
    score = np.where(viol > 0, 1e12 * (1.0 + viol), score)
    return np.where(ok & np.isfinite(score), score, 1e30)


def optimise(
    req: StudyRequest,
    space: Space,
    metrics: tuple[str, ...],
    evaluate: Evaluate,
    record: Callable[[np.ndarray, np.ndarray, np.ndarray], None],
    cancelled: Callable[[], bool],
) -> dict[str, Any]:
    """Differential evolution (vectorised generations) under bound and metric constraints; targets add a polish.

    ``record(X, Y, ok)`` receives every evaluated generation; ``cancelled()`` stops at the next one.
    """
    log = OptimisationLog()

    class Stop(Exception):
        pass

    def run(U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if cancelled():
            raise Stop
        X = space.from_unit(U)
        Y, ok = evaluate(X)
        record(X, Y, ok)
        score = penalised(req, metrics, Y, ok)
        log.evaluations += X.shape[0]
        j = int(np.argmin(score))
        if score[j] < log.best_score:
            log.best_score, log.best_x, log.best_y = float(score[j]), X[j].copy(), Y[j].copy()
        return score, Y

    def population(Ut: np.ndarray) -> np.ndarray:
        score, _ = run(Ut.T)
        log.history.append(
            {
                "generation": len(log.history),
                "evaluations": log.evaluations,
                "best_score": finite(log.best_score),
                "feasible": log.best_score < 1e12,
            }
        )
        return score

    message, status, polished = "", "converged", False
    try:
        res = differential_evolution(
            population,
            [(0.0, 1.0)] * space.dim,
            vectorized=True,
            updating="deferred",
            seed=req.seed,
            maxiter=req.max_iterations,
            popsize=req.population,
            tol=req.tolerance,
            polish=False,
            init="latinhypercube",
        )
        message = str(res.message)
        status = "converged" if res.success else "stopped"
        if req.targets and log.best_x is not None:
            note, polished = _polish(req, space, metrics, run, log)
            message += "; " + note
    except Stop:
        status, message = "cancelled", "cancelled; the best point so far is reported"
    feasible = log.best_score < 1e12
    out: dict[str, Any] = {
        "status": status,
        "message": message,
        "evaluations": log.evaluations,
        "feasible": feasible,
        "history": log.history,
    }
    if log.best_x is not None and log.best_y is not None:
        by = log.best_y
        out["optimum"] = {
            "parameters": dict(zip(space.paths, map(float, log.best_x), strict=True)),
            "metrics": {m: finite(v) for m, v in zip(metrics, by, strict=True)},
        }
        out["constraints"] = [
            {
                "metric": c.metric,
                "op": c.op,
                "value": c.value,
                "achieved": finite(by[metrics.index(c.metric)]),
                "satisfied": bool(
                    by[metrics.index(c.metric)] <= c.value if c.op == "<=" else by[metrics.index(c.metric)] >= c.value
                ),
            }
            for c in req.constraints
        ]
        if req.objective is not None:
            f = by[metrics.index(req.objective.metric)]
            out["objective"] = {
                "metric": req.objective.metric,
                "sense": req.objective.sense,
                "absolute": req.objective.absolute,
                "value": finite(abs(f) if req.objective.absolute else f),
            }
        if req.targets:
            out["targets"] = [
                {
                    "metric": t.metric,
                    "target": t.value,
                    "achieved": finite(by[metrics.index(t.metric)]),
                    "relative_error": finite(
                        (by[metrics.index(t.metric)] - t.value) / (abs(t.value) if t.value != 0 else 1.0)
                    ),
                }
                for t in req.targets
            ]
    # a target study converges when its polish does: the evolution only gives it a start
    searched = polished if req.targets else status == "converged"
    out["warnings"] = optimisation_warnings(req, space, out, log.best_x, searched)
    missed = any(w["code"] == "target_missed" for w in out["warnings"])
    out["converged"] = searched and feasible and not missed
    return out


#: a parameter this close to a bound, in the unit cube of its range, is on it
ON_BOUND = 1e-6
#: a target missed by more than this relative error is worth a warning
TARGET_MISSED = 1e-2


def optimisation_warnings(
    req: StudyRequest, space: Space, out: dict[str, Any], best: np.ndarray | None, searched: bool
) -> list[dict[str, Any]]:
    """Why an optimum may not be the answer: iteration limit, parameter on a bound, infeasible, target missed."""
    warns: list[dict[str, Any]] = []

    def warn(code: str, pointer: str, message: str, hint: str) -> None:
        warns.append(Advice(code=code, pointer=pointer, message=message, hint=hint).model_dump())

    if out["status"] != "cancelled" and not searched:
        if req.targets:
            warn(
                "iteration_limit",
                "/targets",
                "the least-squares polish toward the targets stopped at its evaluation limit",
                "raise max_iterations for a better start, or narrow the parameter ranges",
            )
        else:
            warn(
                "iteration_limit",
                "/max_iterations",
                f"differential evolution stopped at its limit of {req.max_iterations} generations before converging",
                "raise max_iterations or loosen tolerance",
            )
    if not out["feasible"]:
        warn(
            "infeasible",
            "/constraints",
            "no evaluated point satisfies every constraint",
            "loosen the constraints or widen the ranges",
        )
    if best is not None:
        unit = space.to_unit(best[None, :])[0]
        for i, (path, u) in enumerate(zip(space.paths, unit, strict=True)):
            if u <= ON_BOUND or u >= 1 - ON_BOUND:
                side = "lower" if u <= ON_BOUND else "upper"
                warn(
                    "on_bound",
                    f"/parameters/{i}/{side}",
                    f"the optimum of {path} is on its {side} bound",
                    f"widen the range of {path} past its {side} bound",
                )
    for i, t in enumerate(out.get("targets", [])):
        err = t["relative_error"]
        if err is None or abs(err) > TARGET_MISSED:
            warn(
                "target_missed",
                f"/targets/{i}",
                f"{t['metric']} reaches {t['achieved']} for a target of {t['target']}",
                "widen the parameter ranges or add parameters",
            )
    return warns


def _polish(
    req: StudyRequest,
    space: Space,
    metrics: tuple[str, ...],
    run: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    log: OptimisationLog,
) -> tuple[str, bool]:
    """Bounded least squares on the target residuals from the best point, Jacobians in one batch each."""
    assert log.best_x is not None
    idx = [metrics.index(t.metric) for t in req.targets]
    tv = np.array([t.value for t in req.targets])
    scale = np.where(tv != 0, np.abs(tv), 1.0)
    h = 1e-6

    def resid_jac(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        U = np.vstack([u] + [u + h * np.eye(space.dim)[i] * (1 if u[i] + h <= 1 else -1) for i in range(space.dim)])
        _, Y = run(np.clip(U, 0, 1))
        R = (Y[:, idx] - tv) / scale
        steps = np.array([h if u[i] + h <= 1 else -h for i in range(space.dim)])
        return R[0], ((R[1:] - R[0]) / steps[:, None]).T

    cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def get(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = np.asarray(u).tobytes()
        if key not in cache:
            cache[key] = resid_jac(np.asarray(u))
        return cache[key]

    u0 = np.clip(space.to_unit(log.best_x), 0, 1)
    fit = least_squares(
        lambda u: np.nan_to_num(get(u)[0], nan=1e6),
        u0,
        jac=lambda u: get(u)[1],
        bounds=(0.0, 1.0),
        max_nfev=20,
        xtol=1e-12,
        ftol=1e-14,
        gtol=1e-14,
    )
    return f"least-squares polish: {fit.message}", bool(fit.status > 0)
