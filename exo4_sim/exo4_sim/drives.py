"""The four current-controlled DC drives of the rig in the time domain (Appendix C, Fig. 6).

Per joint, (4,) arrays::

    dv_c/dt = k_c (i_r - h_c i_a),   |i_r| <= v_c_max,  |v_c| <= v_lim     (g_c = k_c/s)
    l_a di_a/dt = k_r v_c - r_a i_a - k_b eta dq,   k_b = 1/k_s
    J_refl ddq = eta k_t i_a - f_v dq - tau_loss - tau_L,  J_refl = j_m eta^2 + j_g

Each sub-step is integrated exactly (matrix exponential, Van Loan for the mean current).
Modelling choices and what is neglected: docs/design/drives.md.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

from exo4_description.config import N_JOINTS, DriveParams

from .errors import SimError

__all__ = ["DriveBank", "V_S_DEFAULT"]

Vec = NDArray[np.float64]

V_S_DEFAULT = 0.02   # rad/s at the output, tanh velocity scale of the Coulomb-type terms.
                     # ASSUMPTION: ~1 deg/s, well below the trials' joint rates


def _param(drives: Sequence[DriveParams], name: str) -> Vec:
    return np.array([float(getattr(d, name)) for d in drives])


class DriveBank:
    """Exact sub-step integration of the four CCDC drives' electrical dynamics.

    drives: the (true, possibly perturbed) DriveParams of the four joints.
    h: s, the sub-step the electrical update is discretised for.
    coulomb: (4,) Nm output-side Coulomb friction, default none.
    friction: False removes every friction and loss term (the energy test's plant).
    """

    def __init__(self, drives: Sequence[DriveParams], h: float, *,
                 coulomb: ArrayLike | None = None, friction: bool = True,
                 v_s: float = V_S_DEFAULT) -> None:
        if len(drives) != N_JOINTS:
            raise SimError(f"DriveBank: expected {N_JOINTS} drives, got {len(drives)}")
        if not (h > 0 and np.isfinite(h)):
            raise SimError(f"DriveBank: the sub-step h must be > 0, got {h}")
        if not v_s > 0:
            raise SimError(f"DriveBank: v_s must be > 0, got {v_s}")
        self.h = float(h)
        self.v_s = float(v_s)
        self.r_a = _param(drives, "r_a")
        self.l_a = _param(drives, "l_a")
        self.k_t = _param(drives, "k_t")
        self.k_b = 1.0 / _param(drives, "k_s")
        self.eta = _param(drives, "eta")
        self.k_c = _param(drives, "k_c")
        self.k_r = np.array([d.k_r for d in drives])
        self.h_c = np.array([d.h_c for d in drives])
        self.V_dc = _param(drives, "V_dc")
        self.v_c_max = _param(drives, "v_c_max")
        self.i_s_max = _param(drives, "i_s_max")
        self.v_lim = np.minimum(self.v_c_max, self.V_dc / self.k_r)   # integrator clamp
        self._v_lim_list = self.v_lim.tolist()
        self.tau_a = self.l_a / self.r_a
        # Output-side mechanics (Table C2 moved to the output by eta^2).
        f_m = _param(drives, "i_0") * self.k_t / _param(drives, "dq_max_motor")
        self.J_refl = _param(drives, "j_m") * self.eta**2 + _param(drives, "j_g")
        on = 1.0 if friction else 0.0
        self.f_v = on * (f_m * self.eta**2 + _param(drives, "f_g"))
        self.loss = on * (1.0 - _param(drives, "gear_efficiency"))
        if coulomb is None:
            self.tau_c = np.zeros(N_JOINTS)
        else:
            tau_c = np.asarray(coulomb, dtype=np.float64).reshape(-1)
            if tau_c.shape != (N_JOINTS,) or np.any(tau_c < 0) or not np.all(np.isfinite(tau_c)):
                raise SimError(f"DriveBank: coulomb must be (4,) finite values >= 0, got {coulomb}")
            self.tau_c = on * tau_c
        self.friction = friction
        self._has_tanh = bool(np.any(self.loss > 0) or np.any(self.tau_c > 0))
        self._f_v_list = self.f_v.tolist()
        self._loss_list = self.loss.tolist()
        self._tau_c_list = self.tau_c.tolist()
        self._build_discretisation()

    # -- electrical ------------------------------------------------------------
    def _build_discretisation(self) -> None:
        """G (12, 16): [i', v', i_mean] = G @ [i, v_c, omega_m, i_r], exact over h."""
        h = self.h
        G = np.zeros((3 * N_JOINTS, 4 * N_JOINTS))
        for j in range(N_JOINTS):
            r, lq, kr, kc, hc, kb = (self.r_a[j], self.l_a[j], self.k_r[j], self.k_c[j],
                                     self.h_c[j], self.k_b[j])
            F = np.zeros((4, 4))          # augmented [[A, B], [0, 0]], state [i, v, omega, i_r]
            F[0, 0], F[0, 1], F[0, 2] = -r / lq, kr / lq, -kb / lq
            F[1, 0], F[1, 3] = -kc * hc, kc
            big = np.zeros((8, 8))        # Van Loan: the integral of expm(F s) over [0, h]
            big[:4, :4] = F
            big[:4, 4:] = np.eye(4)
            E = expm(big * h)
            Phi = E[:4, :4]
            mean = E[:4, 4:] / h
            for row, src in ((0, Phi[0]), (1, Phi[1]), (2, mean[0])):
                for col in range(4):
                    G[row * N_JOINTS + j, col * N_JOINTS + j] = src[col]
        self._G = G
        self._decay = np.exp(-h / self.tau_a)
        self._mean_decay = self.tau_a / h * (1.0 - self._decay)

    def _saturated(self, i_a: Vec, sign: Vec, omega_m: Vec) -> tuple[Vec, Vec]:
        """Exact RL step at the limit voltage sign * k_r v_lim: (i_a(h), mean i_a)."""
        v_a = sign * np.minimum(self.k_r * self.v_lim, self.V_dc)
        i_inf = (v_a - self.k_b * omega_m) / self.r_a
        return (i_inf + (i_a - i_inf) * self._decay,
                i_inf + (i_a - i_inf) * self._mean_decay)

    def command(self, i_r: Vec) -> Vec:
        """The analog set value after the +/- v_c_max (10 V) input saturation."""
        return np.minimum(np.maximum(i_r, -self.v_c_max), self.v_c_max)   # np.clip, cheaper

    def advance(self, i_a: Vec, v_c: Vec, sat: Vec, i_r: Vec, omega_m: Vec,
                enabled: bool = True) -> tuple[Vec, Vec, Vec, Vec]:
        """One sub-step h: (i_a', v_c', sat', mean i_a over the step).

        i_a: (4,) A armature current; v_c: (4,) V controller output; sat: (4,) in
        {-1, 0, 1}, the side the integrator is held at; i_r: (4,) V set value, already
        saturated (`command`); omega_m: (4,) rad/s motor speed, held over the step.
        """
        if not enabled:
            zero = np.zeros(N_JOINTS)
            return zero, zero.copy(), zero.copy(), zero.copy()
        held_before = any(sat.tolist())
        if held_before:
            sat = sat.copy()
            # Anti-windup: a held integrator is released once the error turns inwards.
            release = (sat != 0) & (sat * (i_r - self.h_c * i_a) <= 0)
            sat[release] = 0.0
        out = self._G @ np.concatenate((i_a, v_c, omega_m, i_r))
        i_new, v_new, i_mean = out[:N_JOINTS], out[N_JOINTS:2 * N_JOINTS], out[2 * N_JOINTS:]
        # Scalar test first: numpy reductions on 4 elements cost more than the loop.
        if any(abs(v) > lim for v, lim in zip(v_new.tolist(), self._v_lim_list, strict=True)):
            over = np.abs(v_new) > self.v_lim
            sat = np.where(over & (sat == 0), np.sign(v_new), sat)
            held_before = True
        if held_before and any(sat.tolist()):
            held = sat != 0
            i_s, m_s = self._saturated(i_a, sat, omega_m)
            i_new = np.where(held, i_s, i_new)
            i_mean = np.where(held, m_s, i_mean)
            v_new = np.where(held, sat * self.v_lim, v_new)
        return i_new, v_new, sat, i_mean

    # -- output-side mechanics ---------------------------------------------------
    def motor_torque(self, i_a: Vec) -> Vec:
        """(4,) Nm at the output before the gear loss: eta k_t i_a."""
        return self.eta * self.k_t * i_a

    def friction_torque(self, dq: Vec, tau_m: Vec) -> tuple[Vec, Vec]:
        """(tau_f, d tau_f / d dq), (4,) each: viscous + gear loss + Coulomb at the output.

        The derivative lets the mechanics treat friction linearly implicitly, so the
        stiff tanh near dq = 0 cannot destabilise the fixed step.
        """
        if not self._has_tanh:
            return self.f_v * dq, self.f_v
        # Scalar loop: on 4 elements it costs half of the ~12 numpy calls it replaces.
        inv = 1.0 / self.v_s
        tau_f, slope = [], []
        for v, t, f, loss, c in zip(dq.tolist(), tau_m.tolist(), self._f_v_list,
                                    self._loss_list, self._tau_c_list, strict=True):
            th = math.tanh(v * inv)
            amp = loss * abs(t) + c
            tau_f.append(f * v + amp * th)
            slope.append(f + amp * inv * (1.0 - th * th))
        return np.array(tau_f), np.array(slope)

    # -- analytic figures the tests compare against --------------------------------
    @property
    def current_loop_time_constant(self) -> Vec:
        """(4,) s, 1 / (h_c k_c k_r k_a): the closed current loop with tau_a neglected."""
        return self.r_a / (self.h_c * self.k_c * self.k_r)
