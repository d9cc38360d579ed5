# SPDX-License-Identifier: BSD-3-Clause
"""Study designs: the parameter space and the rows of grid, sample and sensitivity studies, chunk by chunk."""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.stats import qmc

from .schemas import StudyRequest

LOCAL_STEP = 1e-3  # relative central-difference step of the local elasticities


@dataclass(frozen=True)
class Space:
    """The study's parameters: dotted paths, bounds or values, and scale."""

    paths: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    log: np.ndarray  # bool per parameter
    values: tuple[tuple[float, ...] | None, ...]

    @classmethod
    def of(cls, req: StudyRequest) -> Space:
        """The request's parameters (grid values or bounds)."""
        lo = np.array([p.lower if p.lower is not None else min(p.values or [0.0]) for p in req.parameters])
        hi = np.array([p.upper if p.upper is not None else max(p.values or [0.0]) for p in req.parameters])
        return cls(
            paths=tuple(p.path for p in req.parameters),
            lower=lo,
            upper=hi,
            log=np.array([p.scale == "log" for p in req.parameters]),
            values=tuple(tuple(p.values) if p.values is not None else None for p in req.parameters),
        )

    @property
    def dim(self) -> int:
        """Number of parameters."""
        return len(self.paths)

    def from_unit(self, U: np.ndarray) -> np.ndarray:
        """Map points of the unit cube to parameter values (uniform or log-uniform per parameter)."""
        with np.errstate(divide="ignore"):
            a = np.where(self.log, np.log(np.where(self.log, self.lower, 1.0)), self.lower)
            b = np.where(self.log, np.log(np.where(self.log, self.upper, 1.0)), self.upper)
        X = a + U * (b - a)
        X[:, self.log] = np.exp(X[:, self.log])
        return np.clip(X, self.lower, self.upper)

    def to_unit(self, X: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`from_unit`."""
        with np.errstate(divide="ignore", invalid="ignore"):
            a = np.where(self.log, np.log(np.where(self.log, self.lower, 1.0)), self.lower)
            b = np.where(self.log, np.log(np.where(self.log, self.upper, 1.0)), self.upper)
            Z = np.where(self.log, np.log(np.where(self.log, X, 1.0)), X)
            return (Z - a) / (b - a)


def design_size(req: StudyRequest) -> int:
    """Rows a grid, sample or sensitivity study evaluates (optimisation: its evaluation budget)."""
    P = len(req.parameters)
    if req.kind == "grid":
        return math.prod(len(p.values or ()) for p in req.parameters)
    if req.kind == "sample":
        return int(req.n or 0)
    if req.kind == "sensitivity":
        return 1 + 4 * P + (int(req.n) * (P + 2) if req.n else 0)
    return optimisation_budget(req)


def optimisation_budget(req: StudyRequest) -> int:
    """Rows an optimisation may evaluate at most: its generations and the targets' polish."""
    P = len(req.parameters)
    pop = max(5, req.population * P)  # scipy's smallest population
    polish = 0 if not req.targets else 20 * (P + 1)
    return pop * (req.max_iterations + 1) + polish


def local_rows(space: Space, base: np.ndarray) -> np.ndarray:
    """Base point, central differences and one-at-a-time bound swings: 1 + 4P rows."""
    P = space.dim
    rows = [base]
    step = np.where(base != 0, LOCAL_STEP * np.abs(base), LOCAL_STEP * (space.upper - space.lower))
    for i in range(P):
        for s in (-1.0, 1.0):
            x = base.copy()
            x[i] += s * step[i]
            rows.append(x)
    for i in range(P):
        for bound in (space.lower[i], space.upper[i]):
            x = base.copy()
            x[i] = bound
            rows.append(x)
    return np.array(rows)


def salib_problem(space: Space) -> dict[str, Any]:
    lo = np.where(space.log, np.log(np.where(space.log, space.lower, 1.0)), space.lower)
    hi = np.where(space.log, np.log(np.where(space.log, space.upper, 1.0)), space.upper)
    return {
        "num_vars": space.dim,
        "names": list(space.paths),
        "bounds": [[float(a), float(b)] for a, b in zip(lo, hi, strict=True)],
    }


def saltelli_rows(space: Space, n: int, seed: int) -> np.ndarray:
    """SALib's Saltelli/Sobol design for first and total indices: n (P + 2) rows."""
    from SALib.sample import sobol as sobol_sample

    Z = sobol_sample.sample(salib_problem(space), n, calc_second_order=False, scramble=True, seed=seed)
    Z[:, space.log] = np.exp(Z[:, space.log])
    return Z


def _sampler(req: StudyRequest, dim: int) -> qmc.QMCEngine:
    if req.sampler == "lhs":
        return qmc.LatinHypercube(d=dim, seed=req.seed)
    if req.sampler == "halton":
        return qmc.Halton(d=dim, scramble=True, seed=req.seed)
    return qmc.Sobol(d=dim, scramble=True, seed=req.seed)


def design_chunks(req: StudyRequest, space: Space, base: np.ndarray, chunk: int) -> Iterator[np.ndarray]:
    """The rows of a grid, sample or sensitivity study, ``chunk`` at a time, in row order (deterministic)."""
    if req.kind == "grid":
        it = itertools.product(*(space.values[i] or () for i in range(space.dim)))
        while True:
            block = list(itertools.islice(it, chunk))
            if not block:
                return
            yield np.array(block, dtype=float)
    elif req.kind == "sample":
        n = int(req.n or 0)
        eng = _sampler(req, space.dim)
        if req.sampler == "lhs":
            # Latin hypercube strata span the whole design; it is drawn at once (8 bytes x P per row)
            U = eng.random(n)
            for a in range(0, n, chunk):
                yield space.from_unit(U[a : a + chunk])
        else:
            for a in range(0, n, chunk):
                with warnings.catch_warnings():  # balance is a property of the whole sequence, not of a chunk
                    warnings.filterwarnings("ignore", "The balance properties", UserWarning)
                    block = eng.random(min(chunk, n - a))
                yield space.from_unit(block)
    elif req.kind == "sensitivity":
        rows = local_rows(space, base)
        if req.n:
            rows = np.vstack([rows, saltelli_rows(space, int(req.n), req.seed)])
        for a in range(0, rows.shape[0], chunk):
            yield rows[a : a + chunk]
    else:
        raise ValueError(f"{req.kind} studies have no fixed design")
