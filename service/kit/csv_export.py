# SPDX-License-Identifier: BSD-3-Clause
"""CSV of sampled channels: a header row ``time [s],<channel> [unit],...`` and one row per sample."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

ROWS_PER_CHUNK = 4096


def csv_chunks(t: np.ndarray, channels: dict[str, np.ndarray], header: list[str]) -> Iterator[str]:
    """The header, then blocks of rows (shortest round-trip floats), so a large table streams."""
    yield ",".join(header) + "\n"
    cols = np.column_stack([t, *channels.values()]) if channels else t[:, None]
    for a in range(0, cols.shape[0], ROWS_PER_CHUNK):
        block = cols[a : a + ROWS_PER_CHUNK].tolist()
        yield "".join(",".join(map(repr, row)) + "\n" for row in block)


def to_csv(t: np.ndarray, channels: dict[str, np.ndarray], header: list[str] | None = None) -> str:
    """The whole table as one string (header ``time,<channel>,...`` unless given)."""
    return "".join(csv_chunks(t, channels, header or ["time", *channels]))
