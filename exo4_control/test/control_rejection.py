"""Test helper: test 5's simulation, load-torque rejection on control_testplant.TruePlant.

test_ctl_rejection asserts on it, control_rejection_table.py prints its table; the set-up
(plant mismatch, disturbances, measures) is described in test_ctl_rejection.
"""

from __future__ import annotations

import functools

import numpy as np
from control_testplant import TruePlant
from exo4_control.current_loop import CurrentLoop
from exo4_control.params import CurrentLoopParams

from exo4_description.config import load_rig

__all__ = ["FREQS", "JOINTS", "channels", "db", "simulate"]

# load_rig, not testkit.rig: control_rejection_table.py runs this outside pytest.
RIG = load_rig()

T_S = RIG.t_s
AMP = 2.0                                   # Nm at the output shaft
FREQS = (0.1, 0.2, 0.4, 0.8, 1.6)           # Hz
JOINTS = (0, 1)                             # the 24 V and the 48 V drive
T_END = 20.0                                # s
T_STEP = 1.0                                # s
STEP_WINDOW = 10.0                          # s of RMS after the step
INERTIA_ERROR = 0.2


def channels() -> list[tuple[int, float]]:
    """(joint, frequency) per channel; frequency 0 is the step."""
    return [(j, f) for j in JOINTS for f in (0.0, *FREQS)]


def _tau(t: np.ndarray) -> np.ndarray:
    cols = [AMP * (t >= T_STEP) if f == 0.0 else AMP * np.sin(2 * np.pi * f * t)
            for _, f in channels()]
    return np.stack(cols, axis=1).astype(float)


@functools.lru_cache(maxsize=8)
def simulate(mode: str, ratio: float | None = None, *,
             nominal: bool = False) -> dict[tuple[int, float], float]:
    """Response measure per (joint, frequency) channel for one current-loop mode
    (on the mismatched plant, or on the nominal one with `nominal`)."""
    chans = channels()
    drives = [RIG.drives[j] for j, _ in chans]
    if nominal:
        plant = TruePlant(drives, t_s=T_S)
    else:
        plant = TruePlant(drives, t_s=T_S, efficiency=[d.gear_efficiency for d in drives],
                          inertia_error=INERTIA_ERROR)
    overrides: dict[str, object] = {"mode": mode}
    if ratio is not None:
        overrides["omega_oc_per_omega_n"] = ratio
    # The paper's design (rig.yaml paper_design): the drive alone, as this test models it.
    loop = CurrentLoop(drives, CurrentLoopParams.from_rig(RIG, design="paper", **overrides),
                       t_s=T_S)
    n = int(round(T_END / T_S))
    D = plant.disturbance_effect(_tau, n)
    t_k = np.arange(n) * T_S
    tau_meas = _tau(t_k)
    zero = np.zeros(len(chans))
    loop.reset(zero)
    q = np.zeros((n, len(chans)))
    i_max = 0.0
    for k in range(n):
        q[k] = plant.q
        i_r = loop.step(tau_meas[k], plant.dq, zero, q[k])
        i_max = max(i_max, float(np.max(np.abs(i_r))))
        plant.step(i_r, D[k])
    assert i_max < 10.0, "the test is meant to stay linear (no saturation)"
    out = {}
    for c, (j, f) in enumerate(chans):
        if f == 0.0:
            sel = (t_k >= T_STEP) & (t_k < T_STEP + STEP_WINDOW)
            out[(j, f)] = float(np.sqrt(np.mean(q[sel, c] ** 2)))
            out[(j, -1.0)] = float(abs(q[sel, c][-1]))      # value at the end of the window
        else:
            periods = int((T_END - 10.0) * f)  # whole periods after 10 s of settling
            sel = t_k >= T_END - periods / f
            lock = np.exp(-2j * np.pi * f * t_k[sel])
            out[(j, f)] = float(abs(2 * np.mean(q[sel, c] * lock)))
    return out


def db(a: float, b: float) -> float:
    """a re b in dB."""
    return 20 * np.log10(a / b)
