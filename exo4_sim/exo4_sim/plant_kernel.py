"""Compiled kernel of the plant's control period (numba), the numpy/pinocchio path its reference.

`plant_period` runs one `Plant.step`'s sub-steps in place, in the reference path's
order, with the forward dynamics from the composite mass matrix and RNEA bias::

    (M + diag(armature)) ddq = tau - (C dq + g)      (Cholesky; eq. 2)

It agrees with pinocchio's ABA to rounding (exo4_sim/test/test_plant_kernel.py).
"""

from __future__ import annotations

import math

import numpy as np
from exo4_description.chain import chain_kinematics, chain_views
from exo4_description.compiled import COMPILED, njit

__all__ = ["COMPILED", "plant_period", "sensor_signals", "forward_dynamics", "DRIVE_ROWS",
           "SCALARS", "LINK_COLS", "SUPPORT_COLS", "STATE_ROWS", "OUT_SIZE", "SIGNAL_ROWS"]


@njit
def _cross(a0, a1, a2, b0, b1, b2, out):
    out[0] = a1 * b2 - a2 * b1
    out[1] = a2 * b0 - a0 * b2
    out[2] = a0 * b1 - a1 * b0


@njit
def forward_dynamics(oR, o, dq, tau, armature, mass, com, inertia, gravity, ddq):
    """ddq (4,) into `ddq` from (M + diag(armature)) ddq = tau - C dq - g, with the link
    frames oR (n, 3, 3), origins o (n, 3) in base at q (chain_kinematics' scratch)."""
    n = dq.shape[0]
    c = np.empty((n, 3))          # centres of mass in base
    Iw = np.empty((n, 3, 3))      # inertia about the com, base axes
    for i in range(n):
        for r in range(3):
            c[i, r] = o[i, r] + (oR[i, r, 0] * com[i, 0] + oR[i, r, 1] * com[i, 1]
                                 + oR[i, r, 2] * com[i, 2])
        for r in range(3):
            for s in range(3):
                acc = 0.0
                for a in range(3):
                    for b in range(3):
                        acc += oR[i, r, a] * inertia[i, a, b] * oR[i, s, b]
                Iw[i, r, s] = acc
    # Mass matrix: J_ck column j = z_j x (c_k - o_j), J_wk column j = z_j, j <= k.
    M = np.zeros((n, n))
    Jc = np.zeros((3, n))
    tmp = np.empty(3)
    for k in range(n):
        for j in range(n):
            for r in range(3):
                Jc[r, j] = 0.0
        for j in range(k + 1):
            _cross(oR[j, 0, 2], oR[j, 1, 2], oR[j, 2, 2], c[k, 0] - o[j, 0], c[k, 1] - o[j, 1],
                   c[k, 2] - o[j, 2], tmp)
            Jc[0, j], Jc[1, j], Jc[2, j] = tmp[0], tmp[1], tmp[2]
        for a in range(k + 1):
            for b in range(a, k + 1):
                lin = Jc[0, a] * Jc[0, b] + Jc[1, a] * Jc[1, b] + Jc[2, a] * Jc[2, b]
                rot = 0.0
                for r in range(3):
                    for s in range(3):
                        rot += oR[a, r, 2] * Iw[k, r, s] * oR[b, s, 2]
                M[a, b] += mass[k] * lin + rot
    for a in range(n):
        M[a, a] += armature[a]
        for b in range(a):
            M[a, b] = M[b, a]
    # Bias: Newton-Euler at ddq = 0 with the base accelerating at -gravity.
    w = np.zeros(3)
    al = np.zeros(3)
    ao = np.empty(3)
    for r in range(3):
        ao[r] = -gravity[r]
    F = np.empty((n, 3))
    N = np.empty((n, 3))
    t1 = np.empty(3)
    t2 = np.empty(3)
    for i in range(n):
        if i > 0:
            d0, d1, d2 = o[i, 0] - o[i - 1, 0], o[i, 1] - o[i - 1, 1], o[i, 2] - o[i - 1, 2]
            _cross(al[0], al[1], al[2], d0, d1, d2, t1)
            _cross(w[0], w[1], w[2], d0, d1, d2, tmp)
            _cross(w[0], w[1], w[2], tmp[0], tmp[1], tmp[2], t2)
            for r in range(3):
                ao[r] += t1[r] + t2[r]
        z0, z1, z2 = oR[i, 0, 2] * dq[i], oR[i, 1, 2] * dq[i], oR[i, 2, 2] * dq[i]
        _cross(w[0], w[1], w[2], z0, z1, z2, tmp)
        for r in range(3):
            al[r] += tmp[r]
        w[0] += z0
        w[1] += z1
        w[2] += z2
        d0, d1, d2 = c[i, 0] - o[i, 0], c[i, 1] - o[i, 1], c[i, 2] - o[i, 2]
        _cross(al[0], al[1], al[2], d0, d1, d2, t1)
        _cross(w[0], w[1], w[2], d0, d1, d2, tmp)
        _cross(w[0], w[1], w[2], tmp[0], tmp[1], tmp[2], t2)
        for r in range(3):
            F[i, r] = mass[i] * (ao[r] + t1[r] + t2[r])
        for r in range(3):
            t1[r] = Iw[i, r, 0] * w[0] + Iw[i, r, 1] * w[1] + Iw[i, r, 2] * w[2]
        _cross(w[0], w[1], w[2], t1[0], t1[1], t1[2], tmp)
        for r in range(3):
            N[i, r] = (Iw[i, r, 0] * al[0] + Iw[i, r, 1] * al[1] + Iw[i, r, 2] * al[2]
                       + tmp[r])
    f = np.zeros(3)
    nn = np.zeros(3)
    rhs = np.empty(n)
    for i in range(n - 1, -1, -1):
        # n_i = N_i + n_{i+1} + (c_i - o_i) x F_i + (o_{i+1} - o_i) x f_{i+1}
        if i < n - 1:
            _cross(o[i + 1, 0] - o[i, 0], o[i + 1, 1] - o[i, 1], o[i + 1, 2] - o[i, 2],
                   f[0], f[1], f[2], tmp)
            for r in range(3):
                nn[r] += tmp[r]
        _cross(c[i, 0] - o[i, 0], c[i, 1] - o[i, 1], c[i, 2] - o[i, 2], F[i, 0], F[i, 1],
               F[i, 2], tmp)
        for r in range(3):
            nn[r] += N[i, r] + tmp[r]
            f[r] += F[i, r]
        rhs[i] = tau[i] - (oR[i, 0, 2] * nn[0] + oR[i, 1, 2] * nn[1] + oR[i, 2, 2] * nn[2])
    # Cholesky solve (M + diag(armature) is symmetric positive definite).
    L = np.zeros((n, n))
    for a in range(n):
        for b in range(a + 1):
            s = M[a, b]
            for k in range(b):
                s -= L[a, k] * L[b, k]
            if a == b:
                L[a, a] = math.sqrt(s)
            else:
                L[a, b] = s / L[b, b]
    y = np.empty(n)
    for a in range(n):
        s = rhs[a]
        for k in range(a):
            s -= L[a, k] * y[k]
        y[a] = s / L[a, a]
    for a in range(n - 1, -1, -1):
        s = y[a]
        for k in range(a + 1, n):
            s -= L[k, a] * ddq[k]
        ddq[a] = s / L[a, a]


