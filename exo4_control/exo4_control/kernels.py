"""Compiled kernels of the 1 kHz path (numba), with the numpy code as their reference.

`current_loop_tick` is one `CurrentLoop.step` after the restart tick, the same operations
in the same order as the numpy path, bit-identical to it
(exo4_control/test/test_ctl_kernels.py).  Without numba (`COMPILED` False) the cores run
the numpy path.  What the kernel covers: docs/design/control.kernels.md.
"""

from __future__ import annotations

import math

import numpy as np
from exo4_description.compiled import COMPILED, njit

__all__ = ["COMPILED", "MODE_IDS", "current_loop_tick", "warm_up"]

MODE_IDS = {"dob_dltc": 0, "sltc": 1, "none": 2}


@njit
def _advance(b1, a1, z, x, y):
    """DF2T state update of every channel (exo4_control.filterbank._advance)."""
    n, m = z.shape
    for j in range(n):
        xj = x[j]
        yj = y[j]
        for i in range(m - 1):
            z[j, i] = (b1[j, i] * xj - a1[j, i] * yj) + z[j, i + 1]
        z[j, m - 1] = b1[j, m - 1] * xj - a1[j, m - 1] * yj


@njit
def current_loop_tick(raw, good, fin, valid, S, x, y, hold_m, hold_mask, hold_w,
                      bump_decay, b0, b1, a1, z, qb1, qa1, qz, d_hat, i_cmd, i_out,
                      tau_app, bump, sat, hk, inv_hk, v_max, mode, transfer_pending,
                      sb0, sb1, sa1, sz, tau_Lf, restart_decay, soft_fade_dob):
    """One current-loop tick in place: (new hold_w, non-finite out)."""
    rows, n = raw.shape
    for r in range(rows):
        for j in range(n):
            v = raw[r, j]
            f = math.isfinite(v)
            fin[r, j] = f
            if f:
                good[r, j] = v
    for j in range(n):
        ok = True
        for r in range(rows):
            ok = ok and fin[r, j]
        valid[j] = ok
    np.dot(S, good.ravel(), x)          # the BLAS gemv numpy's matmul uses
    w = hold_w
    if w > 0.0:
        for j in range(n):
            if hold_mask[j]:
                x[j] = x[j] + (hold_m[j] - x[j]) * w
        hold_w = 0.0 if w < 1e-9 else w * restart_decay
    for j in range(x.shape[0]):
        y[j] = b0[j] * x[j] + z[j, 0]
    _advance(b1, a1, z, x, y)
    for j in range(n):                                   # the SLTC's q_Dc on tau_Lm
        tau_Lf[j] = sb0[j] * x[j] + sz[j, 0]
    _advance(sb1, sa1, sz, x[:n], tau_Lf)
    if w > 0.0 and restart_decay > 0.0:
        for j in range(n):
            y[n + j] *= 1.0 - w
    bad = False
    for j in range(n):
        i_dltc = y[j]
        tau_r = y[n + j]
        d = y[2 * n + j] - qz[j, 0]                      # eq. (15)
        if w > 0.0 and restart_decay > 0.0 and soft_fade_dob:
            d *= 1.0 - w                                 # a soft start fades d_hat in
        d_hat[j] = d
        if mode == 0:
            i = (tau_r - d) * hk[j] + i_dltc
        elif mode == 1:
            i = (tau_r + tau_Lf[j]) * hk[j]
        else:
            i = tau_r * hk[j]
        i_cmd[j] = i
        if transfer_pending:
            bump[j] = i_out[j] - i
        if bump_decay > 0.0:
            i += bump[j]
            i_cmd[j] = i
            bump[j] *= bump_decay
        else:
            bump[j] = 0.0
        vmax = v_max[j]
        o = i if (i != i or i < vmax) else vmax           # np.minimum (NaN propagates)
        o = o if (o != o or o > -vmax) else -vmax          # np.maximum
        sat[j] = o != i
        if not math.isfinite(o):
            o = 0.0
            sat[j] = False
            valid[j] = False
            bad = True
        i_out[j] = o
        tau_app[j] = (o - i_dltc) * inv_hk[j]
    for j in range(n):
        y0 = qz[j, 0]
        m = qz.shape[1]
        for i in range(m - 1):
            qz[j, i] = (qb1[j, i] * tau_app[j] - qa1[j, i] * y0) + qz[j, i + 1]
        qz[j, m - 1] = qb1[j, m - 1] * tau_app[j] - qa1[j, m - 1] * y0
    return hold_w, bad


_warm = False


def warm_up() -> None:
    """Compile (or load from the cache) every kernel once, before the loop starts: the
    argument types are those `CurrentLoop.step` passes, so no tick compiles again."""
    global _warm
    if _warm or not COMPILED:
        return
    _warm = True
    n, m = 1, 1
    f = np.zeros((4, n))
    b = np.zeros((3 * n, m))
    q = np.zeros((n, m))
    v = np.zeros(n)
    current_loop_tick(f, f.copy(), np.ones((4, n), dtype=np.bool_), np.ones(n, dtype=np.bool_),
                      np.zeros((3 * n, 4 * n)), np.zeros(3 * n), np.zeros(3 * n), v.copy(),
                      np.zeros(n, dtype=np.bool_), 0.0, 0.0, np.zeros(3 * n), b, b.copy(),
                      b.copy(), q, q.copy(), q.copy(), v.copy(), v.copy(), v.copy(), v.copy(),
                      v.copy(), np.zeros(n, dtype=np.bool_), v + 1, v + 1, v + 1, 0, False,
                      v.copy(), q.copy(), q.copy(), q.copy(), v.copy(), 0.0, False)
