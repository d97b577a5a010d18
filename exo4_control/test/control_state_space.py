"""Test helper: one joint's discretised current loop (Fig. 5, no saturation) in state space.

The plant is control_testplant's drive (Fig. 6), discretised exactly for the held i_r
(ZOH); the controller is the discrete filters the CurrentLoop runs
(`discrete_filters`).  test_ctl_stability checks its poles, test_ctl_dob its rejection.
"""

from __future__ import annotations

import warnings

import numpy as np
from control_testplant import continuous_model
from exo4_control.current_loop import CurrentLoop
from exo4_control.transfer_function import TransferFunction
from scipy import signal
from testkit.rig import RIG

__all__ = ["closed_loop", "discrete_plant", "spectral_radius", "state_space"]

T_S = RIG.t_s


def state_space(tf: TransferFunction) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of a discrete transfer function (scipy tf2ss of its z^-1 coefficients)."""
    b, a = tf.z_inverse_coefficients()
    with warnings.catch_warnings():
        # b0 = 0 of the strictly proper Q_o(z) trips scipy's conditioning warning; the
        # realisation is checked against the running code below.
        warnings.simplefilter("ignore", signal.BadCoefficients)
        A, B, C, D = signal.tf2ss(b, a)
    return A, B, C, D


def discrete_plant(joint: int, inertia_error: float,
           link_inertia: float = 0.0) -> tuple[np.ndarray, ...]:
    """(Ad, Bd_i, Bd_L, C_L): the discrete plant and the sensed torque tau_L = C_L x of the
    link on the shaft (J_L times the output acceleration, at the sampling instant)."""
    A, B_i, B_L = continuous_model(RIG.drives[joint], inertia_error=inertia_error,
                                   link_inertia=link_inertia)
    B = np.column_stack([B_i, B_L])
    Ad, Bd, _, _, _ = signal.cont2discrete((A, B, np.eye(5), np.zeros((5, 2))), T_S)
    C_L = (link_inertia / RIG.drives[joint].eta) * A[3:4, :]
    return Ad, Bd[:, :1], Bd[:, 1:], C_L


def closed_loop(loop: CurrentLoop, joint: int, *, inertia_error: float = 0.0,
                mode: str | None = None,
                link_inertia: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A_cl, B_d, C_theta) of one joint: x+ = A_cl x + B_d tau_L(unmeasured), theta = C x.

    With a link on the shaft the compensator's input is the sensed tau_L = C_L x."""
    mode = loop.mode if mode is None else mode
    Ap, Bp, BL, C_L = discrete_plant(joint, inertia_error, link_inertia)
    C_th = np.zeros((1, 5))
    C_th[0, 4] = 1.0
    C_w = np.zeros((1, 5))
    C_w[0, 3] = 1.0
    f = loop.discrete_filters(joint)
    Ac, Bc, Cc, Dc = state_space(f["c"])
    Ag, Bg, Cg, Dg = state_space(f["g_o"])
    Az, Bz, Cz, Dz = state_space(f["q_o"])
    assert np.all(Dz == 0)
    hk = loop.models[joint].sltc_gain
    eta = loop.models[joint].eta
    if mode == "dob_dltc":
        An, Bn, Cn, Dn = state_space(f["N_Dc_f"])
    elif mode == "sltc":   # the static h_c/k_t on the q_Dc-filtered torque
        An, Bn, Cn, Dn = state_space(f["q_Dc"])
        Cn, Dn = hk * Cn, hk * Dn
    else:   # none: nothing
        An, Bn, Cn, Dn = (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)),
                          np.array([[0.0]]))
    n_p, n_c, n_g, n_z, n_n = 5, Ac.shape[0], Ag.shape[0], Az.shape[0], An.shape[0]
    n = n_p + n_c + n_g + n_z + n_n
    sp, sc = slice(0, n_p), slice(n_p, n_p + n_c)
    sg, sz = slice(n_p + n_c, n_p + n_c + n_g), slice(n_p + n_c + n_g, n - n_n)
    sn = slice(n - n_n, n)
    # tau_e = tau_r - (g - qz) as a row over the closed-loop state (q_r = 0: e_m = -theta).
    K = np.zeros((1, n))
    K[:, sp] = -Dc @ C_th
    K[:, sc] = Cc
    if mode == "dob_dltc":
        K[:, sp] -= Dg @ C_w
        K[:, sg] = -Cg
        K[:, sz] = Cz
    # The compensator's current i_L = N(z) tau_L/eta, fed by the sensed link torque.
    L = np.zeros((1, n))
    L[:, sp] = Dn @ C_L / eta
    L[:, sn] = Cn
    A = np.zeros((n, n))
    A[sp, :] = Bp @ (hk * K + L)
    A[sp, sp] += Ap
    A[sn, sp] = Bn @ C_L / eta
    A[sn, sn] = An
    A[sc, sp] = -Bc @ C_th
    A[sc, sc] = Ac
    A[sg, sp] = Bg @ C_w
    A[sg, sg] = Ag
    A[sz, :] = Bz @ K
    A[sz, sz] += Az
    B_d = np.zeros((n, 1))
    B_d[sp] = BL
    C = np.zeros((1, n))
    C[:, sp] = C_th
    return A, B_d, C


def spectral_radius(loop: CurrentLoop, joint: int, **kw: object) -> float:
    """The largest |pole| of closed_loop(loop, joint, **kw)."""
    A, _, _ = closed_loop(loop, joint, **kw)  # type: ignore[arg-type]
    return float(np.max(np.abs(np.linalg.eigvals(A))))
