"""Resolution of the task acceleration and the upper-arm null-space force control, eqs. (5)-(8)::

    tau_xi = Je_v_ua^T K_f (f^e_hd_ua - f^e_h_ua)                        (6)
    xi     = M_xi^-1 (tau_xi - B_xi dq)                                  (8)
    ddq_r  = J^+ (xdd_r_la - dJ/dt dq) + (I - J^+ J) xi,  J = J_v_la     (7), (24)

J^+ is selectively damped below eps = 2 lambda; N = v_4 v_4^T is an exact projector.
Why: docs/design/nullspace.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from exo4_description.compiled import njit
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


@njit  # called by the compiled resolve_into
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


@njit  # also called by planner_kernel
def det3(a: float, b: float, c: float, d: float, e: float, f: float, g: float, h: float,
          i: float) -> float:
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


@njit  # called by the compiled resolve_into
def sym3_min_eigenvalue(a00: float, a01: float, a02: float, a11: float, a12: float,
                         a22: float) -> float:
    """Smallest eigenvalue of a symmetric 3 x 3 matrix (closed form, trigonometric)."""
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p2 = (b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * (a01 * a01 + a02 * a02 + a12 * a12)) / 6.0
    if p2 <= 0.0:
        return q
    p = math.sqrt(p2)
    r = det3(b00, a01, a02, a01, b11, a12, a02, a12, b22) / (2.0 * p2 * p)
    r = min(1.0, max(-1.0, r))
    return q + 2.0 * p * math.cos(math.acos(r) / 3.0 + 2.0 * math.pi / 3.0)


def resolve_acceleration(J: Mat, xdd: Vec, xi: Vec, *, damping: float) -> tuple[Vec, Vec, float]:
    """Eq. (7)/(24) in one pass: (J^+ xdd, N xi, sigma_min), the same J^+ and N as `resolve`.

    xdd (3,) is the task acceleration minus dJ/dt dq; xi (4,) the null-space
    acceleration of eq. (8).  Away from the damped band (sigma_min >= 2 lambda) this
    avoids the SVD: J^+ = J^T (J J^T)^-1 (= V S^-1 U^T exactly for a full-rank J), and
    the null direction v_4 is the vector of signed 3 x 3 minors of J (each row of J
    dotted with it is a determinant with a repeated row, so J v_4 = 0), normalised.
    In the damped band it falls back to the SVD of `resolve`.
    """
    ddq_task = np.empty(4)
    ddq_null = np.empty(4)
    sigma_min = resolve_into(J, xdd, xi, damping, ddq_task, ddq_null)
    return ddq_task, ddq_null, sigma_min


@njit  # also called by planner_kernel
def resolve_into(J, xdd, xi, damping, task, null):
    """`resolve_acceleration` into task, null (4,) in place; returns sigma_min.  The SVD
    of the damped band allocates; the closed form does not."""
    a, b, c, d = J[0, 0], J[0, 1], J[0, 2], J[0, 3]
    e, f, g, h = J[1, 0], J[1, 1], J[1, 2], J[1, 3]
    i, j, k, m = J[2, 0], J[2, 1], J[2, 2], J[2, 3]
    s00 = a * a + b * b + c * c + d * d
    s01 = a * e + b * f + c * g + d * h
    s02 = a * i + b * j + c * k + d * m
    s11 = e * e + f * f + g * g + h * h
    s12 = e * i + f * j + g * k + h * m
    s22 = i * i + j * j + k * k + m * m
    lam_min = sym3_min_eigenvalue(s00, s01, s02, s11, s12, s22)
    sigma_min = math.sqrt(lam_min) if lam_min > 0.0 else 0.0
    if sigma_min < 2.0 * damping:
        # The SVD of `resolve`: J^+ xdd = V S_damped^-1 U^T xdd, N xi = v_4 (v_4 . xi).
        U, sv, Vt = np.linalg.svd(np.ascontiguousarray(J))
        for col in range(4):
            task[col] = 0.0
        for r in range(3):
            t = damped_inverse(sv[r], damping) * (U[0, r] * xdd[0] + U[1, r] * xdd[1]
                                                  + U[2, r] * xdd[2])
            for col in range(4):
                task[col] += Vt[r, col] * t
        dot = Vt[3, 0] * xi[0] + Vt[3, 1] * xi[1] + Vt[3, 2] * xi[2] + Vt[3, 3] * xi[3]
        for col in range(4):
            null[col] = Vt[3, col] * dot
        return sv[2]
    n0, n1 = det3(b, c, d, f, g, h, j, k, m), -det3(a, c, d, e, g, h, i, k, m)
    n2, n3 = det3(a, b, d, e, f, h, i, j, m), -det3(a, b, c, e, f, g, i, j, k)
    # y = (J J^T)^-1 xdd by the adjugate (J J^T is symmetric positive definite here).
    x0, x1, x2 = xdd[0], xdd[1], xdd[2]
    c00 = s11 * s22 - s12 * s12
    c01 = s02 * s12 - s01 * s22
    c02 = s01 * s12 - s02 * s11
    c11 = s00 * s22 - s02 * s02
    c12 = s01 * s02 - s00 * s12
    c22 = s00 * s11 - s01 * s01
    det = s00 * c00 + s01 * c01 + s02 * c02
    y0 = (c00 * x0 + c01 * x1 + c02 * x2) / det
    y1 = (c01 * x0 + c11 * x1 + c12 * x2) / det
    y2 = (c02 * x0 + c12 * x1 + c22 * x2) / det
    task[0] = a * y0 + e * y1 + i * y2
    task[1] = b * y0 + f * y1 + j * y2
    task[2] = c * y0 + g * y1 + k * y2
    task[3] = d * y0 + h * y1 + m * y2
    scale = (n0 * xi[0] + n1 * xi[1] + n2 * xi[2] + n3 * xi[3]) / (
        n0 * n0 + n1 * n1 + n2 * n2 + n3 * n3)
    null[0] = n0 * scale
    null[1] = n1 * scale
    null[2] = n2 * scale
    null[3] = n3 * scale
    return sigma_min
