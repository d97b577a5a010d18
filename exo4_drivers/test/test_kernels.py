"""drive_io's compiled per-sample checks give the numpy path's results, trip for trip."""

from __future__ import annotations

import numpy as np
import pytest
from exo4_description.errors import Exo4Error
from exo4_drivers.encoders import EncoderParams, JointEncoders, counts_from_q_m
from exo4_drivers.force_sensing import ForceCalibration, ForceSensorParams, SupportForceSensor
from exo4_drivers.kernels import COMPILED
from exo4_drivers.supervisor import (
    ChannelCheckParams,
    ChannelMonitor,
    Supervisor,
    SupervisorParams,
)
from exo4_drivers.torque_sensing import TorqueCalibration, tau_from_volts
from testkit.rig import RIG

T_S = RIG.t_s
pytestmark = pytest.mark.skipif(not COMPILED, reason="numba not installed")


def _trip_key(t: object) -> object:
    return None if t is None else (t.name, repr(t.value), t.unit, t.index, t.detail)  # type: ignore[attr-defined]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_channel_monitor_compiled_equals_numpy(seed: int) -> None:
    """Random readings with NaN, railed values, frozen runs and all-still stretches:
    the same trip (name, value, channel, detail) or None at every sample, and the same
    frozen-run state afterwards."""
    rng = np.random.default_rng(seed)
    params = ChannelCheckParams(names=("a", "b", "c", "d"), frozen_samples=5,
                                analog_range=9.0)
    fast, ref = ChannelMonitor(params, compiled=True), ChannelMonitor(params, compiled=False)
    v = rng.normal(0.0, 1.0, 4)
    seen = set()
    for k in range(4000):
        r = rng.random()
        if r < 0.5:
            v = v.copy()
            v[rng.integers(4)] = rng.normal(0.0, 3.0)   # some channels change, others stand
        elif r < 0.52:
            v = v.copy()
            v[rng.integers(4)] = np.nan
        elif r < 0.54:
            v = v.copy()
            v[rng.integers(4)] = 9.5 * rng.choice([-1, 1])
        if 1500 <= k < 1600:
            v = np.full(4, 0.25)                          # everything still
        a, b = fast.update(v.copy()), ref.update(v.copy())
        assert _trip_key(a) == _trip_key(b), f"sample {k}: {a} != {b}"
        seen.add(None if b is None else b.name)
        if np.isnan(v).any():
            v = np.nan_to_num(v)
    assert {"non_finite_sensor", "sensor_out_of_range", "sensor_frozen", None} <= seen
    for name in ("_same", "_armed", "_changed_k", "_last", "_k"):
        assert np.array_equal(getattr(fast, name), getattr(ref, name)), name


def test_supervisor_sample_checks_compiled_equal_numpy() -> None:
    """Samples inside and outside every limit (range with margin, velocity, torque,
    non-finite), with checks switched off too: the same trip or None at every sample."""
    rng = np.random.default_rng(7)
    mid = 0.5 * (RIG.joints.q_min + RIG.joints.q_max)
    half = 0.5 * (RIG.joints.q_max - RIG.joints.q_min)
    names = set()
    for checks in (None, ("joint_range", "joint_torque")):
        p = SupervisorParams.from_rig(RIG, range_margin=0.01, checks=checks)
        fast = Supervisor(p, enabled=True, compiled=True)
        ref = Supervisor(p, enabled=True, compiled=False)
        for k in range(3000):
            q = mid + half * rng.uniform(-1.03, 1.03, 4)
            dq = RIG.joints.dq_max * rng.uniform(-1.05, 1.05, 4)
            tau = RIG.joints.tau_rated * rng.uniform(-1.05, 1.05, 4)
            if rng.random() < 0.02:
                dq[rng.integers(4)] = np.inf
            a, b = fast.on_sample(k, q, dq, tau), ref.on_sample(k, q, dq, tau)
            assert _trip_key(a) == _trip_key(b) and _trip_key(fast.cause) == _trip_key(ref.cause)
            names.add(None if ref.cause is None else ref.cause.name)
            for s in (fast, ref):
                s.enable()
    assert {None, "joint_range", "joint_velocity", "joint_torque", "non_finite_sensor"} <= names


