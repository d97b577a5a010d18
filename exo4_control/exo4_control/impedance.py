"""The lower-arm support's task-space impedance law: eqs. (4), (21), (23), (24).

Linear 3-D task space of the lower-arm support (Sec. 4.1), base frame::

    x_d_la   = x''_d_la + x_hat_h_la                                   (21)
    xdd_d_la = xdd'_d_la + xdd_hat_h_la                                (23)
    e_la = x_d_la - x_la,   de_la = dx_d_la - J_v_la dq
    xdd_r_la = xdd_d_la - M_vd^-1 (R_la f^e_h_la - B_vd de_la - K_vd e_la)   (4), (24)

With ideal tracking (xdd_la = xdd_r_la) the error obeys
M_vd e'' + B_vd e' + K_vd e = f_h_la (Appendix B, B.9).  M_vd, B_vd, K_vd are
diagonal, given as (3,) vectors.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["desired_position", "reference_task_acceleration"]

Vec = NDArray[np.float64]


def desired_position(x_ext_la: Vec, x_hat_h_la: Vec) -> Vec:
    """Eq. (21): x_d_la = x''_d_la + x_hat_h_la, (3,) m."""
    return np.asarray(x_ext_la + x_hat_h_la, dtype=np.float64)


def reference_task_acceleration(xdd_d_la: Vec, f_h_la: Vec, e_la: Vec, de_la: Vec,
                                m_vd: Vec, b_vd: Vec, k_vd: Vec) -> Vec:
    """Eqs. (4)/(24): (3,) m/s^2, xdd_d - M_vd^-1 (f_h - B_vd de - K_vd e)."""
    return np.asarray(xdd_d_la - (f_h_la - b_vd * de_la - k_vd * e_la) / m_vd,
                      dtype=np.float64)
