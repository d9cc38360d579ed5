# SPDX-License-Identifier: BSD-3-Clause
"""Design studies: designs, vectorised evaluation, sensitivity, optimisation, the stored row table."""
