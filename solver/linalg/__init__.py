# SPDX-License-Identifier: BSD-3-Clause
"""Compiled linear algebra (numba kernels with explicit signatures, cached on disk).

- ``expm``: the matrix exponential, an exosystem's exponential in closed form, propagation by squaring.
- ``eigen``: balancing and the eigenvalues of small dense matrices.
- ``series``: the Taylor terms of an exponential and their sum by Horner's rule.
- ``types``: the array types of the kernels' signatures.
"""
