# SPDX-License-Identifier: BSD-3-Clause
"""The calibration task, run in a worker: least-squares fit of scenario parameters to a stored pulse's record."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import least_squares
from sqlalchemy.orm import Session

from solver import cfc_filter, integrate, remove_bias, severity, simulate

from ..kit import worker
from ..kit.db import session_scope, utcnow
from ..kit.schemas import Advice
from ..pulses import repository as pulses_repo
from ..pulses.service import mean_of, select_channels
from ..simulations.build import build_run
from ..simulations.parameters import apply, set_values
from ..simulations.schemas import Scenario
from . import repository as repo
from .scenario import base_document, body_of, fitted_parameters, start_values
from .schemas import CalibrationRequest

PROGRESS_EVERY = 0.25  # s between progress writes


def _forward(t: np.ndarray, a: np.ndarray, v0: float, target: str) -> np.ndarray:
    if target == "acceleration":
        return a
    _, x = integrate(t, a, v0=v0)
    return x


def _kinematics(t: np.ndarray, a: np.ndarray, v0: float, cfc: int | None) -> dict[str, float | None]:
    m = severity(
        t,
        a,
        impact_speed=v0,
        cfc=cfc,
        integration_cfc=cfc,
        clip_cfc=cfc,
        hic_cfc=None,
        asi_cfc=None,
        asi_method="en1317-1998",
    ).metrics
    return {
        "dynamic_crush": m["dynamic_crush"].value,
        "time_of_dynamic_crush": m["dynamic_crush"].times.get("t_peak"),
        "peak_deceleration": m["peak_deceleration"].value,
        "time_of_peak_deceleration": m["peak_deceleration"].times["t_peak"],
    }


@dataclass(frozen=True)
class Measured:
    """The measured record as fitted: time from first contact [s], filtered acceleration, and the target."""

    t: np.ndarray
    acceleration: np.ndarray
    impact_speed: float
    window: np.ndarray  # samples inside the fitted window
    target: np.ndarray  # crush [m] or acceleration [m/s^2] over the window
    scale: float
    dt: float | None
    cfc: int | None


def measured(req: CalibrationRequest, session: Session) -> Measured | None:
    """The pulse's record prepared as the request says (bias, filter, window); None if the pulse is gone."""
    pulse = pulses_repo.get_pulse(session=session, pulse_id=req.pulse_id)
    if pulse is None:
        return None
    chans = select_channels(pulse, req.channels, source="body", pointer="/channels")
    t_all, a_all = mean_of(chans, source="body", pointer="/channels")
    if req.bias and np.any(t_all < 0):
        a_all, _ = remove_bias(t_all, a_all)
    dt = chans[0].sample_interval
    cfc = None if req.cfc == "none" else int(req.cfc)
    a_f = cfc_filter(a_all, dt, cfc) if cfc is not None and dt is not None else a_all
    keep = t_all >= -1e-9 * (dt or 1e-4)
    t, a = t_all[keep], a_f[keep]
    t = t - t[0]
    window = (t >= req.window.start - 1e-12) & (t <= req.window.end + 1e-12)
    y = _forward(t, a, pulse.impact_speed, req.target)[window]
    return Measured(t, a, pulse.impact_speed, window, y, float(np.max(np.abs(y))) or 1.0, dt, cfc)


class Fit:
    """The residual of a set of parameter values, from runs of the solver model (no scenario rebuilt per run)."""

    def __init__(self, req: CalibrationRequest, m: Measured, progress: Callable[[dict[str, Any]], None]) -> None:
        self.req, self.m, self.progress = req, m, progress
        self.doc = base_document(req, m.impact_speed)
        scenario = Scenario.model_validate(self.doc)
        self.params = fitted_parameters(req, scenario)
        self.x0 = start_values(req, self.doc, self.params)
        self.lo = np.array([p.lower for p in req.parameters])
        self.hi = np.array([p.upper for p in req.parameters])
        self.run = build_run(scenario)
        self.h = m.dt or 1e-4
        self.body = body_of(req, scenario)
        self.state = _State(best_x=list(self.x0))

    def simulated(self, values: np.ndarray, end: float) -> tuple[np.ndarray, np.ndarray, float] | None:
        """Time, filtered forward acceleration and impact speed of the fitted body, or None if the run fails."""
        model = apply(self.run, self.params, values).model
        res = simulate(model, end, self.h)
        if not res.success:
            return None
        i = list(res.body_names).index(self.body)
        acc = -np.asarray(res.acceleration[i])
        if self.m.cfc is not None:
            acc = cfc_filter(acc, self.h, self.m.cfc)
        return np.asarray(res.t), acc, float(-res.velocity[i][0])

    def residual(self, u: np.ndarray) -> np.ndarray:
        """Simulated minus measured over the window, scaled; a failed run scores 10 per point."""
        values = self.lo + np.clip(u, 0, 1) * (self.hi - self.lo)
        t_fit = self.m.t[self.m.window]
        try:
            out = self.simulated(values, float(t_fit[-1]) + self.h)
        except ValueError:  # the solver refuses these values
            out = None
        st = self.state
        st.evaluations += 1
        if out is None:
            r = np.full(t_fit.size, 10.0)
        else:
            ts, acc, vs = out
            y = np.interp(t_fit, ts, _forward(ts, acc, vs, self.req.target))
            r = (y - self.m.target) / self.m.scale
        cost = 0.5 * float(r @ r)
        if cost < st.best:
            st.best, st.best_x = cost, [float(v) for v in values]
        now = time.monotonic()
        if now - st.last > PROGRESS_EVERY:
            st.last = now
            self.progress(_progress(st, self.req))
        return r