@njit
def _friction(dq, tau_m, f_v, loss, tau_c, has_tanh, inv_vs, tau_f, slope):
    for j in range(dq.shape[0]):
        if has_tanh:
            th = math.tanh(dq[j] * inv_vs)
            amp = loss[j] * abs(tau_m[j]) + tau_c[j]
            tau_f[j] = f_v[j] * dq[j] + amp * th
            slope[j] = f_v[j] + amp * inv_vs * (1.0 - th * th)
        else:
            tau_f[j] = f_v[j] * dq[j]
            slope[j] = f_v[j]


@njit
def _advance(i_a, v_c, sat, i_r, omega, enabled, G, v_lim, h_c, r_a, k_r, V_dc, k_b,
             decay, mean_decay, i_mean):
    """DriveBank.advance in place (i_a, v_c, sat updated; mean current into i_mean)."""
    n = i_a.shape[0]
    if not enabled:
        for j in range(n):
            i_a[j] = 0.0
            v_c[j] = 0.0
            sat[j] = 0.0
            i_mean[j] = 0.0
        return
    held_before = False
    for j in range(n):
        if sat[j] != 0.0:
            held_before = True
    if held_before:
        for j in range(n):
            if sat[j] != 0.0 and sat[j] * (i_r[j] - h_c[j] * i_a[j]) <= 0.0:
                sat[j] = 0.0
    x = np.empty(4 * n)
    for j in range(n):
        x[j] = i_a[j]
        x[n + j] = v_c[j]
        x[2 * n + j] = omega[j]
        x[3 * n + j] = i_r[j]
    out = np.zeros(3 * n)
    for r in range(3 * n):
        acc = 0.0
        for col in range(4 * n):
            acc += G[r, col] * x[col]
        out[r] = acc
    over_any = False
    for j in range(n):
        if abs(out[n + j]) > v_lim[j]:
            over_any = True
    if over_any:
        for j in range(n):
            v = out[n + j]
            if abs(v) > v_lim[j] and sat[j] == 0.0:
                sat[j] = 1.0 if v > 0 else (-1.0 if v < 0 else 0.0)
        held_before = True
    any_held = False
    for j in range(n):
        if sat[j] != 0.0:
            any_held = True
    for j in range(n):
        i_new = out[j]
        v_new = out[n + j]
        m = out[2 * n + j]
        if held_before and any_held and sat[j] != 0.0:
            v_a = sat[j] * min(k_r[j] * v_lim[j], V_dc[j])
            i_inf = (v_a - k_b[j] * omega[j]) / r_a[j]
            i_new = i_inf + (i_a[j] - i_inf) * decay[j]
            m = i_inf + (i_a[j] - i_inf) * mean_decay[j]
            v_new = sat[j] * v_lim[j]
        i_a[j] = i_new
        v_c[j] = v_new
        i_mean[j] = m