def _encoder_run(enc: JointEncoders, seed: int, out: tuple[np.ndarray, np.ndarray] | None
                 ) -> list[object]:
    """Every result of a random encoder run: (q, dq) bytes, or the error's type and text."""
    rng = np.random.default_rng(seed)
    cpr = RIG.joints.counts_per_rad
    q_m = rng.uniform(-1.0, 1.0, 4)
    got: list[object] = []
    for _k in range(3000):
        q_m = q_m + rng.normal(0.0, 2e-3, 4)
        counts = counts_from_q_m(q_m, cpr)
        dt: float | None = T_S * rng.choice([1.0, 1.0, 1.0, 2.0, 0.5])
        r = rng.random()
        if r < 0.01:
            dt = None
        elif r < 0.02:
            dt = -T_S if rng.random() < 0.5 else 0.0
        elif r < 0.03:
            counts = counts.copy()
            counts[rng.integers(4)] = rng.choice([np.nan, np.inf])
        elif r < 0.035:
            enc.reset()
        elif r < 0.04:
            enc.params = EncoderParams.from_rig(RIG, velocity_cutoff=float(rng.choice(
                [0.0, 50.0, 300.0])))
        try:
            q, dq = enc.update(counts, dt, out=out)
            got.append((q.tobytes(), dq.tobytes()))
        except Exo4Error as exc:
            got.append((type(exc).__name__, str(exc)))
    return got


@pytest.mark.parametrize("seed", [0, 1])
def test_encoders_compiled_equal_numpy(seed: int) -> None:
    """Random counts, intervals (late, early, repeated, none), non-finite counts, resets
    and cut-off changes: bit-identical q and dq, and the same error at the same sample,
    with and without caller-owned output arrays."""
    runs = []
    for compiled in (True, False):
        for out in (None, (np.empty(4), np.empty(4))):
            enc = JointEncoders(EncoderParams.from_rig(RIG, velocity_cutoff=100.0),
                                compiled=compiled)
            runs.append(_encoder_run(enc, seed, out))
    assert runs[0] == runs[2] and runs[1] == runs[2] and runs[3] == runs[2]
    kinds = {r[0] for r in runs[2] if isinstance(r[0], str)}
    assert {"SampleError", "InputError"} <= kinds


def test_encoders_compiled_with_out_allocates_no_array() -> None:
    """The compiled update writes into the caller's arrays and returns them."""
    enc = JointEncoders(EncoderParams.from_rig(RIG, velocity_cutoff=100.0), compiled=True)
    out = (np.empty(4), np.empty(4))
    counts = counts_from_q_m(np.full(4, 0.1), RIG.joints.counts_per_rad)
    for dt in (None, T_S):
        q, dq = enc.update(counts, dt, out=out)
        assert q is out[0] and dq is out[1]


def _command_run(sup: Supervisor, seed: int, out: np.ndarray | None) -> list[object]:
    """Every observable of a random sample/command run: trips, the written i_r's bytes,
    state and counters (a trip is followed by an enable)."""
    rng = np.random.default_rng(seed)
    lo, hi = RIG.joints.q_min, RIG.joints.q_max
    got: list[object] = []
    for k in range(3000):
        # Mostly inside the range, often in the soft-wall zone, sometimes just outside.
        u = rng.choice([rng.uniform(0, 1), rng.uniform(0, 0.04), rng.uniform(0.96, 1.0),
                        rng.uniform(-0.02, 0.0), rng.uniform(1.0, 1.02)], 4)
        q = lo + u * (hi - lo)
        a = sup.on_sample(k, q, np.zeros(4), np.zeros(4))
        i_r = rng.normal(0.0, 8.0, 4)
        r = rng.random()
        if r < 0.03:
            i_r[rng.integers(4)] = rng.choice([np.nan, np.inf, -np.inf])
        elif r < 0.05:
            i_r[rng.integers(4)] = 0.0
        age = int(rng.choice([0, 0, 0, 1, -1, 10 ** 6]))
        res = sup.on_command(i_r, age, out=out)
        got.append((_trip_key(a), None if res is None else res.tobytes(), sup.state.value,
                    _trip_key(sup.trip), sup.non_finite_commands, sup.stale_commands,
                    sup.commands, sup.recovering))
        if k % 97 == 0:
            got.append((sup.take_window_saturation_duty().tobytes(),
                        sup.take_window_soft_wall_duty().tobytes()))
        if sup.trip is not None:
            got.append(sup.enable())
    got.append((sup.saturation_duty().tobytes(), sup.soft_wall_duty().tobytes()))
    return got


