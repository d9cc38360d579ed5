# SPDX-License-Identifier: BSD-3-Clause
"""Modal analysis of a linear model: natural frequencies, damping ratios, mode shapes and poles."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from .model import LinearModel


@dataclass(frozen=True)
class ModalResult:
    """Modal properties of a linear model.

    Attributes
    ----------
    frequencies_hz : ndarray, shape (n,)
        Undamped natural frequencies [Hz], ascending (``K phi = w^2 M phi``).
    damping_ratios : ndarray, shape (n,)
        Modal damping ratios ``phi.T C phi / (2 w)`` of the undamped modes (exact for classical
        damping; ``inf`` for a rigid-body mode with damping, ``0`` without).
    mode_shapes : ndarray, shape (n_bodies, n)
        Mass-normalised undamped mode shapes, one column per mode, largest entry positive.
    poles : ndarray of complex, shape (2n,)
        Eigenvalues of the first-order system [1/s]; the exact damped behaviour.
    pole_frequencies_hz, pole_damping_ratios : ndarray, shape (2n,)
        ``|pole| / 2 pi`` [Hz] and ``-Re(pole) / |pole|`` for each pole.
    body_names : tuple of str
        Row labels of ``mode_shapes``.
    """

    frequencies_hz: NDArray[np.float64]
    damping_ratios: NDArray[np.float64]
    mode_shapes: NDArray[np.float64]
    poles: NDArray[np.complex128]
    pole_frequencies_hz: NDArray[np.float64]
    pole_damping_ratios: NDArray[np.float64]
    body_names: tuple[str, ...]


def modal_analysis(model: LinearModel) -> ModalResult:
    """Natural frequencies, damping ratios and mode shapes of ``model``.

    Parameters
    ----------
    model : LinearModel

    Returns
    -------
    ModalResult

    Examples
    --------
    >>> from solver import Body, Element, LinearModel
    >>> m = LinearModel([Body("a", 1.0)], [Element("s", "a", "ground", (2 * np.pi) ** 2, 0.0)])
    >>> float(modal_analysis(m).frequencies_hz[0])
    1.0
    """
    w2, phi = sla.eigh(model.K, model.M)
    w2 = np.clip(w2, 0.0, None)
    w = np.sqrt(w2)
    signs = np.sign(phi[np.argmax(np.abs(phi), axis=0), np.arange(phi.shape[1])])
    phi = phi * np.where(signs == 0, 1.0, signs)
    modal_c = np.einsum("im,ij,jm->m", phi, model.C, phi)
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta = np.where(w > 0, modal_c / (2 * w), np.where(modal_c > 0, np.inf, 0.0))
    A, _ = model.state_matrices()
    poles = np.linalg.eigvals(A).astype(complex)
    poles = poles[np.lexsort((poles.imag, np.abs(poles)))]
    mag = np.abs(poles)
    with np.errstate(divide="ignore", invalid="ignore"):
        pz = np.where(mag > 0, -poles.real / mag, 0.0)
    return ModalResult(
        frequencies_hz=w / (2 * np.pi),
        damping_ratios=zeta,
        mode_shapes=phi,
        poles=poles,
        pole_frequencies_hz=mag / (2 * np.pi),
        pole_damping_ratios=pz,
        body_names=model.body_names,
    )
