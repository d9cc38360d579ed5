# SPDX-License-Identifier: BSD-3-Clause
"""numba array types of the kernels' explicit signatures: C-contiguous complex, float and boolean arrays."""

from __future__ import annotations

from numba import types

C2 = types.complex128[:, ::1]
C3 = types.complex128[:, :, ::1]
F1 = types.float64[::1]
F2 = types.float64[:, ::1]
F3 = types.float64[:, :, ::1]
B1 = types.boolean[::1]
B2 = types.boolean[:, ::1]