@njit
def _evaluate(q, dq, const, frame_joint, work, attach, x_h, k_s, travel, k_stop, iso,
              use_stops, q_min, q_max, k_jstop, b_jstop, delta, f_e, f, tau_h, load):
    """Kinematics at q, both supports' loads (plant._support) and the end stops."""
    n = q.shape[0]
    jR, jp, fR, fp, oR, o, w, vo, x, R, J, Je, dJdq = chain_views(const, work, n,
                                                                  frame_joint.shape[0])
    chain_kinematics(q, dq, jR, jp, frame_joint, fR, fp, oR, o, w, vo, x, R, J, Je, dJdq)
    for j in range(n):
        tau_h[j] = 0.0
    tmp = np.empty(3)
    for s in range(2):
        if not attach[s]:
            for r in range(3):
                delta[s, r] = np.nan
                f_e[s, r] = 0.0
                f[s, r] = 0.0
            continue
        for r in range(3):       # delta = R^T (x - x_h)
            delta[s, r] = ((x[s, 0] - x_h[s, 0]) * R[s, 0, r] + (x[s, 1] - x_h[s, 1]) * R[s, 1, r]
                           + (x[s, 2] - x_h[s, 2]) * R[s, 2, r])
        inside = True
        for r in range(3):
            if not (-travel[s] <= delta[s, r] <= travel[s]):
                inside = False
        for r in range(3):
            fe = k_s[s, r] * delta[s, r]
            if not inside:
                over = abs(delta[s, r]) - travel[s]
                sign = 1.0 if delta[s, r] > 0 else (-1.0 if delta[s, r] < 0 else 0.0)
                fe = fe + k_stop[s] * max(over, 0.0) * sign
            f_e[s, r] = fe
        parallel = inside and iso[s]
        for r in range(3):
            f[s, r] = R[s, r, 0] * f_e[s, 0] + R[s, r, 1] * f_e[s, 1] + R[s, r, 2] * f_e[s, 2]
        jnt = frame_joint[s]
        if not parallel:
            _cross(x_h[s, 0] - x[s, 0], x_h[s, 1] - x[s, 1], x_h[s, 2] - x[s, 2],
                   f[s, 0], f[s, 1], f[s, 2], tmp)
        for c in range(n):
            t = f[s, 0] * J[s, 0, c] + f[s, 1] * J[s, 1, c] + f[s, 2] * J[s, 2, c]
            if not parallel and c <= jnt:      # J_w column c = z_c for c <= the frame's joint
                t += tmp[0] * oR[c, 0, 2] + tmp[1] * oR[c, 1, 2] + tmp[2] * oR[c, 2, 2]
            tau_h[c] += t
    for j in range(n):
        load[j] = tau_h[j]
    if use_stops:
        for j in range(n):
            pen = 0.0
            if q[j] < q_min[j]:
                pen = q[j] - q_min[j]
            elif q[j] > q_max[j]:
                pen = q[j] - q_max[j]
            if pen != 0.0:
                t = k_jstop * pen + b_jstop * dq[j]
                load[j] += max(t, 0.0) if pen > 0 else min(t, 0.0)


