"""The planner's compiled path (kernel=True) against its numpy/pinocchio reference
(kernel=False): equal outputs tick by tick."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from exo4_control.params import PlannerParams
from exo4_control.planner import Planner, PlannerOutput
from exo4_control.planner_kernel import OUT_SIZE, planner_tick
from exo4_description.compiled import COMPILED, njit
from testkit.rig import RIG

from exo4_description import ExoModel

MODEL = ExoModel(RIG)
pytestmark = pytest.mark.skipif(not COMPILED, reason="numba not installed")
FIELDS = [f.name for f in dataclasses.fields(PlannerOutput)]


def _pair() -> tuple[Planner, Planner]:
    kw = {"t_s": RIG.t_s, "restart_time": RIG.planner.restart_time,
          "soft_start_mass": RIG.planner.soft_start_mass,
          "soft_start_time": RIG.planner.soft_start_time}
    p = PlannerParams.from_rig(RIG)
    return Planner(MODEL, p, kernel=True, **kw), Planner(MODEL, p, kernel=False, **kw)


def _inputs(n: int, seed: int) -> list[tuple[np.ndarray, ...]]:
    """A slow noisy motion about mid-range, with forces on both supports; from 40 % of
    the run the lower-arm force grows until q_r runs into its limits (the clamps)."""
    rng = np.random.default_rng(seed)
    mid = MODEL.mid_range()
    out = []
    for k in range(n):
        phase = 2 * np.pi * 0.5 * k * RIG.t_s + np.arange(4)
        q = mid + 0.3 * np.sin(phase) + 1e-4 * rng.standard_normal(4)
        dq = 0.3 * np.pi * np.cos(phase) + 0.01 * rng.standard_normal(4)
        push = 0.0 if k < 0.4 * n else 200.0 * (k - 0.4 * n) / n
        f_ua = 5.0 * np.sin(phase[:3]) + rng.standard_normal(3)
        f_la = 5.0 * np.cos(phase[:3]) + rng.standard_normal(3) + push
        out.append((q, dq, f_ua, f_la))
    return out


def _assert_equal(fast: PlannerOutput, ref: PlannerOutput, k: int) -> None:
    for name in FIELDS:
        a, b = getattr(fast, name), getattr(ref, name)
        if isinstance(b, float) or (isinstance(b, np.ndarray) and b.dtype != np.bool_):
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9, err_msg=f"{name}, tick {k}")
        else:
            assert np.array_equal(a, b), f"{name}, tick {k}: {a} != {b}"


def test_compiled_planner_equals_the_reference() -> None:
    """Every output field equal to 1e-9 (absolute or relative; flags exactly) over 3000
    ticks through a soft reset, a gain blend, non-finite inputs, the elbow singularity
    (damped branch), the q_r clamps, the realizable reference (commands limited up and
    down) and the lower-arm support past its travel (eq. 22 with the hard stop); both
    branches of each are seen."""
    fast, ref = _pair()
    inputs = _inputs(3000, seed=7)
    p = ref.params
    f_travel = np.asarray(p.k_hat_s_la) * p.travel_la      # (3,) N at the end of travel
    for pl in (fast, ref):
        pl.reset(inputs[0][0], inputs[0][1])
    damped = clamped = invalid = beyond = realized = 0
    for k, (q, dq, f_ua, f_la) in enumerate(inputs):
        beyond += bool(np.any(np.abs(f_la) > f_travel))
        if k == 500:
            for pl in (fast, ref):
                pl.reset(q, dq, soft=True)
        if k == 900:
            stiffer = PlannerParams.from_rig(RIG, k_vd=RIG.planner.k_vd + 50.0)
            for pl in (fast, ref):
                pl.set_params(stiffer, blend_time=0.1)
        if k in (1100, 1101):
            f_la = f_la.copy()
            f_la[0] = np.nan
        if k == 1102:
            q = q.copy()
            q[2] = np.inf
        if 1200 <= k < 1300:
            q = q.copy()
            q[3] = 1e-4                              # the elbow singularity, q4 = 0
        limited = None
        if 1400 <= k < 1700:     # commands limited, both ways, some joints (realizable)
            limited = np.array([1.0, -1.0, 0.0, 1.0]) * (1 if (k // 50) % 2 else -1)
        out_f = fast.step(q, dq, f_ua, f_la, limited=limited)
        out_r = ref.step(q, dq, f_ua, f_la, limited=limited)
        _assert_equal(out_f, out_r, k)
        if limited is not None and out_r.valid:
            # Off the joint ranges' ends, the reference never leads a limited joint.
            inside = (out_r.q_r > MODEL.q_min) & (out_r.q_r < MODEL.q_max) & (limited != 0)
            assert np.all(limited[inside] * (out_r.dq_r[inside] - dq[inside]) <= 0.0), k
            realized += int(np.sum(out_r.dq_r[inside] == dq[inside]))
        damped += out_r.damped
        clamped += bool(out_r.clamped.any())
        invalid += not out_r.valid
    assert damped > 0 and clamped > 0 and invalid == 3 and realized > 0
    assert 0 < beyond < len(inputs), beyond


@njit
def _no_op(*args: object) -> int:
    return 0


def test_compiled_tick_allocates_nothing_inside_the_kernel() -> None:
    """Away from the damped band planner_tick makes as many NRT allocations as a no-op
    kernel given the same arguments (numba wraps each argument array): its body, the chain
    kinematics included, allocates nothing."""
    nrt = pytest.importorskip("numba.core.runtime._nrt_python")
    planner = Planner(MODEL, PlannerParams.from_rig(RIG), t_s=RIG.t_s, kernel=True)
    inputs = _inputs(50, seed=8)
    planner.reset(inputs[0][0], inputs[0][1])
    ch = planner._chain                                   # noqa: SLF001
    assert ch is not None

    def args(k: int) -> tuple[object, ...]:
        q, dq, f_ua, f_la = inputs[k]
        return (q, dq, f_ua, f_la, np.zeros(9), ch.const, ch.frame_joint, ch.work,
                planner._p, planner._gidx, planner._const, planner._state,  # noqa: SLF001
                np.empty(OUT_SIZE), np.empty(4, dtype=np.bool_), False, 1.0, False,
                np.zeros(4))

    def allocations(fn: object, k: int) -> int:
        a = args(k)
        before = nrt.memsys_get_stats_alloc()
        code = fn(*a)                                     # type: ignore[operator]
        assert code == 0 or code[0] == 0
        return int(nrt.memsys_get_stats_alloc() - before)

    was_enabled = nrt.memsys_stats_enabled()
    nrt.memsys_enable_stats()
    try:
        allocations(planner_tick, 1)                      # compiled already; warm anyway
        assert allocations(_no_op, 1) >= 10          # the count does see the arguments
        for k in range(2, 50):
            got, floor = allocations(planner_tick, k), allocations(_no_op, k)
            assert got == floor, f"tick {k}: {got} NRT allocations, {floor} for a no-op"
            assert not planner.step(*inputs[k]).damped
    finally:
        if not was_enabled:
            nrt.memsys_disable_stats()


def test_the_kernel_cache_follows_its_callees_files() -> None:
    """The planner kernel's disk cache is stamped with the chain's, the null space's and
    eq. (22)'s files too (exo4_description.compiled), so a change there recompiles it."""
    from exo4_control.planner_kernel import planner_tick
    from exo4_description.compiled import kernel_sources
    names = {Path(p).name for p in kernel_sources(planner_tick.py_func)}
    assert {"planner_kernel.py", "chain.py", "nullspace.py", "human_estimate.py"} <= names
