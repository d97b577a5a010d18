"""Least-squares fundamental of a sampled signal: y ~ Re(Y e^{j w t}) + c."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["fit_fundamental"]

Vec = NDArray[np.float64]


def fit_fundamental(t: Vec, y: NDArray[np.float64], frequency: float, *,
                    drift: bool = False) -> NDArray[np.complex128]:
    """Least-squares fundamental of y (N,) or (N, m) at `frequency` Hz: the complex
    amplitude Y with y ~ Re(Y e^{j w t}) + c (a constant is fitted too; with drift, also
    a ramp c' t)."""
    w = 2.0 * math.pi * frequency
    cols = [np.cos(w * t), np.sin(w * t), np.ones_like(t)] + ([t] if drift else [])
    A = np.column_stack(cols)
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    # y = a cos + b sin = Re((a - j b) e^{jwt})
    return np.asarray(coef[0] - 1j * coef[1], dtype=np.complex128)


