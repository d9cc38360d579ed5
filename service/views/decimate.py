# SPDX-License-Identifier: BSD-3-Clause
"""Windows and min-max decimation of sampled histories (every bucket keeps its extreme samples)."""

from __future__ import annotations

import numpy as np


def window(t: np.ndarray, start: float | None, end: float | None) -> slice:
    """The samples with ``start <= t <= end`` [s] as a slice of the grid."""
    lo = 0 if start is None else int(np.searchsorted(t, start, side="left"))
    hi = t.size if end is None else int(np.searchsorted(t, end, side="right"))
    return slice(lo, max(lo, hi))


def minmax_indices(channels: list[np.ndarray], max_points: int) -> np.ndarray:
    """Sample indices, at most about ``max_points``, that keep the first, the last and each bucket's extremes.

    The samples are cut into ``max_points // 2`` buckets; each keeps the index of the smallest and the largest
    value of every channel, so no peak of any channel is lost. With several channels a bucket can keep more
    than two samples; the result is sorted and unique.
    """
    n = channels[0].size if channels else 0
    if n <= max_points or max_points < 4:
        return np.arange(n)
    buckets = max(1, (max_points - 2) // (2 * max(1, len(channels))))
    edges = np.linspace(0, n, buckets + 1).astype(np.int64)
    keep = [np.array([0, n - 1], dtype=np.int64)]
    starts = edges[:-1]
    for y in channels:
        # per bucket argmin and argmax via reduceat over the bucket starts
        lo = np.minimum.reduceat(y, starts)
        hi = np.maximum.reduceat(y, starts)
        bucket = np.repeat(np.arange(buckets), np.diff(edges))
        at_lo = np.flatnonzero(y == lo[bucket])
        at_hi = np.flatnonzero(y == hi[bucket])
        keep += [_first_per_bucket(at_lo, bucket), _first_per_bucket(at_hi, bucket)]
    return np.unique(np.concatenate(keep))


def _first_per_bucket(indices: np.ndarray, bucket: np.ndarray) -> np.ndarray:
    """The first of ``indices`` in each bucket."""
    if indices.size == 0:
        return indices
    b = bucket[indices]
    first = np.concatenate(([True], b[1:] != b[:-1]))
    return indices[first]
