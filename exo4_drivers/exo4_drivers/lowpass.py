"""First-order low-pass filter, 1 / (s / omega + 1), discretised exactly for a held input.

    y[k] = y[k-1] + alpha (x[k] - y[k-1]),   alpha = 1 - exp(-omega dt)

`dt` is the actual interval since the previous sample, so a late or missed sample does
not change the filter's time constant.  omega = 0 means "no filter" (alpha = 1).
Changing omega keeps the state, so a run-time change of the cut-off is not a step.
"""

from __future__ import annotations

import math

import numpy as np
from exo4_description.validate import as_vector
from numpy.typing import ArrayLike, NDArray

from .errors import DriversConfigError, SampleError

__all__ = ["FirstOrderLowPass", "smoothing_factor"]

Vec = NDArray[np.float64]


def smoothing_factor(omega: float, dt: float) -> float:
    """alpha = 1 - exp(-omega dt) (1 when omega = 0: the filter passes the input)."""
    if omega == 0.0:
        return 1.0
    return -math.expm1(-omega * dt)


class FirstOrderLowPass:
    """A bank of `n` identical first-order low-pass filters with cut-off `omega` (rad/s)."""

    def __init__(self, omega: float, n: int) -> None:
        self.omega = omega
        self._n = n
        self._y = np.zeros(n)
        self._primed = False

    @property
    def omega(self) -> float:
        """Cut-off in rad/s (0 = off)."""
        return self._omega

    @omega.setter
    def omega(self, value: float) -> None:
        if not (math.isfinite(value) and value >= 0):
            raise DriversConfigError(f"low-pass cut-off: expected a finite value >= 0 rad/s, "
                                     f"got {value}")
        self._omega = float(value)

    @property
    def primed(self) -> bool:
        """False until the first sample (which initialises the state to the input)."""
        return self._primed

    def reset(self) -> None:
        self._primed = False
        self._y[:] = 0.0

    def update(self, x: ArrayLike, dt: float) -> Vec:
        """Filter one sample `x` (n,) taken `dt` s after the previous one; a new array."""
        xv = as_vector(x, self._n, "low-pass input")
        if not self._primed:
            self._y[:] = xv
            self._primed = True
            return self._y.copy()
        if not (math.isfinite(dt) and dt > 0):
            raise SampleError(f"low-pass: the sample interval must be > 0 s, got {dt}")
        self._y += smoothing_factor(self._omega, dt) * (xv - self._y)
        return self._y.copy()
