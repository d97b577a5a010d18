"""Compiled kernels of drive_io's per-sample checks (numba), numpy code as reference.

`channel_update`, `sample_all_clear`, `encoder_update`, `count_check`,
`torque_from_volts`, `force_update`, `first_non_finite` and `command_limits` each do what the named
numpy path does, with the state updated in place (exo4_drivers/test/test_kernels.py).
What each covers: docs/design/drivers.kernels.md.
"""

from __future__ import annotations

import math

import numpy as np
from exo4_description.compiled import COMPILED, njit

__all__ = ["COMPILED", "OK", "NON_FINITE", "RAILED", "FROZEN", "channel_update",
           "NOT_INTEGER", "sample_all_clear", "encoder_update", "count_check",
           "torque_from_volts", "force_update", "first_non_finite", "command_limits", "warm_up"]

OK, NON_FINITE, RAILED, FROZEN, NOT_INTEGER = 0, 1, 2, 3, 4


@njit
def channel_update(v, last, same, armed, changed_k, k, analog_range, frozen_samples):
    """(new k, code, channel) of one reading, as ChannelMonitor.update."""
    n = v.shape[0]
    for j in range(n):
        if not math.isfinite(v[j]):
            return k, NON_FINITE, j
    k += 1
    if k > 0:
        for j in range(n):
            if v[j] != last[j]:
                same[j] = 0
                armed[j] = True
                changed_k[j] = k
            else:
                same[j] += 1
    for j in range(n):
        last[j] = v[j]
    for j in range(n):
        if abs(v[j]) >= analog_range:
            return k, RAILED, j
    N = frozen_samples
    if N > 0 and k >= N:
        recent = 0
        for j in range(n):
            if k - changed_k[j] < N:
                recent += 1
        for j in range(n):
            mine = 1 if k - changed_k[j] < N else 0
            if armed[j] and same[j] >= N and recent - mine > 0:
                return k, FROZEN, j
    return k, OK, -1


@njit
def sample_all_clear(q, dq, tau_L, lo, hi, dq_trip, tau_trip):
    """True when every sample check passes (docs/design/drivers.kernels.md)."""
    for j in range(q.shape[0]):
        if not (math.isfinite(q[j]) and math.isfinite(dq[j]) and math.isfinite(tau_L[j])):
            return False
        if q[j] < lo[j] or q[j] > hi[j]:
            return False
        if abs(dq[j]) > dq_trip[j] or abs(tau_L[j]) > tau_trip[j]:
            return False
    return True


@njit
def encoder_update(counts, counts_per_rad, q_0, q_prev, y, first, dt, alpha, q, dq):
    """True after writing q, dq and the state q_prev, y; False if a count is not finite.

    first: no previous sample (dq = 0, the filter restarts); else the filter's step
    y += alpha ((q - q_prev) / dt - y), in the numpy path's operation order.
    """
    n = counts.shape[0]
    for j in range(n):
        if not math.isfinite(counts[j]):
            return False
    for j in range(n):
        qj = counts[j] / counts_per_rad[j] + q_0[j]
        if first:
            y[j] = 0.0
        else:
            y[j] += alpha * ((qj - q_prev[j]) / dt - y[j])
        q_prev[j] = qj
        q[j] = qj
        dq[j] = y[j]
    return True


@njit
def count_check(counts, integers):
    """(code, joint): NON_FINITE at the first non-finite count, else (integers) NOT_INTEGER
    at the first non-integer one, else (OK, -1)."""
    n = counts.shape[0]
    for j in range(n):
        if not math.isfinite(counts[j]):
            return NON_FINITE, j
    if integers:
        for j in range(n):
            if counts[j] != np.floor(counts[j]):
                return NOT_INTEGER, j
    return OK, -1


@njit
def torque_from_volts(v, gain, offset, out):
    """True after out = gain (v - offset); False (out untouched) if v is not finite."""
    n = v.shape[0]
    for j in range(n):
        if not math.isfinite(v[j]):
            return False
    for j in range(n):
        out[j] = gain[j] * (v[j] - offset[j])
    return True


@njit
def force_update(v, gain, offset, window, row, y, primed, alpha, f_raw, out):
    """|f| after f_raw = gain (v - offset), window[row] = v and the low-pass
    y += alpha (f_raw - y) (y = f_raw when not primed), out = y; -1.0 (nothing
    changed) if v is not finite."""
    for a in range(3):
        if not math.isfinite(v[a]):
            return -1.0
    for a in range(3):
        window[row, a] = v[a]
        f_raw[a] = gain[a] * (v[a] - offset[a])
        y[a] = y[a] + alpha * (f_raw[a] - y[a]) if primed else f_raw[a]
        out[a] = y[a]
    return math.sqrt(f_raw[0] * f_raw[0] + f_raw[1] * f_raw[1] + f_raw[2] * f_raw[2])


@njit
def first_non_finite(v):
    """Index of the first non-finite element of v, or -1."""
    for j in range(v.shape[0]):
        if not math.isfinite(v[j]):
            return j
    return -1


@njit
def command_limits(i_r, v_c_max, q, q_min, q_max, width, out, sat_total, sat_window,
                   wall_total, wall_window):
    """out = soft_wall_limit(saturate(i_r)) (soft walls only for width > 0); the
    counters of the clipped and of the walled joints += 1."""
    for j in range(i_r.shape[0]):
        x = i_r[j]
        v = v_c_max[j]
        s = min(max(x, -v), v)
        if abs(x) > v:
            sat_total[j] += 1
            sat_window[j] += 1
        if width > 0:
            if s > 0:
                o = s * min(max((q_max[j] - q[j]) / width, 0.0), 1.0)
            else:
                o = s * min(max((q[j] - q_min[j]) / width, 0.0), 1.0)
            if o != s:
                wall_total[j] += 1
                wall_window[j] += 1
            s = o
        out[j] = s


_warm = False


def warm_up() -> None:
    """Compile (or load from the cache) the kernels before the loop starts, with the
    argument types of the loop: the parameters' arrays are read-only (frozen_array), a
    distinct numba type that would otherwise compile in the first tick."""
    global _warm
    if _warm or not COMPILED:
        return
    _warm = True
    v = np.zeros(2)
    r = np.ones(2)            # a parameter array
    r.setflags(write=False)
    channel_update(v, v.copy(), np.zeros(2, dtype=np.int64), np.zeros(2, dtype=np.bool_),
                   np.zeros(2, dtype=np.int64), -1, 10.0, 20)
    sample_all_clear(v, v, v, v - 1, v + 1, r, r)
    encoder_update(v, r, r, v.copy(), v.copy(), True, 1.0, 1.0, v.copy(), v.copy())
    count_check(v, True)
    torque_from_volts(v, r, r, v.copy())
    w, r3 = np.zeros(3), np.ones(3)
    r3.setflags(write=False)
    force_update(w, r3, r3, np.zeros((2, 3)), 0, w.copy(), True, 1.0, w.copy(), w.copy())
    n = np.zeros(2, dtype=np.int64)
    for i_r in (v, r):        # the law's i_r may be a frozen output
        first_non_finite(i_r)
        command_limits(i_r, r, v, r, r, 0.1, v.copy(), n, n.copy(), n.copy(), n.copy())
