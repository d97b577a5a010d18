"""The planner's tick as one compiled call (numba), with `Planner(kernel=False)` as its
reference: eqs. (6), (8), (21)-(24) and the clamped integration of `planner`.

`planner_tick` runs in place what `Planner.step` does after its input conversion; the
gain blend and the first reset stay in `Planner`.  It allocates nothing except the SVD's
arrays in the damped band (exo4_control/test/test_ctl_planner_kernel.py).
"""

from __future__ import annotations

import math

from exo4_description.chain import chain_kinematics, chain_views
from exo4_description.compiled import njit

from .human_estimate import support_deflection_axis
from .nullspace import det3, resolve_into

__all__ = ["OUT_LAYOUT", "OUT_SIZE", "CONST_SIZE", "STATE_SIZE", "HELD_BEFORE",
           "HELD_AFTER", "is_rotation", "planner_tick"]

# The packed output of one tick: PlannerOutput's vector fields, in this order.
_OUT_SHAPES = (("q_r", 4), ("dq_r", 4), ("ddq_r", 4), ("ddq_task", 4), ("ddq_null", 4),
               ("x_hat_h_la", 3), ("dx_hat_h_la", 3), ("ddx_hat_h_la", 3), ("x_la", 3),
               ("x_d_la", 3), ("e_la", 3), ("de_la", 3), ("xdd_r_la", 3), ("f_h_la", 3),
               ("tau_xi", 4))
OUT_LAYOUT: dict[str, slice] = {}
_k = 0
for _name, _n in _OUT_SHAPES:
    OUT_LAYOUT[_name] = slice(_k, _k + _n)
    _k += _n
OUT_SIZE = _k
(_Q_R, _DQ_R, _DDQ_R, _TASK, _NULL, _X_HAT, _V, _A, _X_LA, _X_D, _E, _DE, _XDD_R, _F_H,
 _TAU) = (OUT_LAYOUT[name].start for name, _n in _OUT_SHAPES)
# const: q_min (4), q_max (4), dq_max (4), t_s, restart decay, filter coefficients (7);
# state: q_r (4), dq_r (4), filter position p (3) and velocity v (3).
CONST_SIZE = 21
STATE_SIZE = 14
HELD_BEFORE = 1     # held before any state changed
HELD_AFTER = 2      # held after the filter stepped (ddq_r not finite)


@njit
def is_rotation(R, tol=1e-6):
    """True for a finite R (3, 3) with unit columns and det R = 1 (then orthonormal)."""
    s = 0.0
    for r in range(3):
        for c in range(3):
            s += R[r, c]
    if not math.isfinite(s):
        return False
    det = det3(R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2], R[2, 0], R[2, 1],
                R[2, 2])
    if abs(det - 1.0) >= tol:
        return False
    for c in range(3):
        if abs(R[0, c] * R[0, c] + R[1, c] * R[1, c] + R[2, c] * R[2, c] - 1.0) >= tol:
            return False
    return True