# Packed layouts (Plant._kernel_constants builds them; the names are the reference's).
DRIVE_ROWS = ("v_lim", "h_c", "r_a", "k_r", "V_dc", "k_b", "decay", "mean_decay", "eta",
              "k_t", "f_v", "loss", "tau_c", "J_refl")          # dp: (14, 4)
SCALARS = ("h", "has_tanh", "inv_vs", "use_stops", "k_jstop", "b_jstop", "g_x", "g_y",
           "g_z")                                                # sc: (9,)
LINK_COLS = 13          # link: (4, 13) = mass, com (3), inertia about the com (9)
SUPPORT_COLS = 7        # sp: (2, 7) = attached, k_s (3), travel, k_stop, isotropic
STATE_ROWS = 6          # st: (6, 4) = q, dq, i_a, v_c, sat, load (out)
OUT_SIZE = 36           # out: delta (2, 3), f_e (2, 3), f (2, 3), tau_h, ddq, tau_L (4), x (2, 3)
SIGNAL_ROWS = ("q_0", "counts_per_rad", "torque_gain", "torque_offset")   # sg: (4, 4)


@njit
def plant_period(substeps, enabled, cmd, st, x_h, dp, G, sc, link, const, frame_joint,
                 work, sp, qlim, out):
    """One control period in place (docs/design/plant_kernel.md); the layouts are the constants
    above.  st (in/out): the state (its load row is computed here, out: the loads at
    the end); x_h (substeps + 1, 2, 3): the contacts at the period's start and at the end
    of each sub-step; out: the end sample."""
    n = st.shape[1]
    q, dq, i_a, v_c, sat, load = st[0], st[1], st[2], st[3], st[4], st[5]
    v_lim, h_c, r_a, k_r, V_dc, k_b = dp[0], dp[1], dp[2], dp[3], dp[4], dp[5]
    decay, mean_decay, eta, k_t, f_v, loss = dp[6], dp[7], dp[8], dp[9], dp[10], dp[11]
    tau_c, J_refl = dp[12], dp[13]
    h = sc[0]
    has_tanh = sc[1] != 0.0
    inv_vs = sc[2]
    use_stops = sc[3] != 0.0
    k_jstop, b_jstop = sc[4], sc[5]
    gravity = sc[6:9]
    mass = link[:, 0]
    com = link[:, 1:4]
    inertia = link[:, 4:13].copy().reshape((n, 3, 3))
    attach = sp[:, 0] != 0.0
    k_s = sp[:, 1:4]
    travel = sp[:, 4]
    k_stop = sp[:, 5]
    iso = sp[:, 6] != 0.0
    delta = out[0:6].reshape((2, 3))
    f_e = out[6:12].reshape((2, 3))
    f = out[12:18].reshape((2, 3))
    tau_h = out[18:22]
    ddq_s = out[22:26]
    tau_L = out[26:30]
    i_mean = np.empty(n)
    omega = np.empty(n)
    tau_m = np.empty(n)
    tau_f = np.empty(n)
    slope = np.empty(n)
    arm = np.empty(n)
    tau = np.empty(n)
    ddq = np.empty(n)
    m_fr = frame_joint.shape[0]
    # The loads at the period's start, from the state alone (so that a restored state
    # replays exactly); this also leaves the link frames at q in `work`.
    _, _, _, _, oR, o, _, _, x, _, _, _, _ = chain_views(const, work, n, m_fr)
    _evaluate(q, dq, const, frame_joint, work, attach, x_h[0], k_s, travel, k_stop, iso,
              use_stops, qlim[0], qlim[1], k_jstop, b_jstop, delta, f_e, f, tau_h, load)
    for k in range(substeps):
        for j in range(n):
            omega[j] = eta[j] * dq[j]
        _advance(i_a, v_c, sat, cmd, omega, enabled, G, v_lim, h_c, r_a, k_r, V_dc, k_b,
                 decay, mean_decay, i_mean)
        for j in range(n):
            tau_m[j] = eta[j] * k_t[j] * i_mean[j]
        _friction(dq, tau_m, f_v, loss, tau_c, has_tanh, inv_vs, tau_f, slope)
        for j in range(n):
            tau[j] = tau_m[j] - tau_f[j] - load[j]
            arm[j] = J_refl[j] + h * slope[j]
        forward_dynamics(oR, o, dq, tau, arm, mass, com, inertia, gravity, ddq)
        for j in range(n):
            dq[j] = dq[j] + h * ddq[j]
            q[j] = q[j] + h * dq[j]
        _evaluate(q, dq, const, frame_joint, work, attach, x_h[k + 1], k_s, travel, k_stop,
                  iso, use_stops, qlim[0], qlim[1], k_jstop, b_jstop, delta, f_e, f, tau_h,
                  load)
    # The sample: ddq and tau_L with the instantaneous current (Plant._sample).
    for j in range(n):
        tau_m[j] = eta[j] * k_t[j] * i_a[j]
    _friction(dq, tau_m, f_v, loss, tau_c, has_tanh, inv_vs, tau_f, slope)
    for j in range(n):
        tau[j] = tau_m[j] - tau_f[j] - load[j]
    forward_dynamics(oR, o, dq, tau, J_refl, mass, com, inertia, gravity, ddq_s)
    for j in range(n):
        tau_L[j] = tau_m[j] - tau_f[j] - J_refl[j] * ddq_s[j]
    for r in range(3):
        out[30 + r] = x[0, r]
        out[33 + r] = x[1, r]


@njit
def sensor_signals(q, tau_L, f_e, noise, has_noise, sg, force_gain, force_offset, limit,
                   counts, torque_v, support_v):
    """SensorModel's encoding of one sample into counts (4,), torque_v (4,), support_v (6,):
    the same operations in the same order; noise (10,) is added only when has_noise."""
    q_0, cpr, tg, to = sg[0], sg[1], sg[2], sg[3]
    for j in range(4):
        counts[j] = math.floor((q[j] - q_0[j]) * cpr[j])
        v = tau_L[j] / tg[j] + to[j]
        if has_noise:
            v = v + noise[j]
        torque_v[j] = _clip(v, limit)
    for j in range(6):
        v = f_e[j] / force_gain[j] + force_offset[j]
        if has_noise:
            v = v + noise[4 + j]
        support_v[j] = _clip(v, limit)


@njit
def _clip(v, limit):
    """np.minimum(np.maximum(v, -limit), limit) for one value (NaN stays NaN)."""
    if v < -limit:
        return -limit
    if v > limit:
        return limit
    return v
