# SPDX-License-Identifier: BSD-3-Clause
"""The eigenvalue kernels against LAPACK and exact spectra: balancing, Householder-Hessenberg, Francis QR."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit
from scipy.optimize import linear_sum_assignment

from solver.linalg.eigen import balance, eigenvalues

from ..accuracy import KERNEL

_TOL = KERNEL  # relative to ||A||_2; both codes are backward stable, so they differ by ~kappa * eps * ||A||


def _eig(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    A = np.asarray(A, dtype=float)
    if A.ndim == 2:
        A = A[None]
    lam = np.empty(A.shape[:2], complex)
    bad = np.zeros(A.shape[0], bool)
    eigenvalues(A, lam, bad)
    return lam, bad


def _mismatch(got: np.ndarray, ref: np.ndarray) -> float:
    """Largest distance between the two multisets under the best one-to-one matching."""
    D = np.abs(got[:, None] - ref[None, :])
    r, c = linear_sum_assignment(D)
    return float(D[r, c].max())


def _assert_pairs(lam: np.ndarray) -> None:
    """Every complex eigenvalue sits beside its exact conjugate, the positive imaginary part first."""
    i = 0
    while i < lam.size:
        if lam[i].imag == 0:
            i += 1
            continue
        assert lam[i].imag > 0 and i + 1 < lam.size, lam
        assert lam[i + 1].real == lam[i].real and lam[i + 1].imag == -lam[i].imag, lam
        i += 2


def _chains(rng: np.random.Generator, S: int, n: int) -> np.ndarray:
    """State matrices ``[[0, I], [-M^-1 K, -M^-1 C]]`` of S random chains of n bodies, the last to ground."""
    mass = 10 ** rng.uniform(-1, np.log10(500), (S, n))
    D = np.zeros((n + 1, n))
    for i in range(n):
        D[i, i] = 1.0
        if i + 1 < n:
            D[i, i + 1] = -1.0
    D[n, n - 1] = 1.0
    k = 10 ** rng.uniform(2, 7, (S, n + 1))
    zeta = 10 ** rng.uniform(-4, np.log10(1.5), (S, n + 1))  # each element's damping ratio on its body
    c = 2 * zeta * np.sqrt(k * np.concatenate([mass, mass[:, -1:]], axis=1))
    K = np.einsum("ei,se,ej->sij", D, k, D)
    C = np.einsum("ei,se,ej->sij", D, c, D)
    A = np.zeros((S, 2 * n, 2 * n))
    A[:, :n, n:] = np.eye(n)
    A[:, n:, :n] = -K / mass[:, :, None]
    A[:, n:, n:] = -C / mass[:, :, None]
    return A


@pytest.mark.parametrize("N", range(2, 25))
def test_random_matrices_match_lapack(N):
    rng = np.random.default_rng(N)
    A = rng.standard_normal((24, N, N)) * 10.0 ** rng.uniform(-3, 6, (24, 1, 1))
    lam, bad = _eig(A)
    assert not bad.any()
    for s in range(24):
        assert _mismatch(lam[s], np.linalg.eigvals(A[s])) <= _TOL * np.linalg.norm(A[s], 2)
        _assert_pairs(lam[s])


@pytest.mark.parametrize("n", range(1, 13))
def test_mass_spring_damper_chains_match_lapack(n):
    # 0.1-500 kg, 1e2-1e7 N/m, damping ratios 1e-4-1.5: real, complex and mixed spectra, stiff light bodies
    A = _chains(np.random.default_rng(50 + n), 64, n)
    lam, bad = _eig(A)
    assert not bad.any()
    for s in range(A.shape[0]):
        assert _mismatch(lam[s], np.linalg.eigvals(A[s])) <= _TOL * np.linalg.norm(A[s], 2)
        _assert_pairs(lam[s])


def test_the_solvers_use_these_kernels():
    from solver import batch, linear

    assert linear.balance is balance and batch.eigenvalues is eigenvalues


def test_repeated_and_zero_eigenvalues():
    rng = np.random.default_rng(7)
    lam, bad = _eig([[5.0]])
    assert not bad[0] and lam[0, 0] == 5.0
    # triangular: nothing to iterate on, the diagonal comes back exactly
    T = np.triu(rng.standard_normal((6, 6)))
    T[np.diag_indices(6)] = [3.0, 3.0, 0.0, -1.5, 3.0, 0.0]
    lam, bad = _eig(T)
    assert not bad[0] and sorted(lam[0].real) == sorted(np.diag(T)) and np.all(lam[0].imag == 0)
    # the zero matrix
    lam, bad = _eig(np.zeros((5, 5)))
    assert not bad[0] and np.all(lam[0] == 0)
    # a normal matrix with repeated eigenvalues (well conditioned despite the repeats)
    Q, _ = np.linalg.qr(rng.standard_normal((7, 7)))
    exact = np.array([1.0, 1.0, 1.0, -2.0, -2.0, 0.0, 5.0])
    A = Q @ np.diag(exact) @ Q.T
    lam, bad = _eig(A)
    assert not bad[0] and _mismatch(lam[0], exact.astype(complex)) <= _TOL * np.linalg.norm(A, 2)
    # zero rows: exact zero eigenvalues, to rounding
    A = rng.standard_normal((8, 8)) * 1e3
    A[[1, 4, 6]] = 0.0
    lam, bad = _eig(A)
    assert not bad[0] and np.sum(np.abs(lam[0]) <= _TOL * np.linalg.norm(A, 2)) == 3
    assert _mismatch(lam[0], np.linalg.eigvals(A)) <= _TOL * np.linalg.norm(A, 2)
    # two identical oscillators: an exactly repeated conjugate pair
    osc = np.array([[0.0, 1.0], [-400.0, -0.8]])
    A = np.block([[osc, np.zeros((2, 2))], [np.zeros((2, 2)), osc]])
    lam, bad = _eig(A)
    exact = np.roots([1.0, 0.8, 400.0])
    assert not bad[0] and _mismatch(lam[0], np.r_[exact, exact]) <= _TOL * np.linalg.norm(A, 2)
    _assert_pairs(lam[0])


def test_defective_matrices():
    # a 2 x 2 Jordan block in closed form: the double eigenvalue exactly
    lam, bad = _eig(np.array([[2.0, 1.0], [0.0, 2.0]]))
    assert not bad[0] and lam[0].tolist() == [2.0, 2.0]
    # a 3 x 3 Jordan block hidden by an orthogonal similarity
    rng = np.random.default_rng(11)
    J = np.diag([2.0, 2.0, 2.0, -1.0, 0.5, 4.0]) + np.diag([1.0, 1.0, 0.0, 0.0, 0.0], 1)
    Q, _ = np.linalg.qr(rng.standard_normal((6, 6)))
    A = Q @ J @ Q.T
    lam, bad = _eig(A)
    assert not bad[0]
    triple = lam[0][np.argsort(np.abs(lam[0] - 2.0))[:3]]
    # a perturbation eps of a k x k Jordan block moves its eigenvalue by eps^(1/k): 6e-6 for k = 3 (LAPACK too)
    assert np.abs(triple - 2.0).max() <= 1e-4
    assert abs(triple.mean() - 2.0) <= _TOL * np.linalg.norm(A, 2)  # the cluster's mean is well conditioned
    others = np.sort(lam[0][np.argsort(np.abs(lam[0] - 2.0))[3:]].real)
    assert np.abs(others - [-1.0, 0.5, 4.0]).max() <= _TOL * np.linalg.norm(A, 2)


@pytest.mark.parametrize("n", [3, 4, 5, 8, 24])
def test_cyclic_permutations_converge(n):
    # the trailing block's shifts make no progress on a cyclic shift: the exceptional shifts must
    lam, bad = _eig(np.roll(np.eye(n), 1, axis=0))
    assert not bad[0]
    assert _mismatch(lam[0], np.exp(2j * np.pi * np.arange(n) / n)) <= _TOL  # ||P||_2 = 1
    _assert_pairs(lam[0])


def test_non_finite_matrices_are_flagged_and_others_are_not():
    A = np.stack([np.eye(4), np.eye(4), np.diag([1.0, 2.0, 3.0, 4.0])])
    A[0, 1, 2] = np.nan
    A[1, 3, 0] = np.inf
    lam, bad = _eig(A)
    assert bad.tolist() == [True, True, False]
    assert np.isnan(lam[:2]).all()
    assert sorted(lam[2].real) == [1.0, 2.0, 3.0, 4.0]


def test_bad_is_only_ever_set():
    lam = np.empty((2, 3), complex)
    bad = np.array([True, False])
    eigenvalues(np.stack([np.eye(3), np.eye(3)]), lam, bad)
    assert bad.tolist() == [True, False] and np.all(lam == 1.0)


def test_strided_input():
    A = np.random.default_rng(3).standard_normal((6, 9, 9))
    lam, bad = _eig(np.swapaxes(A, 1, 2)[:, ::2, ::2])  # transposes' leading submatrices, not contiguous
    assert not bad.any()
    for s in range(6):
        sub = A[s, ::2, ::2]
        assert _mismatch(lam[s], np.linalg.eigvals(sub)) <= _TOL * np.linalg.norm(sub, 2)


def _off_norms(B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    off = B * ~np.eye(B.shape[0], dtype=bool)
    return np.sqrt((off**2).sum(axis=0)), np.sqrt((off**2).sum(axis=1))


@pytest.mark.parametrize("seed", range(8))
def test_balance_is_an_exact_similarity_that_evens_out_norms(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 25))
    # rows and columns scaled over 16 decades, some entries zero
    A = rng.standard_normal((n, n)) * 10.0 ** rng.uniform(-8, 8, (n, 1)) * 10.0 ** rng.uniform(-8, 8, (1, n))
    A[rng.random((n, n)) < 0.3] = 0.0
    B, d = balance(A)
    assert np.all(np.log2(d) == np.round(np.log2(d)))
    assert np.array_equal(B, (A * d[None, :]) / d[:, None])  # powers of two: no rounding at all
    c, r = _off_norms(B)
    live = (c > 0) & (r > 0)
    # at the fixed point doubling the smaller norm and halving the larger (2 c + r / 2 against c + r)
    # gains under 5 %: r / c <= 7 / 3
    assert np.all(np.maximum(c, r)[live] / np.minimum(c, r)[live] <= 7 / 3 * (1 + 1e-12))
    B2, d2 = balance(B)  # a balanced matrix is left alone
    assert np.array_equal(B2, B) and np.all(d2 == 1.0)


def test_balance_leaves_zero_and_non_finite_rows_alone():
    A = np.array([[1.0, 1e6, 0.0], [1e-6, 2.0, 0.0], [0.0, 0.0, 3.0]])
    B, d = balance(A)
    assert d[2] == 1.0 and np.array_equal(B, (A * d[None, :]) / d[:, None])
    assert 3 / 7 <= abs(B[0, 1] / B[1, 0]) <= 7 / 3
    A = np.eye(3)
    A[0, 1] = np.inf
    B, d = balance(A)  # no error; what the exponential makes of it is expm's business
    assert np.all(np.log2(d) == np.round(np.log2(d)))


def test_balance_compiles_inside_compiled_code():
    @njit
    def balanced_trace(A):
        B, d = balance(A)
        return np.trace(B) + d.sum()

    A = np.diag([1.0, 2.0, 3.0])
    A[0, 2] = 1e8
    A[2, 0] = 1e-8
    assert balanced_trace(A) == 6.0 + balance(A)[1].sum()
