"""Resolution of the task acceleration and the upper-arm null-space force control, eqs. (5)-(8).

    tau_xi = Je_v_ua^T K_f (f^e_hd_ua - f^e_h_ua)                        (6)
    xi     = M_xi^-1 (tau_xi - B_xi dq)                                  (8)
    ddq_r  = J^+ (xdd_r_la - dJ/dt dq) + (I - J^+ J) xi,  J = J_v_la     (7), (24)

J_v_la is 3 x 4, so away from singularities (5) has an exact solution and a
one-dimensional null space.  `resolve` computes the SVD J = U S V^T once and gives

- the pseudo-inverse with *selective* damping: each singular value at or above the
  threshold eps = 2 lambda (lambda = jacobian_damping, m) is inverted exactly
  (1/sigma_i); below it, sigma_i / (sigma_i^2 + lambda_i^2) with the variable damping
  lambda_i^2 = lambda^2 (1 - (sigma_i/eps)^2), which is continuous at eps, goes to 0
  at a singularity and never exceeds 0.58/lambda in between.  Away from
  singularities J J^+ = I exactly, so the task acceleration is achieved exactly
  (test 2 needs that);
- the projector from the exact SVD, N = I - V_3 V_3^T = v_4 v_4^T (V_3 the first three
  right singular vectors), which is an exact orthogonal projector onto the null space
  of the rank-3 part for every J, singular or not: J N = U S V^T v_4 v_4^T = 0 to
  rounding.  With damped least squares the textbook (I - J^+ J) is not a projector and
  would leak xi into the task; this one never does.  At an exact singularity the true
  null space is two-dimensional; N keeps only v_4 there, so the null-space motion
  can never excite the degenerate task direction either.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["null_space_torque", "null_space_acceleration", "TaskResolution", "damped_inverse",
           "resolve", "resolve_acceleration"]

Vec = NDArray[np.float64]
Mat = NDArray[np.float64]


def null_space_torque(Je_v_ua: Mat, k_f: Vec, f_hd_ua: Vec, f_e_ua: Vec) -> Vec:
    """Eq. (6): (4,) Nm, Je_v_ua^T K_f (f_hd_ua - f^e_h_ua), forces in upper_arm_support."""
    return np.asarray(Je_v_ua.T @ (k_f * (f_hd_ua - f_e_ua)), dtype=np.float64)


def null_space_acceleration(tau_xi: Vec, dq: Vec, m_xi: Vec, b_xi: Vec) -> Vec:
    """Eq. (8): (4,) rad/s^2, M_xi^-1 (tau_xi - B_xi dq), M_xi, B_xi diagonal."""
    return np.asarray((tau_xi - b_xi * dq) / m_xi, dtype=np.float64)


@dataclass(frozen=True)
class TaskResolution:
    """The pieces of eq. (7) at one configuration."""

    J_pinv: Mat       # (4, 3) rad/m, selectively damped pseudo-inverse of J_v_la
    N: Mat            # (4, 4) exact null-space projector v_4 v_4^T
    sigma: Vec        # (3,) m, singular values of J_v_la, descending
    damped: bool      # True when sigma_min < 2 lambda (the damped band)

    def __post_init__(self) -> None:
        if self.J_pinv.shape != (4, 3) or self.N.shape != (4, 4) or self.sigma.shape != (3,):
            raise ValueError("TaskResolution: expected J_pinv (4, 3), N (4, 4), sigma (3,)")


def damped_inverse(sigma: float, damping: float) -> float:
    """Selectively damped inverse of one singular value (threshold 2 lambda)."""
    eps = 2.0 * damping
    if sigma >= eps:
        return 1.0 / sigma
    lam2 = damping * damping * (1.0 - (sigma / eps) ** 2)
    return sigma / (sigma * sigma + lam2)


def resolve(J: Mat, *, damping: float) -> TaskResolution:
    """SVD-based pseudo-inverse (damped below 2 `damping`) and projector of J (3, 4)."""
    U, s, Vt = np.linalg.svd(J, full_matrices=True)
    inv = np.array([damped_inverse(float(si), damping) for si in s])
    J_pinv = (Vt[:3].T * inv) @ U.T
    v4 = Vt[3]
    return TaskResolution(J_pinv=J_pinv, N=np.outer(v4, v4), sigma=s,
                          damped=bool(s[-1] < 2.0 * damping))


def resolve_acceleration(J: Mat, xdd: Vec, xi: Vec, *, damping: float) -> tuple[Vec, Vec, float]:
    """Eq. (7)/(24) in one pass: (J^+ xdd, N xi, sigma_min) with `resolve`'s J^+ and N.

    xdd (3,) is the task acceleration minus dJ/dt dq; xi (4,) the null-space
    acceleration of eq. (8).  Same numbers as `resolve`, without forming J^+ or N.
    """
    U, s, Vt = np.linalg.svd(J, full_matrices=True)
    s0, s1, s2 = s.tolist()
    s_inv = np.array([damped_inverse(s0, damping), damped_inverse(s1, damping),
                      damped_inverse(s2, damping)])
    ddq_task = Vt[:3].T @ (s_inv * (U.T @ xdd))
    v4 = Vt[3]
    ddq_null = v4 * float(v4 @ xi)
    return ddq_task, ddq_null, s2
