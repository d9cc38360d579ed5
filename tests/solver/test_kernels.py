# SPDX-License-Identifier: BSD-3-Clause
"""The compiled kernels against independent truth: 40-digit exponentials, exact similarities."""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest

from solver import paper_model
from solver.batch.modal import modal_inverse, modal_vectors
from solver.events.kernels import first_roots, leading_sign, series_terms
from solver.linalg.eigen import balance, eigenvalues
from solver.linalg.expm import exo_exp, expm
from solver.linalg.series import scaled_powers, taylor_apply
from solver.linear import build_pieces

from ..accuracy import KERNEL, assert_close_to_scale


def _mp_expm(A: np.ndarray) -> np.ndarray:
    mpmath.mp.dps = 40
    return np.array(mpmath.expm(mpmath.matrix(A.tolist())).tolist(), dtype=float)


@pytest.mark.parametrize("seed", range(6))
def test_expm_matches_40_digit_exponentials(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 11))
    A = rng.standard_normal((n, n)) * 10.0 ** rng.uniform(-3, 1.5)  # norms from 1e-3 to about 300: 0 to 6 squarings
    ref = _mp_expm(A)
    assert_close_to_scale(expm(A), ref, rel=KERNEL, what=f"expm of a {n} x {n} matrix")


def test_expm_of_the_balanced_paper_matrix_over_a_step_and_a_piece():
    A = build_pieces(paper_model(), 2.0)[0].A
    B, d = balance(A)
    for tau in (1e-3, 0.2):
        ref = _mp_expm(A * tau)
        got = d[:, None] * expm(B * tau) / d[None, :]
        assert_close_to_scale(got, ref, rel=KERNEL, what=f"tau = {tau}")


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
        assert_close_to_scale(exo_exp(S, tau), ref, rel=KERNEL, what=f"tau = {tau}")
    assert exo_exp(S, 0.25)[3, 2] == 0.25 and exo_exp(S, 0.25)[2, 2] == 1.0  # a ramp's states stay exact


@pytest.mark.parametrize("seed", range(4))
def test_taylor_terms_sum_to_the_40_digit_exponential(seed):
    # the event solver's propagators: the terms (A w)^k / k! (each from the previous one), with an affine
    # column, summed by Horner's rule at r = tau / w, against expm(A tau) z in 40 digits
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 9))
    L = np.zeros((n + 1, n + 1))
    L[:n, :n] = rng.standard_normal((n, n))
    L[:n, :n] *= 1.8 / np.max(np.abs(np.linalg.eigvals(L[:n, :n])))  # rho(L w) = 1.8 < TAYLOR_RADIUS
    f = np.append(rng.standard_normal(n), 0.0)
    A = L.copy()
    A[:, -1] = f
    G = rng.standard_normal((3, n + 1))
    ak, gk = series_terms(scaled_powers(L, 40), f, G)
    z = np.append(rng.standard_normal(n), 1.0)
    for r in (0.0, 0.37, 1.0):
        ref = _mp_expm(A * r) @ z
        got = taylor_apply(ak, 39, r, z)
        assert_close_to_scale(got, ref, rel=KERNEL, what=f"states at r = {r}")
        gz = sum(r**k * gk[k] for k in range(40)) @ z
        assert_close_to_scale(gz, G @ ref, rel=KERNEL, what=f"guards at r = {r}")


def _roots_of(coefs: list[float], width: float = 2.0) -> float:
    """First guard root from first_roots for the polynomial sum coefs[k] sigma^k (one state, z = [1])."""
    p = len(coefs) - 1
    gk = np.array(coefs, dtype=float).reshape(p + 1, 1, 1)
    spow = np.ascontiguousarray((np.arange(17) / 16.0)[:, None] ** np.arange(p + 1.0)[None, :])
    out = np.empty(1)
    first_roots(gk, np.ones(1), 1.0, p, np.zeros(1, dtype=np.int64), np.zeros(1), width, spow, out)
    return float(out[0])


