"""The apparent impedance of the lower-arm support, eq. (29), measured and ideal::

    Z_app(j w)[:, i] = -F_h_la(j w) / X_h_la,i(j w)       (measured, per excited axis)
    z_ideal = z_d k_s / (z_d + k_s),  z_d = m s^2 + b s + k   (Sec. 8)

`amplitude_for` keeps a w^2 <= 2 m/s^2 and a <= 5 mm.  The sign, and where the ideal
exceeds k_s: docs/design/experiments.impedance.md.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["apparent_impedance", "ideal_impedance", "series_with_support", "amplitude_for",
           "MAX_AMPLITUDE", "MAX_ACCELERATION"]

Complex = NDArray[np.complex128]
MAX_AMPLITUDE = 0.005      # m, half the 10 mm travel
MAX_ACCELERATION = 2.0     # m/s^2 of the human contact. ASSUMPTION: small signal


def apparent_impedance(F: ArrayLike, X: complex) -> Complex:
    """One column of Z_app (3,) N/m: -F / X (F (3,) N and X m complex amplitudes)."""
    if X == 0:
        raise ZeroDivisionError("apparent_impedance: the motion's amplitude is zero")
    return np.asarray(-np.asarray(F, dtype=np.complex128) / X, dtype=np.complex128)


def ideal_impedance(frequency: ArrayLike, m: float, b: float, k: float) -> Complex:
    """z_d(j w) = m (j w)^2 + b j w + k at `frequency` Hz (Sec. 8)."""
    s = 2j * math.pi * np.asarray(frequency, dtype=np.float64)
    return np.asarray(m * s * s + b * s + k, dtype=np.complex128)


def series_with_support(z_d: ArrayLike, k_s: float) -> Complex:
    """Eq. (29): z_d k_s / (z_d + k_s), the impedance behind the support spring."""
    z = np.asarray(z_d, dtype=np.complex128)
    return np.asarray(z * k_s / (z + k_s), dtype=np.complex128)


def amplitude_for(frequency: float, *, max_amplitude: float = MAX_AMPLITUDE,
                  max_acceleration: float = MAX_ACCELERATION) -> float:
    """m: min(max_amplitude, max_acceleration / w^2) for a sine at `frequency` Hz."""
    w = 2.0 * math.pi * frequency
    return float(min(max_amplitude, max_acceleration / (w * w)))
