"""The lower-arm support's task-space impedance law: eqs. (4), (21), (23), (24).

Base frame, M_vd, B_vd, K_vd diagonal (3,)::

    x_d_la = x''_d_la + x_hat_h_la,  xdd_d_la = xdd'_d_la + xdd_hat_h_la    (21), (23)
    xdd_r_la = xdd_d_la - M_vd^-1 (R_la f^e_h_la - B_vd de_la - K_vd e_la)   (4), (24)

`min_joint_bandwidth`: the Routh-Hurwitz bound w > B/(2 z M) + 2 z k/B on a second-order
joint loop; its derivation: docs/design/impedance.md.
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
    loop is stable on every task axis (docs/design/impedance.md), max over the axes of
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
