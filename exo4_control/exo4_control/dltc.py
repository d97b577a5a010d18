"""Dynamic load-torque compensator (DLTC) per joint: eqs. (12)-(14)::

    q_Dc   = (s/(0.98 omega_c) + 1) / (s/omega_c + 1)^6          (13)
    N_Dc_f = n_Dc q_Dc,  N_Dc_f(0) = h_c/k_t                     (14)

applied to tau_Lm = tau_L/eta, N_Dc_f discretised whole (Tustin).  The SLTC is its static
gain on the same q_Dc-filtered measurement.  Why: docs/design/dltc.md.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from .drive_model import DriveModel
from .errors import ParameterError
from .filterbank import FilterBank
from .transfer_function import TransferFunction

__all__ = ["q_dc", "n_dc_f", "DynamicLoadTorqueCompensator"]

Vec = NDArray[np.float64]


def q_dc(omega_c: float) -> TransferFunction:
    """Eq. (13): (s/(0.98 omega_c) + 1)/(s/omega_c + 1)^6, omega_c in rad/s."""
    if not (math.isfinite(omega_c) and omega_c > 0):
        raise ParameterError(f"omega_c: expected a cut-off > 0 rad/s, got {omega_c}")
    den = np.array([1.0])
    for _ in range(6):
        den = np.polymul(den, [1.0 / omega_c, 1.0])
    return TransferFunction([1.0 / (0.98 * omega_c), 1.0], den)


def n_dc_f(model: DriveModel, omega_c: float) -> TransferFunction:
    """Eq. (14): N_Dc_f = n_Dc q_Dc, V per motor-side Nm."""
    return model.n_Dc() * q_dc(omega_c)


class DynamicLoadTorqueCompensator:
    """The DLTC bank: i_r2 = N_Dc_f(z) tau_Lm for every joint (eq. 25, first term)."""

    def __init__(self, models: Sequence[DriveModel], omega_c: float, *, t_s: float):
        self.models = tuple(models)
        self.omega_c = float(omega_c)
        self.t_s = float(t_s)
        self.continuous = tuple(n_dc_f(m, self.omega_c) for m in self.models)
        self.discrete = tuple(tf.bilinear(self.t_s) for tf in self.continuous)
        self.bank = FilterBank.from_transfer_functions(self.discrete)
        self.static_gain = np.array([m.sltc_gain for m in self.models])  # (n,) V/Nm
        # The SLTC's input filter q_Dc (Tustin), one per joint (docs/design/dltc.md).
        self.filter_discrete = tuple(q_dc(self.omega_c).bilinear(self.t_s)
                                     for _ in self.models)

    def step(self, tau_Lm: Vec, out: Vec | None = None) -> Vec:
        """(n,) V, the DLTC current reference for the motor-side load torques (n,) Nm."""
        return self.bank.step(tau_Lm, out)

    def set_steady(self, tau_Lm: Vec) -> None:
        """Start from the steady state of the present load torque (no transient)."""
        self.bank.set_steady(tau_Lm)
