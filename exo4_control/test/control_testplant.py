"""Test helper: an independent "true" CCDC drive, the Fig. 6 block diagram as an ODE.

Written for the tests only, from the block diagram and the raw `DriveParams`
(Tables C1/C3); it does not use exo4_control's drive model or filters.  Per drive
the state is::

    u_c   current-controller output, V      u_c'  = k_c (i_r - h_c i_a)          (g_c = k_c/s)
    v_a   converter output, V               v_a'  = (k_r u_c - v_a)/(t_r/2)      (PWM lag)
    i_a   armature current, A               i_a'  = (k_a (v_a - k_b w) - i_a)/tau_a
    w     rotor speed, rad/s                j w'  = k_t i_a - tau_Lm - f w
    th    rotor angle, rad                  th'   = w

with j = (1 + inertia_error) (j_m + j_g/eta^2), f = f_m + f_g/eta^2, and the load
torque reaching the motor tau_Lm = tau_L / (eta * efficiency) (efficiency = 1 is the
nominal model; the rig's 0.72-0.75 is a realistic mismatch: the motor must supply
more than tau_L/eta).  The 1 kHz controller output i_r is sampled and held.

Integration: exact zero-order-hold discretisation at the fine step h (1e-5 s, the
load torque is held over each h, i_r over each controller tick), lifted to the
controller tick, so a long simulation costs one small matrix product per tick.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

from exo4_description.config import DriveParams

__all__ = ["TruePlant", "continuous_model"]

Vec = NDArray[np.float64]


def continuous_model(d: DriveParams, *, efficiency: float = 1.0, inertia_error: float = 0.0,
                     link_inertia: float = 0.0) -> tuple[Vec, Vec, Vec]:
    """(A (5, 5), B_i (5,), B_L (5,)): x' = A x + B_i i_r + B_L tau_L (output-shaft tau_L).

    link_inertia: kg m^2 of a link rigidly on the output shaft (it adds link/eta^2 to the
    motor-side inertia; tau_L is then the torque on the link beyond its inertia).
    """
    k_a = 1.0 / d.r_a
    tau_a = d.l_a / d.r_a
    k_b = 1.0 / d.k_s
    f = d.i_0 * d.k_t / d.dq_max_motor + d.f_g / d.eta**2
    j = (1.0 + inertia_error) * (d.j_m + d.j_g / d.eta**2) + link_inertia / d.eta**2
    k_r = d.V_dc / d.v_c_max
    h_c = d.v_c_max / d.i_s_max
    half_tr = 0.5 / d.f_c
    A = np.zeros((5, 5))
    A[0, 2] = -d.k_c * h_c
    A[1, 0] = k_r / half_tr
    A[1, 1] = -1.0 / half_tr
    A[2, 1] = k_a / tau_a
    A[2, 2] = -1.0 / tau_a
    A[2, 3] = -k_a * k_b / tau_a
    A[3, 2] = d.k_t / j
    A[3, 3] = -f / j
    A[4, 3] = 1.0
    B_i = np.zeros(5)
    B_i[0] = d.k_c
    B_L = np.zeros(5)
    B_L[3] = -1.0 / (d.eta * efficiency * j)
    return A, B_i, B_L


@dataclass
class TruePlant:
    """n independent drives, advanced one controller tick at a time."""

    drives: Sequence[DriveParams]
    t_s: float = 1e-3
    h: float = 1e-5
    efficiency: Sequence[float] | None = None
    inertia_error: float = 0.0

    def __post_init__(self) -> None:
        n = len(self.drives)
        sub = int(round(self.t_s / self.h))
        assert abs(sub * self.h - self.t_s) < 1e-12, "t_s must be a multiple of h"
        self.sub = sub
        eff = [1.0] * n if self.efficiency is None else list(self.efficiency)
        self.Phi = np.zeros((n, 5, 5))
        self.G_i = np.zeros((n, 5))
        self.W = np.zeros((n, sub, 5))  # effect of tau_L held over fine step k of a tick
        for c, d in enumerate(self.drives):
            A, B_i, B_L = continuous_model(d, efficiency=eff[c],
                                           inertia_error=self.inertia_error)
            M = np.zeros((7, 7))
            M[:5, :5] = A * self.h
            M[:5, 5] = B_i * self.h
            M[:5, 6] = B_L * self.h
            E = expm(M)
            Ph, Gi, GL = E[:5, :5], E[:5, 5], E[:5, 6]
            powers = [np.eye(5)]
            for _ in range(sub):
                powers.append(Ph @ powers[-1])
            self.Phi[c] = powers[sub]
            self.G_i[c] = sum(powers[k] @ Gi for k in range(sub))
            for k in range(sub):
                self.W[c, k] = powers[sub - 1 - k] @ GL
        self.eta = np.array([d.eta for d in self.drives])
        self.x = np.zeros((n, 5))
        # Block-diagonal lifted matrices: one (5n x 5n) product per tick.
        self._Phi_blk = np.zeros((5 * n, 5 * n))
        for c in range(n):
            self._Phi_blk[5 * c:5 * c + 5, 5 * c:5 * c + 5] = self.Phi[c]

    def disturbance_effect(self, tau_L: Callable[[Vec], Vec], n_ticks: int, *,
                           chunk: int = 500) -> Vec:
        """(n_ticks, n, 5) per-tick state increments of tau_L(t) (t (m,) -> (m, n)).

        tau_L is sampled at every fine step and held over it; computed in chunks of
        ticks to bound the memory.
        """
        out = np.zeros((n_ticks, self.Phi.shape[0], 5))
        for start in range(0, n_ticks, chunk):
            stop = min(start + chunk, n_ticks)
            t = (start * self.sub + np.arange((stop - start) * self.sub)) * self.h
            tau = tau_L(t).reshape(stop - start, self.sub, -1)      # (ticks, sub, n)
            out[start:stop] = np.einsum("tkn,nki->tni", tau, self.W)
        return out

    def step(self, i_r: Vec, dx: Vec) -> None:
        """Advance one tick with i_r held and the precomputed disturbance increment dx."""
        x = self._Phi_blk @ self.x.ravel()
        self.x = x.reshape(-1, 5) + self.G_i * i_r[:, None] + dx

    @property
    def q(self) -> Vec:
        """(n,) rad output angle."""
        return self.x[:, 4] / self.eta

    @property
    def dq(self) -> Vec:
        """(n,) rad/s output speed."""
        return self.x[:, 3] / self.eta
