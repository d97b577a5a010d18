"""The compiled current-loop tick against the numpy reference: bit-identical, and the
compiled path does not grow the heap."""

from __future__ import annotations

import gc
import tracemalloc

import numpy as np
import pytest
from exo4_control.current_loop import CurrentLoop
from exo4_control.kernels import COMPILED
from exo4_control.params import CurrentLoopParams
from testkit.rig import RIG

from exo4_description import ExoModel

MODEL = ExoModel(RIG)
pytestmark = pytest.mark.skipif(not COMPILED, reason="numba not installed")


def _pair(**overrides: object) -> tuple[CurrentLoop, CurrentLoop]:
    p = CurrentLoopParams.from_rig(RIG, **overrides)
    return (CurrentLoop(RIG.drives, p, t_s=RIG.t_s, kernel=True),
            CurrentLoop(RIG.drives, p, t_s=RIG.t_s, kernel=False))


def _inputs(n: int, seed: int) -> list[tuple[np.ndarray, ...]]:
    """A slow motion with sensor noise about a pose inside the ranges, with a step in
    the reference; tau_L about the gravity torque."""
    rng = np.random.default_rng(seed)
    q0 = np.radians([60.0, 300.0, 40.0, 80.0])
    out = []
    for k in range(n):
        t = k * RIG.t_s
        phase = 2 * np.pi * 0.5 * t + np.arange(4)
        q = q0 + 0.1 * np.sin(phase) + 1e-4 * rng.standard_normal(4)
        dq = 0.1 * np.pi * np.cos(phase) + 0.01 * rng.standard_normal(4)
        q_r = q0 + (0.05 if k > n // 3 else 0.0)
        tau = MODEL.gravity_torque(q) + 0.2 * rng.standard_normal(4)
        out.append((tau, dq, q_r, q))
    return out


@pytest.mark.parametrize("mode", ["dob_dltc", "sltc", "none"])
def test_compiled_tick_is_bit_identical_to_numpy(mode: str) -> None:
    """Every i_r, saturation flag, validity flag and d_hat equal, through a restart with
    tau_hold, a mode switch, a design change, a non-finite input and saturation."""
    fast, ref = _pair(mode=mode)
    inputs = _inputs(3000, seed=3)
    other = "none" if mode != "none" else "dob_dltc"
    for loop in (fast, ref):
        loop.reset(inputs[0][3], MODEL.gravity_torque(inputs[0][3]))
    saturated = 0
    for k, (tau, dq, q_r, q) in enumerate(inputs):
        if k == 800:
            tau = tau.copy()
            tau[1] = np.nan
        if k == 1200:
            for loop in (fast, ref):
                loop.set_mode(other)
        if k == 1700:
            for loop in (fast, ref):
                loop.set_params(CurrentLoopParams.from_rig(RIG, mode=other,
                                                           position_bandwidth=40.0))
        if k == 2200:
            for loop in (fast, ref):
                loop.reset(q, MODEL.gravity_torque(q))
        if 2500 <= k < 2600:
            q_r = q_r + 2.0                      # drives the output into saturation
        a, b = fast.step(tau, dq, q_r, q), ref.step(tau, dq, q_r, q)
        assert np.array_equal(a, b), f"tick {k}: {a} != {b}"
        assert np.array_equal(fast.saturated, ref.saturated)
        assert np.array_equal(fast.input_valid, ref.input_valid)
        assert np.array_equal(fast.d_hat, ref.d_hat)
        saturated += int(ref.saturated.any())
    assert saturated > 0, "the run must reach the saturation branch"


def test_compiled_tick_does_not_grow_the_heap() -> None:
    """After warm-up, 5000 compiled ticks leave no Python objects or memory behind
    (each tick's temporaries are freed by reference counting; no GC needed).  Only what
    the loop's own files allocated counts: threads of earlier tests may still run."""
    fast, _ref = _pair()
    inputs = _inputs(200, seed=5)
    fast.reset(inputs[0][3])
    for tau, dq, q_r, q in inputs:
        fast.step(tau, dq, q_r, q)
    gc.collect()
    gc.disable()
    try:
        tracemalloc.start()
        before = tracemalloc.take_snapshot()
        for k in range(5000):
            tau, dq, q_r, q = inputs[k % len(inputs)]
            fast.step(tau, dq, q_r, q)
        after = tracemalloc.take_snapshot()
        tracemalloc.stop()
        own = [s for s in after.compare_to(before, "filename")
               if "current_loop" in str(s.traceback) or "kernels" in str(s.traceback)]
        grown = sum(s.size_diff for s in own)
        kept = sum(s.count_diff for s in own)
        assert grown < 1024, f"{grown} bytes kept by the tick"
        assert kept < 50, f"{kept} allocations kept by the tick"
    finally:
        gc.enable()
