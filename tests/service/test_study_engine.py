# SPDX-License-Identifier: BSD-3-Clause
"""The study numerics against analytic truth: Ishigami Sobol indices, a constrained optimum, designs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from service.studies.analysis import sobol_indices
from service.studies.design import Space, design_chunks, design_size, saltelli_rows
from service.studies.optimisation import optimise
from service.studies.schemas import StudyRequest

from ..accuracy import SAME, assert_close_to_scale

ISHIGAMI_A, ISHIGAMI_B = 7.0, 0.1


def ishigami_truth() -> tuple[np.ndarray, np.ndarray]:
    """Closed-form first-order and total indices of the Ishigami function (Saltelli et al. 2008)."""
    a, b, pi = ISHIGAMI_A, ISHIGAMI_B, math.pi
    v1 = 0.5 * (1 + b * pi**4 / 5) ** 2
    v2 = a**2 / 8
    v13 = b**2 * pi**8 * (1 / 18 - 1 / 50)
    var = v1 + v2 + v13
    return np.array([v1, v2, 0.0]) / var, np.array([v1 + v13, v2, v13]) / var


def request(**kw: object) -> StudyRequest:
    body = {
        "kind": "sensitivity",
        "preset": "paper-2026",
        "parameters": [{"path": f"p.x{i}", "lower": -math.pi, "upper": math.pi} for i in range(3)],
    } | kw
    return StudyRequest.model_validate(body)


def test_sobol_indices_of_ishigami_match_closed_form():
    req = request(n=4096, seed=3)
    space = Space.of(req)
    X = saltelli_rows(space, 4096, seed=3)
    assert X.shape == (4096 * 5, 3)
    y = np.sin(X[:, 0]) + ISHIGAMI_A * np.sin(X[:, 1]) ** 2 + ISHIGAMI_B * X[:, 2] ** 4 * np.sin(X[:, 0])
    out = sobol_indices(space, 4096, ("f.value",), y[:, None], np.ones(y.size, bool), seed=3)["f.value"]
    s1, st_ = ishigami_truth()
    for i, p in enumerate(space.paths):
        # each estimate inside its 95 % interval (widened by 1.5 for the few-percent chance of a miss)
        assert abs(out[p]["S1"] - s1[i]) <= 1.5 * out[p]["S1_conf"] + 1e-3, (p, out[p], s1[i])
        assert abs(out[p]["ST"] - st_[i]) <= 1.5 * out[p]["ST_conf"] + 1e-3, (p, out[p], st_[i])
    assert out["p.x1"]["S1"] > out["p.x0"]["S1"] > out["p.x2"]["S1"]


def test_log_scale_maps_the_unit_cube_log_uniformly():
    req = StudyRequest.model_validate(
        {
            "kind": "sample",
            "preset": "paper-2026",
            "n": 4,
            "parameters": [
                {"path": "a.b", "lower": 1e3, "upper": 1e5, "scale": "log"},
                {"path": "c.d", "lower": -1, "upper": 1},
            ],
        }
    )
    space = Space.of(req)
    X = space.from_unit(np.array([[0.0, 0.0], [0.5, 0.5], [1.0, 1.0]]))
    assert_close_to_scale(X, [[1e3, -1], [1e4, 0], [1e5, 1]], [1e5, 1.0], SAME, what="from the unit cube")
    assert_close_to_scale(space.to_unit(X), [[0, 0], [0.5, 0.5], [1, 1]], rel=SAME, what="to the unit cube")


@pytest.mark.parametrize("sampler", ["lhs", "sobol", "halton"])
def test_sample_designs_are_deterministic_in_bounds_and_chunk_independent(sampler):
    body = {
        "kind": "sample",
        "preset": "paper-2026",
        "n": 1000,
        "sampler": sampler,
        "seed": 7,
        "parameters": [
            {"path": "a.b", "lower": 2.0, "upper": 5.0},
            {"path": "c.d", "lower": 1e-3, "upper": 1.0, "scale": "log"},
        ],
    }
    req = StudyRequest.model_validate(body)
    space = Space.of(req)
    whole = np.vstack(list(design_chunks(req, space, np.zeros(2), 1000)))
    again = np.vstack(list(design_chunks(req, space, np.zeros(2), 64)))
    np.testing.assert_array_equal(whole, again)
    assert whole.shape == (1000, 2)
    assert np.all((whole >= space.lower) & (whole <= space.upper))
    if sampler == "lhs":  # one point per stratum in every dimension
        U = space.to_unit(whole)
        for j in range(2):
            assert sorted(np.floor(U[:, j] * 1000).astype(int)) == list(range(1000))


def test_grid_is_the_full_factorial_in_order():
    req = StudyRequest.model_validate(
        {
            "kind": "grid",
            "preset": "paper-2026",
            "parameters": [{"path": "a.b", "values": [1, 2, 3]}, {"path": "c.d", "values": [10, 20]}],
        }
    )
    space = Space.of(req)
    rows = np.vstack(list(design_chunks(req, space, np.zeros(2), 4)))
    np.testing.assert_array_equal(rows, [[1, 10], [1, 20], [2, 10], [2, 20], [3, 10], [3, 20]])
    assert design_size(req) == 6


def analytic(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """f = (x - 1)^2 + (y - 2)^2 and g = x + y."""
    f = (X[:, 0] - 1) ** 2 + (X[:, 1] - 2) ** 2
    return np.column_stack([f, X[:, 0] + X[:, 1]]), np.ones(X.shape[0], bool)


def test_optimiser_finds_the_constrained_optimum_of_an_analytic_problem():
    # min (x-1)^2 + (y-2)^2 subject to x + y <= 2: the projection of (1, 2) on the line, (0.5, 1.5)
    req = StudyRequest.model_validate(
        {
            "kind": "optimize",
            "preset": "paper-2026",
            "seed": 4,
            "max_iterations": 300,
            "tolerance": 1e-10,
            "parameters": [{"path": "a.x", "lower": -3, "upper": 3}, {"path": "a.y", "lower": -3, "upper": 3}],
            "objective": {"metric": "f.value"},
            "constraints": [{"metric": "g.value", "op": "<=", "value": 2.0}],
        }
    )
    seen: list[int] = []
    out = optimise(
        req, Space.of(req), ("f.value", "g.value"), analytic, lambda X, Y, ok: seen.append(X.shape[0]), lambda: False
    )
    assert out["feasible"]
    x = out["optimum"]["parameters"]
    assert x["a.x"] == pytest.approx(0.5, abs=2e-3) and x["a.y"] == pytest.approx(1.5, abs=2e-3)
    assert out["objective"]["value"] == pytest.approx(0.5, abs=5e-3)
    assert out["constraints"][0]["achieved"] <= 2.0 and out["constraints"][0]["satisfied"]
    assert sum(seen) == out["evaluations"] == out["history"][-1]["evaluations"]
    best = [h["best_score"] for h in out["history"]]
    assert all(b2 <= b1 for b1, b2 in zip(best, best[1:], strict=False))  # the best never gets worse


def test_inverse_targets_are_hit_by_the_polish():
    req = StudyRequest.model_validate(
        {
            "kind": "optimize",
            "preset": "paper-2026",
            "seed": 1,
            "max_iterations": 30,
            "parameters": [{"path": "a.x", "lower": -3, "upper": 3}, {"path": "a.y", "lower": -3, "upper": 3}],
            "targets": [{"metric": "f.value", "value": 1.25}, {"metric": "g.value", "value": 2.0}],
        }
    )
    out = optimise(req, Space.of(req), ("f.value", "g.value"), analytic, lambda *a: None, lambda: False)
    for t in out["targets"]:
        assert abs(t["relative_error"]) < 1e-7, t
    x, y = out["optimum"]["parameters"]["a.x"], out["optimum"]["parameters"]["a.y"]
    assert (x - 1) ** 2 + (y - 2) ** 2 == pytest.approx(1.25, rel=1e-6) and x + y == pytest.approx(2.0, rel=1e-6)


def test_cancelled_optimisation_reports_its_best_so_far():
    req = StudyRequest.model_validate(
        {
            "kind": "optimize",
            "preset": "paper-2026",
            "parameters": [{"path": "a.x", "lower": -3, "upper": 3}, {"path": "a.y", "lower": -3, "upper": 3}],
            "objective": {"metric": "f.value"},
        }
    )
    calls = []
    out = optimise(
        req, Space.of(req), ("f.value", "g.value"), analytic, lambda *a: calls.append(1), lambda: len(calls) >= 3
    )
    assert out["status"] == "cancelled" and len(calls) == 3 and "optimum" in out