@pytest.mark.parametrize("soft_wall", [None, pytest.param(0.0, marks=pytest.mark.slow)])
def test_supervisor_commands_compiled_equal_numpy(soft_wall: float | None) -> None:
    """Random commands (non-finite, saturated, zero, stale ages) on samples in the soft
    walls and just outside the range (recovery enables): the same written i_r to the
    bit, trips, states and saturation / soft-wall counters, with and without `out`."""
    p = SupervisorParams.from_rig(RIG, soft_wall=soft_wall)
    runs = [_command_run(Supervisor(p, enabled=True, compiled=c), 3, out)
            for c in (True, False) for out in (None, np.empty(4))]
    assert runs[0] == runs[2] and runs[1] == runs[2] and runs[3] == runs[2]
    flat = [x for r in runs[2] if isinstance(r, tuple) and len(r) == 8 for x in (r[3],)]
    assert any(t is not None and t[0] == "non_finite_command" for t in flat)
    assert any(r[-1] for r in runs[2] if isinstance(r, tuple) and len(r) == 8)  # recovery
    sat, wall = runs[2][-1]
    assert np.frombuffer(sat).all() and np.frombuffer(wall).any() == (soft_wall is None)


def test_count_checks_and_torque_compiled_equal_numpy() -> None:
    """Counts with NaN, inf and fractions in any joint (the integer check on and off),
    and volts with NaN: the same (check, joint) or None, and tau_L equal to the bit or
    the same InputError."""
    rng = np.random.default_rng(11)
    params = EncoderParams.from_rig(RIG, velocity_cutoff=100.0)
    fast, ref = JointEncoders(params, compiled=True), JointEncoders(params, compiled=False)
    gain = TorqueCalibration.from_rig(RIG).gain
    # rig.yaml's gains are powers of two and its offsets zero: any form would pass.
    cal = TorqueCalibration(gain=gain * rng.uniform(0.9, 1.1, 4), offset=rng.normal(0, 0.1, 4))
    seen = set()
    for _k in range(4000):
        c = np.floor(rng.normal(0.0, 1e5, 4))
        v = rng.normal(0.0, 4.0, 4)
        for _m in range(int(rng.integers(0, 3))):
            c[rng.integers(4)] = rng.choice([np.nan, np.inf, -np.inf, 0.5, -3.25, 1e300])
        if rng.random() < 0.05:
            v[rng.integers(4)] = rng.choice([np.nan, np.inf])
        for integers in (True, False):
            got = fast.check_counts(c, integers=integers)
            assert got == ref.check_counts(c, integers=integers), (c, integers)
            seen.add(None if got is None else got[0])
        res = []
        for compiled in (True, False):
            try:
                res.append(tau_from_volts(v, cal, out=np.empty(4), compiled=compiled).tobytes())
            except Exo4Error as exc:
                res.append(str(exc))
        assert res[0] == res[1]
    assert seen == {None, "non_finite_sensor", "encoder_invalid"}


