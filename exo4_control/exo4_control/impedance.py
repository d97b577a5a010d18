"""The lower-arm support's task-space impedance law: eqs. (4), (21), (23), (24).

Linear 3-D task space of the lower-arm support (Sec. 4.1), base frame::

    x_d_la   = x''_d_la + x_hat_h_la                                   (21)
    xdd_d_la = xdd'_d_la + xdd_hat_h_la                                (23)
    e_la = x_d_la - x_la,   de_la = dx_d_la - J_v_la dq
    xdd_r_la = xdd_d_la - M_vd^-1 (R_la f^e_h_la - B_vd de_la - K_vd e_la)   (4), (24)

With ideal tracking (xdd_la = xdd_r_la) the error obeys
M_vd e'' + B_vd e' + K_vd e = f_h_la (Appendix B, B.9).  M_vd, B_vd, K_vd are
diagonal, given as (3,) vectors.

The position form is not ideal tracking: q_r is the double integral of ddq_r and the
joint position loops make q follow it with their own lag.  Per task axis, with the human
contact at rest and K_hat_s_la = K_s_la (so that x_hat_h_la does not depend on x_la), the
law above reads M_vd xdd_r = -(B_vd s + k)(x_la - x_h), k = k_s_la + k_vd.  With a joint
loop x_la = G(s) x_r of second order, G = w^2 / (s^2 + 2 z w s + w^2), the loop's
characteristic polynomial is

    M s^4 + 2 z w M s^3 + M w^2 s^2 + B w^2 s + k w^2

and Routh-Hurwitz gives it stable exactly when w > B/(2 z M) + 2 z k/B
(`min_joint_bandwidth`; the other condition, 2 z w M > B, is then met).  With the
paper's B = 40 M the first term alone is 40/(2 z) = 29 rad/s at z = 0.7, whatever M;
the second grows with k/M: 116 rad/s at M = 0.5 kg, k = 1245 N/m.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ParameterError

__all__ = ["desired_position", "reference_task_acceleration", "min_joint_bandwidth"]

Vec = NDArray[np.float64]


def desired_position(x_ext_la: Vec, x_hat_h_la: Vec) -> Vec:
    """Eq. (21): x_d_la = x''_d_la + x_hat_h_la, (3,) m."""
    return np.asarray(x_ext_la + x_hat_h_la, dtype=np.float64)


def reference_task_acceleration(xdd_d_la: Vec, f_h_la: Vec, e_la: Vec, de_la: Vec,
                                m_vd: Vec, b_vd: Vec, k_vd: Vec) -> Vec:
    """Eqs. (4)/(24): (3,) m/s^2, xdd_d - M_vd^-1 (f_h - B_vd de - K_vd e)."""
    return np.asarray(xdd_d_la - (f_h_la - b_vd * de_la - k_vd * e_la) / m_vd,
                      dtype=np.float64)


def min_joint_bandwidth(m_vd: ArrayLike, b_vd: ArrayLike, k: ArrayLike, *,
                        zeta: float = 0.7) -> float:
    """rad/s: the joint position-loop bandwidth w above which the position-form impedance
    loop is stable on every task axis (module docstring), max over the axes of
    B/(2 z M) + 2 z k/B.

    m_vd kg, b_vd N s/m (> 0), k N/m (>= 0: k_s_la + k_vd), scalars or per-axis arrays;
    zeta the joint loop's damping.
    """
    m, b, kk = (np.asarray(v, dtype=np.float64) for v in (m_vd, b_vd, k))
    for name, value in (("m_vd", m), ("b_vd", b), ("zeta", np.asarray(zeta))):
        if not np.all(np.isfinite(value) & (value > 0)):
            raise ParameterError(f"min_joint_bandwidth: {name} must be finite and > 0, "
                                 f"got {value}")
    if not np.all(np.isfinite(kk) & (kk >= 0)):
        raise ParameterError(f"min_joint_bandwidth: k must be finite and >= 0, got {kk}")
    return float(np.max(b / (2.0 * zeta * m) + 2.0 * zeta * kk / b))