@njit
def planner_tick(q, dq, f_ua, f_la, ext, chain_const, frame_joint, chain_work, gains, gidx,
                 const, state, out, clamped, needs_init, acc_w, check_only, limited):
    """One planner tick in place (docs/design/planner_kernel.md): (code, sigma_min, acc_w).

    code 0: out (OUT_LAYOUT) and clamped (4,) hold the tick and state is advanced;
    HELD_BEFORE / HELD_AFTER: the planner holds.  ext (9,): x''_d, dx''_d, xdd'_d.
    gidx: the starts of m_vd, b_vd, k_vd, k_hat_s_la, k_f, f_hd_ua, m_xi, b_xi,
    jacobian_damping, travel_la and k_stop_la in gains.  check_only: stop after the
    input and rotation checks.  limited (4,): +1 / -1 where the joint's command was
    limited upwards / downwards at the last applied tick, 0 where free (the realizable
    reference of `planner`).
    """
    s = 0.0
    for r in range(4):
        s += q[r] * q[r] + dq[r] * dq[r]
    for r in range(3):
        s += f_ua[r] * f_ua[r] + f_la[r] * f_la[r]
    for r in range(9):
        s += ext[r] * ext[r]
    if not math.isfinite(s):
        return HELD_BEFORE, 0.0, acc_w
    jR, jp, fR, fp, oR, o, w, vo, x, R, J, Je, dJdq = chain_views(
        chain_const, chain_work, q.shape[0], frame_joint.shape[0])
    chain_kinematics(q, dq, jR, jp, frame_joint, fR, fp, oR, o, w, vo, x, R, J, Je, dJdq)
    # Row 0 is upper_arm_support, row 1 lower_arm_support (SupportChain.FRAMES).
    R_la, x_la, J_la = R[1], x[1], J[1]
    if not is_rotation(R_la):
        return HELD_BEFORE, 0.0, acc_w
    if check_only:
        return 0, 0.0, acc_w
    i_m, i_b, i_k, i_kh, i_kf, i_fhd, i_mxi, i_bxi, i_lam = (
        gidx[0], gidx[1], gidx[2], gidx[3], gidx[4], gidx[5], gidx[6], gidx[7], gidx[8])

    # Eq. (22) and the x_hat_h filter.
    f_h = out[_F_H:_F_H + 3]
    x_hat = out[_X_HAT:_X_HAT + 3]
    travel, k_stop = gains[gidx[9]], gains[gidx[10]]
    fe0 = support_deflection_axis(f_la[0], gains[i_kh], travel, k_stop)
    fe1 = support_deflection_axis(f_la[1], gains[i_kh + 1], travel, k_stop)
    fe2 = support_deflection_axis(f_la[2], gains[i_kh + 2], travel, k_stop)
    s = 0.0
    for r in range(3):
        f_h[r] = R_la[r, 0] * f_la[0] + R_la[r, 1] * f_la[1] + R_la[r, 2] * f_la[2]
        x_hat[r] = x_la[r] - (R_la[r, 0] * fe0 + R_la[r, 1] * fe1 + R_la[r, 2] * fe2)
        s += x_hat[r] * x_hat[r]
    if not math.isfinite(s):
        return HELD_BEFORE, 0.0, acc_w
    fp_, fv_ = state[8:11], state[11:14]
    f11, f12, f21, f22, g1, g2, wc = (const[14], const[15], const[16], const[17], const[18],
                                      const[19], const[20])
    w2, w_2 = wc * wc, 2.0 * wc
    v, a = out[_V:_V + 3], out[_A:_A + 3]
    x_d, e, de = out[_X_D:_X_D + 3], out[_E:_E + 3], out[_DE:_DE + 3]
    xdd_r = out[_XDD_R:_XDD_R + 3]
    for r in range(3):
        dx = J_la[r, 0] * dq[0] + J_la[r, 1] * dq[1] + J_la[r, 2] * dq[2] + J_la[r, 3] * dq[3]
        if needs_init:
            fp_[r] = x_hat[r]
            fv_[r] = dx
        p_r, v_r, u = fp_[r], fv_[r], x_hat[r]
        v[r] = v_r
        a[r] = w2 * (u - p_r) - w_2 * v_r
        fp_[r] = f11 * p_r + f12 * v_r + g1 * u
        fv_[r] = f21 * p_r + f22 * v_r + g2 * u
        # Eqs. (21), (23), (24).
        x_d[r] = ext[r] + p_r
        e[r] = x_d[r] - x_la[r]
        de[r] = ext[3 + r] + v_r - dx
        xdd_r[r] = (ext[6 + r] + a[r]) - (f_h[r] - gains[i_b + r] * de[r]
                                          - gains[i_k + r] * e[r]) / gains[i_m + r]

    # Eqs. (6), (8); xi and xdd_r - dJ dq are kept in ddq_r's and x_la's slots for now.
    tau = out[_TAU:_TAU + 4]
    xi = out[_DDQ_R:_DDQ_R + 4]
    h0 = gains[i_kf] * (gains[i_fhd] - f_ua[0])
    h1 = gains[i_kf + 1] * (gains[i_fhd + 1] - f_ua[1])
    h2 = gains[i_kf + 2] * (gains[i_fhd + 2] - f_ua[2])
    for c in range(4):
        tau[c] = Je[0, 0, c] * h0 + Je[0, 1, c] * h1 + Je[0, 2, c] * h2
        xi[c] = (tau[c] - gains[i_bxi + c] * dq[c]) / gains[i_mxi + c]
    xdd = out[_X_LA:_X_LA + 3]                  # x_la's slot, filled with x_la below
    for r in range(3):
        xdd[r] = xdd_r[r] - dJdq[1, r]
    task, null = out[_TASK:_TASK + 4], out[_NULL:_NULL + 4]
    sigma_min = resolve_into(J_la, xdd, xi, gains[i_lam], task, null)
    ddq_r = out[_DDQ_R:_DDQ_R + 4]
    s = 0.0
    for c in range(4):
        ddq_r[c] = task[c] + null[c]
        s += ddq_r[c] * ddq_r[c]
    for r in range(3):
        xdd[r] = x_la[r]
    if not math.isfinite(s):
        return HELD_AFTER, sigma_min, acc_w
    if acc_w < 1.0:
        for c in range(4):
            ddq_r[c] *= acc_w
        acc_w = 1.0 - (1.0 - acc_w) * const[13]
        if acc_w > 1.0 - 1e-9:
            acc_w = 1.0

    # Position form: semi-implicit Euler, clamped, the reference kept realizable.
    T = const[12]
    for c in range(4):
        vmax, lo, hi = const[8 + c], const[c], const[4 + c]
        wq = state[4 + c] + T * ddq_r[c]
        flag = abs(wq) > vmax
        wq = min(max(wq, -vmax), vmax)
        sc = limited[c]
        if sc != 0.0 and sc * (wq - dq[c]) > 0.0:
            wq, flag = dq[c], True          # realizable: no lead in the limited direction
        xq = state[c] + T * wq
        if xq < lo:
            xq, flag = lo, True
            wq = max(wq, 0.0)
        elif xq > hi:
            xq, flag = hi, True
            wq = min(wq, 0.0)
        state[c] = xq
        state[4 + c] = wq
        out[_Q_R + c] = xq
        out[_DQ_R + c] = wq
        clamped[c] = flag
    return 0, sigma_min, acc_w