def _force_run(sensor: SupportForceSensor, seed: int) -> list[object]:
    rng = np.random.default_rng(seed)
    got: list[object] = []
    for k in range(3000):
        v = rng.normal(0.0, 2.0, 3)
        dt: float | None = T_S * rng.choice([1.0, 0.5, 3.0])
        r = rng.random()
        if r < 0.02:
            v[rng.integers(3)] = rng.choice([np.nan, np.inf])
        elif r < 0.04:
            dt = rng.choice([0.0, -T_S, np.nan])
        elif r < 0.05:
            dt = None
        if k == 1500:      # a run-time change of the cut-off and the tare window
            p = sensor.params
            sensor.params = ForceSensorParams(name=p.name, calibration=sensor.tare(),
                                              limit=p.limit, cutoff=30.0, tare_window=7)
        try:
            f = sensor.update(v, dt)
            got.append((f.tobytes(), sensor.f_raw.tobytes(), sensor.peak,
                        sensor.over_limit_samples))
        except Exo4Error as exc:
            got.append((type(exc).__name__, str(exc)))
    got.append(sensor.tare().offset.tobytes())
    return got


@pytest.mark.parametrize("seed", [0, 1])
def test_force_sensor_compiled_equals_numpy(seed: int) -> None:
    """Random volts, intervals (late, early, none, not > 0), non-finite volts and a change
    of cut-off and tare window: bit-identical filtered and raw forces, peak, samples over
    the limit and tare offsets, and the same error at the same sample."""
    cal = ForceCalibration(gain=np.array([40.0, 55.0, 61.0]), offset=np.array([0.1, -0.2, 0.0]))
    params = ForceSensorParams(name="lower_arm_force", calibration=cal, limit=150.0,
                               cutoff=200.0)
    fast = _force_run(SupportForceSensor(params, compiled=True), seed)
    ref = _force_run(SupportForceSensor(params, compiled=False), seed)
    assert fast == ref
    assert any(isinstance(r[0], str) and r[0] == "SampleError" for r in ref[:-1])  # type: ignore[index]
    assert any(isinstance(r[-1], int) and r[-1] > 0 for r in ref[:-1])  # type: ignore[index]


def test_no_kernel_compiles_in_the_loop() -> None:
    """After the cores are built, drive_io's samples and commands (rig parameters, which
    are read-only arrays, and a read-only i_r) compile no new kernel signature."""
    from exo4_drivers import kernels
    names = ("channel_update", "sample_all_clear", "encoder_update", "count_check",
             "torque_from_volts", "force_update", "first_non_finite", "command_limits")
    params = EncoderParams.from_rig(RIG, velocity_cutoff=100.0)
    enc = JointEncoders(params, compiled=True)
    monitor = ChannelMonitor(ChannelCheckParams(names=("a", "b", "c", "d"), frozen_samples=5,
                                                analog_range=9.0), compiled=True)
    sup = Supervisor(SupervisorParams.from_rig(RIG), enabled=True, compiled=True)
    cal = TorqueCalibration.from_rig(RIG)
    force = SupportForceSensor(ForceSensorParams(
        name="upper_arm_force", calibration=ForceCalibration.from_support(RIG.upper_arm),
        limit=150.0, cutoff=100.0), compiled=True)
    before = {n: len(getattr(kernels, n).signatures) for n in names}
    q, dq, tau, i_r = np.empty(4), np.empty(4), np.empty(4), np.empty(4)
    frozen = np.full(4, 20.0)
    frozen.setflags(write=False)
    counts = counts_from_q_m(0.5 * (RIG.joints.q_min + RIG.joints.q_max) - RIG.q_0,
                             RIG.joints.counts_per_rad)
    for k in range(20):
        enc.check_counts(counts, integers=True)
        enc.update(counts, None if k == 0 else T_S, out=(q, dq))
        v = np.full(4, 0.01 * k)
        monitor.update(v)
        tau_from_volts(v, cal, out=tau, compiled=True)
        force.update(v[:3], None if k == 0 else T_S)
        sup.on_sample(k, q, dq, tau)
        sup.on_command(frozen if k % 2 else np.full(4, -20.0), 0, out=i_r)
    assert {n: len(getattr(kernels, n).signatures) for n in names} == before