def test_first_roots_against_numpy_roots():
    # -(s - 0.3)(s - 0.71): negative at 0, positive from 0.3 (a sign change at a sample bracket)
    c = (-np.poly1d([1.0, -0.3]) * np.poly1d([1.0, -0.71])).coeffs[::-1].tolist()
    assert_close_to_scale(_roots_of(c), 2.0 * 0.3, 2.0, KERNEL, what="root, of the interval's width")
    # a bump above zero between two samples, 1/16 = 0.0625 apart: -(s - 0.40)(s - 0.42), no sample positive
    c = (-np.poly1d([1.0, -0.40]) * np.poly1d([1.0, -0.42])).coeffs[::-1].tolist()
    assert_close_to_scale(_roots_of(c), 2.0 * 0.40, 2.0, KERNEL, what="root, of the interval's width")
    # never positive on [0, 1]: -(s - 1.5)^2 - 1e-3
    c = (-(np.poly1d([1.0, -1.5]) ** 2) - 1e-3).coeffs[::-1].tolist()
    assert math.isnan(_roots_of(c))
    # a degree-8 guard whose first crossing numpy finds among its real roots
    rng = np.random.default_rng(5)
    roots = np.sort(rng.uniform(0.05, 1.4, 8))
    poly = -np.poly1d(roots, r=True) if len(roots) % 2 == 0 else np.poly1d(roots, r=True)
    ref = min(r for r in np.roots(poly.coeffs).real if 0 < r <= 1 and np.polyval(np.polyder(poly), r) > 0)
    assert_close_to_scale(
        _roots_of(poly.coeffs[::-1].tolist(), width=1.0), ref, 1.0, KERNEL, what="root, of the interval's width"
    )


def test_leading_sign_looks_past_vanishing_derivatives():
    # x' = v, v' = 1 from rest at the origin: the guard x is zero with a zero rate; its second derivative is +
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    G = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 1.0, -1e-3]])
    out = leading_sign(G, np.abs(G), A, np.abs(A), np.array([0.0, 0.0, 1.0]))
    assert out.tolist() == [1.0, -1.0, 0.0, -1.0]


def _chain_matrices(rng, S, n):
    """Mass, stiffness, damping and state matrices of S random chains of n bodies, the last to ground."""
    mass = 10 ** rng.uniform(-1, 2.5, (S, n))
    D = np.zeros((n + 1, n))
    for i in range(n):
        D[i, i] = 1.0
        if i + 1 < n:
            D[i, i + 1] = -1.0
    D[n, n - 1] = 1.0
    k = 10 ** rng.uniform(2, 6.5, (S, n + 1))
    c = 10 ** rng.uniform(-1, 4, (S, n + 1))
    K = np.einsum("ei,se,ej->sij", D, k, D)
    C = np.einsum("ei,se,ej->sij", D, c, D)
    A = np.zeros((S, 2 * n, 2 * n))
    A[:, :n, n:] = np.eye(n)
    A[:, n:, :n] = -K / mass[:, :, None]
    A[:, n:, n:] = -C / mass[:, :, None]
    return mass, K, C, A


@pytest.mark.parametrize("seed", range(8))
def test_modal_vectors_are_the_eigenvectors_lapack_finds(seed):
    # random chains of 1-5 bodies, underdamped to overdamped (real, complex and mixed spectra)
    rng = np.random.default_rng(seed)
    S, n = 16, int(rng.integers(1, 6))
    mass, K, C, A = _chain_matrices(rng, S, n)
    lam = np.ascontiguousarray(np.linalg.eigvals(A), dtype=complex)
    V = np.empty((S, 2 * n, 2 * n), complex)
    modal_vectors(lam, mass, K, C, V)
    lam_ref, V_ref = np.linalg.eig(A)
    for s in range(S):
        scale = np.abs(A[s]).max()
        assert_close_to_scale(np.linalg.norm(V[s], axis=0), 1.0, rel=KERNEL, what="unit norm")
        assert_close_to_scale(A[s] @ V[s], V[s] * lam[s], scale, KERNEL, what="A V = V diag(lambda), of |A|")
        for i in range(2 * n):
            j = int(np.argmin(np.abs(lam_ref[s] - lam[s, i])))
            # the same unit vector up to a phase
            assert_close_to_scale(abs(np.vdot(V_ref[s][:, j], V[s][:, i])), 1.0, rel=KERNEL, what="|<v_ref, v>|")
            if lam[s, i].imag < 0 and i > 0 and lam[s, i - 1] == np.conj(lam[s, i]):
                assert np.array_equal(V[s][:, i], np.conj(V[s][:, i - 1]))


