# SPDX-License-Identifier: BSD-3-Clause
"""The comparison helper fails just above its tolerance and passes just below, on scalars and arrays."""

from __future__ import annotations

import math

import numpy as np
import pytest

from .accuracy import BATCH, SINGLE_RUN, assert_close_to_scale, assert_not_above, assert_not_below


def test_scalar_against_its_own_scale():
    want = 0.3370812
    assert_close_to_scale(want * (1 + 0.99 * SINGLE_RUN), want, rel=SINGLE_RUN)
    assert_close_to_scale(want * (1 - 0.99 * SINGLE_RUN), want, rel=SINGLE_RUN)
    with pytest.raises(AssertionError, match="chassis peak"):
        assert_close_to_scale(want * (1 + 1.01 * SINGLE_RUN), want, rel=SINGLE_RUN, what="chassis peak")
    with pytest.raises(AssertionError):
        assert_close_to_scale(want * (1 - 1.01 * SINGLE_RUN), want, rel=SINGLE_RUN)


def test_array_against_the_channel_scale_not_each_sample():
    want = np.array([2.0, -4.0, 1e-9, 0.0])  # the channel's scale is 4
    tol = BATCH * 4.0
    assert_close_to_scale(want + 0.99 * tol, want, rel=BATCH)  # even at the sample near zero
    for k in range(want.size):
        got = want.copy()
        got[k] -= 1.01 * tol
        with pytest.raises(AssertionError, match=rf"at index \({k},\)"):
            assert_close_to_scale(got, want, rel=BATCH)


def test_explicit_and_per_row_scales():
    want = np.zeros((2, 3))
    scale = np.array([[1.0], [100.0]])  # a channel per row, near zero: its scale given
    got = want + 0.99 * BATCH * scale
    assert_close_to_scale(got, want, scale, BATCH)
    got[1, 2] = 1.01 * BATCH * 100.0
    with pytest.raises(AssertionError, match=r"at index \(1, 2\)"):
        assert_close_to_scale(got, want, scale, BATCH)
    with pytest.raises(AssertionError):
        assert_close_to_scale(0.99 * BATCH * 100.0, 0.0, 1.0, BATCH)  # the row-1 error on the row-0 scale


def test_failure_message_names_got_want_difference_and_tolerance():
    with pytest.raises(AssertionError) as info:
        assert_close_to_scale([1.0, 2.0 + 3e-9], [1.0, 2.0], rel=BATCH, what="b1.velocity max")
    text = str(info.value)
    for part in (
        "b1.velocity max",
        "got 2.000000003",
        "want 2.0",
        "difference 3.000e-09",
        "tolerance 1.0e-09",
        "scale 2.000000e+00",
        "= 2.000e-09",
    ):
        assert part in text, (part, text)


def test_nan_and_none_never_pass():
    with pytest.raises(AssertionError):
        assert_close_to_scale(math.nan, 1.0, rel=BATCH)
    with pytest.raises(AssertionError):
        assert_close_to_scale([1.0, math.nan], [1.0, 1.0], rel=BATCH)
    with pytest.raises(TypeError):
        assert_close_to_scale(None, 1.0, rel=BATCH)


def test_complex_values():
    want = np.array([1 + 1j, -2j])
    assert_close_to_scale(want + 0.99 * SINGLE_RUN * 2 * 1j, want, rel=SINGLE_RUN)
    with pytest.raises(AssertionError):
        assert_close_to_scale(want + 1.01 * SINGLE_RUN * 2 * 1j, want, rel=SINGLE_RUN)


def test_one_sided_bounds():
    sampled, scale = -0.0057818, 0.0164
    tol = BATCH * scale
    assert_not_below(sampled - 0.99 * tol, sampled, scale, BATCH)  # a batch peak a little below a sample
    assert_not_below(sampled + 1.0, sampled, scale, BATCH)  # far above is not this check's business
    with pytest.raises(AssertionError):
        assert_not_below(sampled - 1.01 * tol, sampled, scale, BATCH)
    samples = np.array([3.0, -1.0, 2.5])
    assert_not_above(samples.min() + 0.99 * BATCH * 3.0, samples.min(), 3.0, BATCH)
    assert_not_above(samples - 1.0, samples, 3.0, BATCH)
    with pytest.raises(AssertionError):
        assert_not_above(samples + [0.0, 1.01 * BATCH * 3.0, 0.0], samples, 3.0, BATCH)
