# SPDX-License-Identifier: BSD-3-Clause
"""The row layout of the batch search: which function of the modal state is each channel's value, derivative
and slope."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class RowLayout:
    """The functions the search evaluates, (body, order) with order 0..4 (x, v, a, jerk, snap).

    Each channel's value, derivative and the derivative's slope are rows ``vrow``, ``drow``, ``srow``;
    channels of one body share them. The first ``grid`` rows (derivatives and slopes) are sampled on
    the whole search grid; a row that is only ever a value is evaluated where it counts. Row j is state
    row ``base[j]`` times ``mu**power[j]``, its polynomial part at ``cst_at[j]``/``lin_at[j]`` of
    ``[Z0, Z1, 0]``.
    """

    grid: int
    vrow: NDArray[np.int64]
    drow: NDArray[np.int64]
    srow: NDArray[np.int64]
    base: NDArray[np.int64]
    power: NDArray[np.int64]
    cst_at: NDArray[np.int64]
    lin_at: NDArray[np.int64]


def row_layout(pick: NDArray[np.int_], n: int) -> RowLayout:
    """The row layout for channels ``pick`` (indices into ``BODY_QUANTITIES`` by body) of n bodies."""
    N = 2 * n
    grid = np.unique(np.concatenate([pick + n, pick + 2 * n]))
    fun = np.concatenate([grid, np.setdiff1d(pick, grid)])
    at = np.full(5 * n, -1, np.int64)
    at[fun] = np.arange(fun.size)
    order, body = fun // n, fun % n
    zero = 2 * N
    return RowLayout(
        grid=int(grid.size),
        vrow=at[pick],
        drow=at[pick + n],
        srow=at[pick + 2 * n],
        base=np.where(order == 0, body, n + body).astype(np.int64),
        power=np.maximum(order - 1, 0).astype(np.int64),
        cst_at=np.select([order == 0, order == 1, order == 2], [body, n + body, N + n + body], zero).astype(np.int64),
        lin_at=np.select([order == 0, order == 1], [N + body, N + n + body], zero).astype(np.int64),
    )
