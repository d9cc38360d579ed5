# SPDX-License-Identifier: BSD-3-Clause
"""The float64 matrix codec of stored histories, pulse channels and study rows: byte-shuffled, zstd-compressed."""

from __future__ import annotations

import threading

import numpy as np
import zstandard

CODEC = "zstd+shuffle8/f8le"
_local = threading.local()  # a compressor per thread (it is not thread-safe; making one costs a tenth of a pack)


def _compressor() -> zstandard.ZstdCompressor:
    if not hasattr(_local, "zstd"):
        _local.zstd = zstandard.ZstdCompressor(level=1)
    return _local.zstd  # type: ignore[no-any-return]


def pack(channels: dict[str, np.ndarray]) -> tuple[list[str], bytes]:
    """Channels (equal length) as one byte-shuffled, zstd-compressed float64 matrix."""
    names = list(channels)
    X = np.ascontiguousarray(np.vstack([channels[k] for k in names]), dtype="<f8")
    shuffled = np.ascontiguousarray(X.view(np.uint8).reshape(-1, 8).T)
    return names, _compressor().compress(shuffled.tobytes())


def unpack(data: bytes, n_channels: int, n_samples: int) -> np.ndarray:
    """Inverse of :func:`pack`: array (n_channels, n_samples)."""
    raw = np.frombuffer(zstandard.ZstdDecompressor().decompress(data), dtype=np.uint8)
    return np.ascontiguousarray(raw.reshape(8, -1).T).view("<f8").reshape(n_channels, n_samples)