def _failed(
    detail: str, code: str = "calibration-failed", title: str = "Calibration failed", status: int = 422
) -> dict[str, Any]:
    return {
        "ok": False,
        "problem": {
            "type": f"https://crashlpm.dev/problems/{code}",
            "title": title,
            "status": status,
            "detail": detail,
        },
    }


def run_calibration(
    session: Session, request: dict[str, Any], progress: Callable[[dict[str, Any]], None]
) -> dict[str, Any]:
    """Fit the request's parameters; returns the result or a problem (never raises for a bad fit)."""
    req = CalibrationRequest.model_validate(request)
    m = measured(req, session)
    if m is None:
        return _failed(f"pulse {req.pulse_id} was deleted", "pulse-gone", "Pulse gone", 409)
    fit = Fit(req, m, progress)
    u0 = (np.array(fit.x0) - fit.lo) / (fit.hi - fit.lo)
    try:
        # finite-difference Jacobian runs are not counted by max_nfev: budget them here
        sol = least_squares(
            fit.residual,
            u0,
            bounds=(0.0, 1.0),
            x_scale="jac",
            max_nfev=max(1, req.max_evaluations // (len(fit.params) + 1)),
            xtol=1e-10,
            ftol=1e-10,
            gtol=1e-10,
        )
    except ValueError as exc:
        return _failed(str(exc))
    values = fit.lo + np.clip(sol.x, 0, 1) * (fit.hi - fit.lo)
    final = fit.simulated(values, float(m.t[-1]))
    if final is None:
        return _failed("the fitted scenario does not solve")
    result = _result(fit, sol, values, final)
    return {"ok": True, "result": result, "progress": _progress(fit.state, req) | {"finished": True}}


def _standard_errors(fit: Fit, sol: Any, r: np.ndarray) -> list[float | None]:
    """1-sigma errors from the Jacobian, (J^T J)^-1 s^2; None where a parameter is not identifiable."""
    p = len(fit.params)
    s2 = float(r @ r) / max(r.size - p, 1)
    J = sol.jac * fit.m.scale / (fit.hi - fit.lo)  # d r / d value
    jtj = J.T @ J
    if np.linalg.matrix_rank(jtj) != p:
        return [None] * p
    cov = s2 * np.linalg.inv(jtj)
    return [float(np.sqrt(c)) if c >= 0 and np.isfinite(c) else None for c in np.diag(cov)]


def _relative(simulated: float | None, measured: float | None) -> float | None:
    """``simulated / measured - 1``; None where either is undefined or the measurement is zero."""
    if simulated is None or measured is None or measured == 0:
        return None
    return float(simulated / measured - 1)


def _result(fit: Fit, sol: Any, values: np.ndarray, final: tuple[np.ndarray, np.ndarray, float]) -> dict[str, Any]:
    req, m = fit.req, fit.m
    r = sol.fun * m.scale
    errors = _standard_errors(fit, sol, r)
    ts, acc, vs = final
    y_meas = m.target
    y_sim = np.interp(m.t[m.window], ts, _forward(ts, acc, vs, req.target))
    resid = y_sim - y_meas
    sst = float(np.sum((y_meas - y_meas.mean()) ** 2))
    pearson = float(np.corrcoef(y_sim, y_meas)[0, 1]) if np.std(y_sim) > 0 and np.std(y_meas) > 0 else 0.0
    meas = _kinematics(m.t, m.acceleration, m.impact_speed, None)
    sim_m = _kinematics(ts, acc, vs, None)
    rel = {f"{k}_relative_error": _relative(sim_m[k], meas[k]) for k in meas}
    fitted = Scenario.model_validate(set_values(fit.doc, fit.params, values))
    fitted.name = f"{req.name} (fitted)"
    r_squared = 1.0 - float(resid @ resid) / sst if sst > 0 else 0.0
    parameters = [
        {
            "path": q.path,
            "value": float(v),
            "standard_error": e,
            "lower": q.lower,
            "upper": q.upper,
            "initial": float(x),
            "at_bound": bool(np.isclose(v, q.lower, rtol=1e-9, atol=0) or np.isclose(v, q.upper, rtol=1e-9, atol=0)),
        }
        for q, v, e, x in zip(req.parameters, values, errors, fit.x0, strict=True)
    ]
    out: dict[str, Any] = {
        "parameters": parameters,
        "residual": {
            "rms": float(np.sqrt(np.mean(resid**2))),
            "cost": float(0.5 * resid @ resid),
            "n_points": float(r.size),
        },
        "correlation": {
            "pearson": pearson,
            "r_squared": r_squared,
            "nrmse": float(np.sqrt(np.mean(resid**2)) / m.scale),
        },
        "metrics": {"measured": meas, "simulated": sim_m, "relative_error": rel},
        "status": int(sol.status),
        "message": str(sol.message),
        "evaluations": fit.state.evaluations,
        "fitted_scenario": fitted.model_dump(mode="json"),
    }
    out["warnings"] = calibration_warnings(parameters, int(sol.status), r_squared, req.max_evaluations)
    out["converged"] = sol.status > 0 and r_squared >= POOR_FIT
    return out


#: a fit whose coefficient of determination is below this explains little of the measurement
POOR_FIT = 0.5


def calibration_warnings(
    parameters: list[dict[str, Any]], status: int, r_squared: float, max_evaluations: int
) -> list[dict[str, Any]]:
    """Why a fit may not be trusted: its evaluation limit, a parameter on a bound, a poor R²."""
    warns: list[Advice] = []
    if status <= 0:
        warns.append(
            Advice(
                code="iteration_limit",
                pointer="/max_evaluations",
                message=f"the fit stopped at its limit of {max_evaluations} evaluations before converging",
                hint="raise max_evaluations or start nearer the answer",
            )
        )
    for i, q in enumerate(parameters):
        if q["at_bound"]:
            side = "lower" if math.isclose(q["value"], q["lower"], rel_tol=1e-9) else "upper"
            warns.append(
                Advice(
                    code="on_bound",
                    pointer=f"/parameters/{i}/{side}",
                    message=f"{q['path']} ends on its {side} bound {q[side]:g}",
                    hint=f"widen the range of {q['path']} past its {side} bound, or check the model",
                )
            )
    if r_squared < POOR_FIT:
        warns.append(
            Advice(
                code="poor_fit",
                pointer="/window",
                message=f"the fit explains little of the measurement: R² = {r_squared:.3g} (below {POOR_FIT})",
                hint="check the target, window, pulse channels and parameters; the model may not fit this test",
            )
        )
    return [w.model_dump() for w in warns]


def execute(cal_id: str) -> bool:
    """Worker entry point: run one calibration, reporting progress and storing its outcome; True if it succeeded."""
    sessions = worker.sessions()

    def progress(p: dict[str, Any]) -> None:
        with session_scope(sessions) as s:
            repo.save_progress(session=s, cal_id=cal_id, progress=p, now=utcnow())

    with session_scope(sessions) as s:
        cal = repo.get_calibration(session=s, cal_id=cal_id)
        request = dict(cal.request) if cal is not None else None
    if request is None:
        return False
    with session_scope(sessions) as s:
        outcome = run_calibration(s, request, progress)
    with session_scope(sessions) as s:
        if outcome["ok"]:
            repo.save_calibration(
                session=s,
                cal_id=cal_id,
                result=outcome["result"],
                progress=outcome["progress"],
                now=utcnow(),
                pid=os.getpid(),
            )
        else:
            repo.mark_failed(session=s, cal_id=cal_id, problem=outcome["problem"], now=utcnow(), pid=os.getpid())
    return bool(outcome["ok"])


@dataclass
class _State:
    best_x: list[float]
    evaluations: int = 0
    best: float = np.inf
    last: float = 0.0


def _progress(state: _State, req: CalibrationRequest) -> dict[str, Any]:
    return {
        "evaluations": state.evaluations,
        "max_evaluations": req.max_evaluations,
        "cost": None if not np.isfinite(state.best) else state.best,
        "parameters": dict(zip([p.path for p in req.parameters], state.best_x, strict=True)),
    }
