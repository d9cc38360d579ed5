"""The compiled kernels against independent truth: 40-digit exponentials, exact similarities."""

from __future__ import annotations

import mpmath
import numpy as np
import pytest

from solver import paper_model
from solver._engine import build_pieces
from solver._kernels import balance, exo_exp, expm


def _mp_expm(A: np.ndarray) -> np.ndarray:
    mpmath.mp.dps = 40
    return np.array(mpmath.expm(mpmath.matrix(A.tolist())).tolist(), dtype=float)


@pytest.mark.parametrize("seed", range(6))
def test_expm_matches_40_digit_exponentials(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 11))
    A = rng.standard_normal((n, n)) * 10.0 ** rng.uniform(-3, 1.5)  # norms from 1e-3 to about 300: 0 to 6 squarings
    ref = _mp_expm(A)
    assert np.max(np.abs(expm(A) - ref)) <= 1e-13 * np.max(np.abs(ref))


def test_expm_of_the_balanced_paper_matrix_over_a_step_and_a_piece():
    A = build_pieces(paper_model(), 2.0)[0].A
    B, d = balance(A)
    for tau in (1e-3, 0.2):
        ref = _mp_expm(A * tau)
        got = d[:, None] * expm(B * tau) / d[None, :]
        assert np.max(np.abs(got - ref)) <= 1e-13 * np.max(np.abs(ref))


def test_expm_of_a_non_finite_matrix_is_nan_not_an_error():
    A = np.eye(3)
    A[0, 1] = np.inf
    assert np.all(np.isnan(expm(A)))


def test_balance_is_an_exact_power_of_two_similarity_that_evens_out_norms():
    m = paper_model()
    A = m.state_matrices()[0] * np.array([1e-6, 1, 1, 1, 1e4, 1, 1, 1])[None, :]
    B, d = balance(A)
    assert np.all(np.log2(d) == np.round(np.log2(d)))
    assert np.array_equal(B, A / d[:, None] * d[None, :])  # powers of two: no rounding at all
    off = ~np.eye(8, dtype=bool)

    def spread(M):
        c = np.sqrt(((M * off) ** 2).sum(axis=0))
        r = np.sqrt(((M * off) ** 2).sum(axis=1))
        return np.max(np.maximum(c, r) / np.minimum(c, r))

    assert spread(B) < spread(A) / 100


def test_exosystem_exponential_in_closed_form():
    w = 15.707963267948966
    S = np.zeros((4, 4))
    S[0, 1], S[1, 0] = w, -w  # [sin, cos]
    S[3, 2] = 1.0  # [1, s]
    for tau in (0.0, 1e-3, 0.37):
        ref = _mp_expm(S * tau)
        assert np.max(np.abs(exo_exp(S, tau) - ref)) <= 4e-16
    assert exo_exp(S, 0.25)[3, 2] == 0.25 and exo_exp(S, 0.25)[2, 2] == 1.0  # a ramp's states stay exact
