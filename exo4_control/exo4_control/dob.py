"""Disturbance observer (DOB) per joint: eqs. (15)-(17) and the tau_e* of eq. (25)::

    d_hat  = Q_o G_T^-1 eta dq - Q_o tau_e          (15), (16)
    tau_e* = tau_r - d_hat
    q_o    = 1.1 omega_oc^2 (s + 0.9 omega_oc) / (s + omega_oc)^3     (17), read as squared

tau_e is the torque applied after the i_r saturation (the anti-windup).  The reading of
eq. (17) and the discretisation: docs/design/dob.md.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .drive_model import DriveModel
from .errors import ParameterError
from .filterbank import FilterBank
from .transfer_function import TransferFunction

__all__ = ["q_o", "DisturbanceObserver"]

Vec = NDArray[np.float64]


def q_o(omega_oc: float) -> TransferFunction:
    """Eq. (17), corrected: 1.1 w^2 (s + 0.9 w)/(s + w)^3, w = omega_oc in rad/s."""
    if not (math.isfinite(omega_oc) and omega_oc > 0):
        raise ParameterError(f"omega_oc: expected a cut-off > 0 rad/s, got {omega_oc}")
    w = omega_oc
    return TransferFunction([1.1 * w**2, 1.1 * 0.9 * w**3], [1.0, 3 * w, 3 * w**2, w**3])


class DisturbanceObserver:
    """The DOB bank: d_hat from omega_m = eta dq and the applied motor torque tau_e."""

    def __init__(self, models: Sequence[DriveModel], omega_oc: ArrayLike, *, t_s: float):
        self.models = tuple(models)
        self.omega_oc = np.array(omega_oc, dtype=np.float64).reshape(len(self.models))
        self.t_s = float(t_s)
        self.g_T = tuple(m.g_T() for m in self.models)
        self.q_o = tuple(q_o(float(w)) for w in self.omega_oc)
        self.g_o = tuple(q / g for q, g in zip(self.q_o, self.g_T, strict=True))  # eq. (16)
        self.g_o_discrete = tuple(tf.bilinear(self.t_s) for tf in self.g_o)
        self.q_o_discrete = tuple(tf.zoh(self.t_s) for tf in self.q_o)
        self.omega_bank = FilterBank.from_transfer_functions(self.g_o_discrete)
        self.torque_bank = FilterBank.from_transfer_functions(self.q_o_discrete)
        self._inv_k_n = np.array([1.0 / m.k_n for m in self.models])
        self._d = np.zeros(len(self.models))
        self._q_tau = np.zeros(len(self.models))

    def estimate(self, omega_m: Vec, out: Vec | None = None) -> Vec:
        """(n,) Nm motor side, d_hat_k from omega_m,k and the torques up to k-1.

        Call `update` with the applied torque of the same tick before the next call.
        """
        d = self._d if out is None else out
        self.omega_bank.step(omega_m, d)
        d -= self.torque_bank.output(self._q_tau)
        return d

    def update(self, tau_applied: Vec) -> None:
        """Feed the motor-side torque actually applied at this tick (after saturation)."""
        self.torque_bank.update(tau_applied)

    def set_steady(self, omega_m: ArrayLike, *, mask: NDArray[np.bool_] | None = None) -> None:
        """Steady state of a constant omega_m with the nominal torque G_T(0)^-1 omega_m.

        d_hat then starts at zero: the observer assumes no disturbance until it sees one.
        """
        w = np.asarray(omega_m, dtype=np.float64)
        self.omega_bank.set_steady(w, mask=mask)
        self.torque_bank.set_steady(w * self._inv_k_n, mask=mask)