@pytest.mark.parametrize("seed", range(8))
def test_modal_inverse_is_as_good_as_lapacks_inverse(seed):
    # the real-form LU inverse against LAPACK's complex one, on real, complex and mixed spectra
    rng = np.random.default_rng(100 + seed)
    S, n = 32, int(rng.integers(1, 6))
    mass, K, C, A = _chain_matrices(rng, S, n)
    lam = np.empty((S, 2 * n), complex)
    bad = np.zeros(S, bool)
    eigenvalues(A, lam, bad)
    V = np.empty((S, 2 * n, 2 * n), complex)
    modal_vectors(lam, mass, K, C, V)
    Vinv = np.empty_like(V)
    modal_inverse(lam, V, Vinv, bad)
    assert not bad.any()
    eye = np.eye(2 * n)
    for s in range(S):
        ref = np.linalg.inv(V[s])
        cond = np.linalg.cond(V[s])
        assert np.abs(Vinv[s] @ V[s] - eye).max() <= max(10 * np.abs(ref @ V[s] - eye).max(), 1e-15 * cond)
        assert_close_to_scale(Vinv[s], ref, cond * np.abs(ref).max(), KERNEL, what="inverse, of cond |V^-1|")
        # the rows of a conjugate pair are exact conjugates, so modal sums stay real
        for i in range(1, 2 * n):
            if lam[s, i].imag < 0 and lam[s, i - 1] == np.conj(lam[s, i]):
                assert np.array_equal(Vinv[s, i], np.conj(Vinv[s, i - 1]))


def test_modal_inverse_flags_what_it_cannot_invert():
    # a pair [v, conj v] is inverted; an exactly singular matrix gets NaN (modal_start then flags it); a
    # complex eigenvalue without its conjugate beside it is flagged at once; one already flagged is left alone
    lam = np.array([[1j, -1j], [-1.0, -2.0], [1j, 2j], [-1.0, -2.0]])
    pair = [[1.0, 1.0], [1j, -1j]]
    V = np.array([pair, [[1.0, 1.0], [1.0, 1.0]], np.eye(2), np.eye(2)], dtype=complex)
    Vinv = np.zeros_like(V)
    bad = np.array([False, False, False, True])
    modal_inverse(lam, V, Vinv, bad)
    assert bad.tolist() == [False, False, True, True]
    assert_close_to_scale(Vinv[0], np.linalg.inv(V[0]), rel=KERNEL, what="inverse of a pair")
    assert np.isnan(Vinv[1]).all()
    assert (Vinv[3] == 0).all()


@pytest.mark.parametrize("seed", range(6))
def test_eigenvalues_match_lapack(seed):
    rng = np.random.default_rng(seed)
    N = int(rng.integers(2, 13))
    # general matrices over a range of scales, a few with a zero row (an exact zero eigenvalue)
    A = rng.standard_normal((40, N, N)) * 10.0 ** rng.uniform(-3, 6, (40, 1, 1))
    A[::7, -1, :] = 0.0
    lam = np.empty((40, N), complex)
    bad = np.zeros(40, bool)
    eigenvalues(A, lam, bad)
    assert not bad.any()
    for s in range(40):
        ref = np.linalg.eigvals(A[s]).astype(complex)
        got = lam[s]
        # each of ours is one of LAPACK's (to rounding of the matrix), and the multisets agree
        used = np.zeros(N, bool)
        for z in got:
            d = np.where(used, np.inf, np.abs(ref - z))
            j = int(np.argmin(d))
            assert_close_to_scale(z, ref[j], np.abs(A[s]).max() * N, KERNEL, what=f"eigenvalue of matrix {s}")
            used[j] = True
        # conjugate pairs stored together, the positive imaginary part first
        for i in range(N):
            if got[i].imag > 0:
                assert got[i + 1] == np.conj(got[i])


def test_eigenvalues_of_a_non_finite_matrix_are_flagged():
    A = np.full((1, 4, 4), np.nan)
    lam = np.empty((1, 4), complex)
    bad = np.zeros(1, bool)
    eigenvalues(A, lam, bad)
    assert bad[0]
