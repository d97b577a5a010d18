"""The apparent impedance of the lower-arm support, eq. (29), measured and ideal.

Measurement.  The (infinitely stiff) human moves the lower-arm contact sinusoidally,
x_h_la = x0 + e_i a sin(w t), along base axis i; the fundamental of the force on the
human f_h_la (3,) and of the motion give one column of the apparent impedance matrix

    Z_app(j w)[:, i] = -F_h_la(j w) / X_h_la,i(j w)

The sign makes Z_app the force the human has to push against per unit of its own
displacement (positive real k_s when the support does not move at all): eq. (20) gives
f_h_la = K_s (x_la - x_h_la), the force ON the human, which opposes the human's motion.
|z_app,ii| is what eq. (29) bounds by k_s_la,i; with all three axes excited the
largest singular value of Z_app is the bound over every direction.

Ideal.  With ideal impedance control the exoskeleton's impedance is z_d = m s^2 + b s +
k (Sec. 8), and eq. (29) combines it with the support spring: z_d k_s / (z_d + k_s).
Note that this series combination is NOT bounded by k_s at every frequency: at
w^2 = (k_s + k)/m the real part of z_d + k_s vanishes and its magnitude is
|z_d| k_s / (b w) > k_s, since |z_d| > b w (e.g. m = 0.5 kg, b = 20 N s/m, k_s = 1245 N/m:
1.6 k_s at 7.9 Hz; k_s = 312 N/m: 1.18 k_s at 4.0 Hz).  The paper's claim "always
limited by k_s" holds only where |z_d + k_s| >= |z_d|, i.e. away from that resonance.

Amplitudes.  `amplitude_for` keeps the human's acceleration a w^2 <= 2 m/s^2 (and a <=
5 mm, half the spring travel), so the exoskeleton's actuators are not driven into
saturation by the test itself and the loop stays in its small-signal range.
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
