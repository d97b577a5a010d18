"""Layer 1: the drive supervisor - watchdog, non-finite, saturation duty, latch, re-enable,
e-stop, protective stops and the sample checks, each a named trip with its value."""

from __future__ import annotations

import numpy as np
import pytest
from exo4_drivers.errors import DriversConfigError
from exo4_drivers.supervisor import DriveState, Supervisor, SupervisorParams
from exo4_drivers.trips import (
    EMERGENCY_STOP,
    JOINT_RANGE,
    JOINT_TORQUE,
    JOINT_VELOCITY,
    NON_FINITE_COMMAND,
    NON_FINITE_SENSOR,
    WATCHDOG,
)
from testkit.rig import RIG

Q_MID = 0.5 * (RIG.joints.q_min + RIG.joints.q_max)
Z = np.zeros(4)


def make(n: int = 5, **kw) -> Supervisor:  # type: ignore[no-untyped-def]
    return Supervisor(SupervisorParams.from_rig(RIG, watchdog_periods=n, **kw), enabled=True)


def step(sup: Supervisor, k: int, i_r=None, q=Q_MID, dq=Z, tau=Z):  # type: ignore[no-untyped-def]
    """One lockstep period: sample k, then (optionally) the command answering it."""
    trip = sup.on_sample(k, q, dq, tau)
    out = None if i_r is None else sup.on_command(np.asarray(i_r, dtype=float), 0)
    return trip, out


def test_watchdog_trips_after_exactly_n_periods_without_a_command() -> None:
    """N samples after the last answered one are fine; the (N+1)-th trips and latches."""
    n = 5
    sup = make(n)
    for k in range(10):
        step(sup, k, np.ones(4))
    assert sup.state is DriveState.RUNNING
    for k in range(10, 10 + n - 1):          # samples 10..13: 1..4 periods since sample 9
        assert step(sup, k)[0] is None
    assert step(sup, 10 + n - 1)[0] is None  # sample 14: 5 periods, still allowed
    trip, _ = step(sup, 10 + n)              # sample 15: 6 periods
    assert trip is not None and trip.name == WATCHDOG and trip.value == n + 1
    assert trip.sample == 10 + n
    assert sup.state is DriveState.TRIPPED and not sup.enabled
    # latched: a fresh, finite command now gives zeros
    trip2, out = step(sup, 16, np.ones(4))
    assert trip2 is None and np.all(out == 0)
    assert sup.state is DriveState.TRIPPED


def test_watchdog_not_armed_before_the_first_command() -> None:
    """Enabled but waiting: no command yet is not a watchdog trip (start-up order)."""
    sup = make(3)
    for k in range(50):
        assert step(sup, k)[0] is None
    assert sup.state is DriveState.WAITING


def test_late_but_fresh_commands_keep_the_watchdog_quiet() -> None:
    """Free-running: commands answering a sample 2 periods back are fresh (age < N)."""
    sup = make(5)
    for k in range(100):
        sup.on_sample(k, Q_MID, Z, Z)
        if k >= 2:
            assert sup.on_command(np.ones(4), 2) is not None
    assert sup.state is DriveState.RUNNING


def test_stale_commands_are_refused_and_do_not_feed_the_watchdog() -> None:
    """A command answering a sample >= N periods back (or unknown) is not written."""
    sup = make(3)
    step(sup, 0, np.ones(4))
    for k in range(1, 4):
        sup.on_sample(k, Q_MID, Z, Z)
        assert sup.on_command(np.ones(4), 3) is None
        assert sup.on_command(np.ones(4), None) is None
    assert sup.stale_commands == 6
    trip = sup.on_sample(4, Q_MID, Z, Z)
    assert trip is not None and trip.name == WATCHDOG


def test_non_finite_command_trips_and_writes_zeros() -> None:
    """NaN or inf in i_r trips non_finite_command naming the joint; the output is zero."""
    sup = make()
    step(sup, 0, np.ones(4))
    sup.on_sample(1, Q_MID, Z, Z)
    out = sup.on_command(np.array([0.0, 1.0, np.inf, 0.0]), 0)
    assert out is not None and np.all(out == 0)
    assert sup.trip is not None and sup.trip.name == NON_FINITE_COMMAND
    assert sup.trip.index == 2 and sup.trip.value == np.inf
    assert sup.non_finite_commands == 1


def test_saturation_and_duty() -> None:
    """|i_r| is clipped at v_c_max = 10 V; the duty is the fraction of clipped commands."""
    sup = make()
    commands = [[12.0, -3.0, 0.0, -10.0], [0.0, -15.0, 0.0, 10.0], [1.0, 1.0, 1.0, 10.5],
                [9.99, 0.0, 0.0, 0.0]]
    outs = [step(sup, k, c)[1] for k, c in enumerate(commands)]
    np.testing.assert_array_equal(outs[0], [10.0, -3.0, 0.0, -10.0])
    np.testing.assert_array_equal(outs[1], [0.0, -10.0, 0.0, 10.0])
    np.testing.assert_array_equal(sup.saturation_duty(), [0.25, 0.25, 0.0, 0.25])
    np.testing.assert_array_equal(sup.take_window_saturation_duty(), [0.25, 0.25, 0.0, 0.25])
    step(sup, 4, [0.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(sup.take_window_saturation_duty(), np.zeros(4))
    np.testing.assert_array_equal(sup.saturation_duty(), [0.2, 0.2, 0.0, 0.2])


def test_lower_v_c_max_per_joint() -> None:
    """A lower saturation on one joint applies to that joint only."""
    sup = make(v_c_max=[10.0, 5.0, 10.0, 10.0])
    _, out = step(sup, 0, [8.0, 8.0, -8.0, 8.0])
    np.testing.assert_array_equal(out, [8.0, 5.0, -8.0, 8.0])


def test_latch_and_re_enable() -> None:
    """After a trip, enable() re-arms (WAITING, watchdog disarmed) and clears the trip."""
    sup = make(2)
    step(sup, 0, np.ones(4))
    for k in range(1, 4):
        step(sup, k)
    assert sup.trip is not None and sup.trip.name == WATCHDOG
    ok, reason = sup.enable()
    assert ok and "cleared watchdog" in reason
    assert sup.state is DriveState.WAITING and sup.trip is None
    for k in range(4, 20):                      # waiting: no trip without commands
        assert step(sup, k)[0] is None
    _, out = step(sup, 20, [2.0, 0.0, 0.0, 0.0])
    assert out is not None and out[0] == 2.0 and sup.running


def test_emergency_stop_held_blocks_re_enable_until_released() -> None:
    """A held e-stop input trips; enable() is refused, with a reason, until it is released."""
    sup = make()
    step(sup, 0, np.ones(4))
    assert sup.emergency_stop("topic", True)
    assert sup.trip is not None and sup.trip.name == EMERGENCY_STOP
    _, out = step(sup, 1, np.ones(4))
    assert np.all(out == 0)
    ok, reason = sup.enable()
    assert not ok and "emergency stop still active (topic)" in reason
    sup.emergency_stop("topic", False)
    assert sup.state is DriveState.TRIPPED      # releasing the button does not re-enable
    assert sup.enable()[0]


def test_momentary_emergency_stop_latches_but_allows_re_enable() -> None:
    """The ~/emergency_stop service is momentary: it latches, enable() then works."""
    sup = make()
    sup.emergency_stop("service", True, hold=False)
    assert sup.state is DriveState.TRIPPED
    assert sup.enable()[0]


def test_protective_stop_blocks_re_enable_for_the_hold_time() -> None:
    """A protective stop from another node blocks enable() for protective_hold_periods."""
    sup = make(5, protective_hold_periods=10)
    step(sup, 0, np.ones(4))
    assert sup.protective_stop("upper_arm_force", 163.0)
    assert sup.trip is not None and sup.trip.name == "upper_arm_force"
    assert sup.trip.value == 163.0
    for k in range(1, 10):
        step(sup, k)
        ok, reason = sup.enable()
        assert not ok and "protective stop" in reason
    step(sup, 10)
    assert sup.enable()[0]


def test_enable_interlock_holds_the_enable_back_and_never_stops_the_drives() -> None:
    """An enable interlock (a support still moving) keeps running drives running, and
    refuses enable() for protective_hold_periods after the last one, saying why and what
    the operator must do."""
    sup = make(5, protective_hold_periods=10)
    step(sup, 0, np.ones(4))
    sup.enable_interlock("lower_arm_support_moving: 0.2 m/s")
    _, out = step(sup, 1, np.ones(4))
    assert sup.running and out is not None and np.all(out == 1.0)
    assert sup.emergency_stop("service", hold=False)
    for k in range(2, 5):
        step(sup, k)
    sup.enable_interlock("lower_arm_support_moving: 0.1 m/s")
    for k in range(5, 14):                       # the interlock came with sample 4
        step(sup, k)
        ok, reason = sup.enable()
        assert not ok, k
        assert "lower_arm_support_moving: 0.1 m/s" in reason and "then call ~/enable" in reason
    step(sup, 14)
    assert sup.enable()[0]


@pytest.mark.parametrize(("name", "joint", "kwargs"), [
    (JOINT_RANGE, 1, {"q": Q_MID + np.array([0.0, 2.0, 0.0, 0.0])}),
    (JOINT_VELOCITY, 3, {"dq": np.array([0.0, 0.0, 1.9, -2.5])}),
    (JOINT_TORQUE, 0, {"tau": np.array([-18.5, 0.0, 0.0, 0.0])}),
    (NON_FINITE_SENSOR, 2, {"tau": np.array([0.0, 0.0, np.nan, 0.0])}),
])
def test_sample_checks_trip_with_the_value_and_joint(name, joint, kwargs) -> None:  # type: ignore[no-untyped-def]
    """Each sample check trips by name with the offending value; re-enable waits for it to go."""
    sup = make()
    step(sup, 0, np.ones(4))
    trip, _ = step(sup, 1, **kwargs)
    assert trip is not None and trip.name == name and trip.index == joint
    ok, reason = sup.enable()
    assert not ok and name in reason
    step(sup, 2)                                   # the cause is gone
    assert sup.enable()[0]


def test_disabled_checks_do_not_trip_and_limits_come_from_rig() -> None:
    """A check left out of `checks` does not trip; defaults are rig.yaml's limits."""
    p = SupervisorParams.from_rig(RIG)
    np.testing.assert_array_equal(p.dq_trip, RIG.joints.dq_max)
    np.testing.assert_array_equal(p.tau_trip, RIG.joints.tau_rated)
    np.testing.assert_array_equal(p.v_c_max, [10.0] * 4)
    sup = make(checks=[NON_FINITE_SENSOR])
    step(sup, 0, np.ones(4))
    assert step(sup, 1, np.ones(4), dq=np.full(4, 5.0))[0] is None
    assert sup.running


def test_range_margin() -> None:
    """joint_range trips only beyond range + margin."""
    sup = make(range_margin=0.05)
    q = RIG.joints.q_max + np.array([0.04, 0.0, 0.0, 0.0]) - np.array([0, 0.1, 0.1, 0.1])
    assert step(sup, 0, np.ones(4), q=q)[0] is None
    q2 = q + np.array([0.02, 0, 0, 0])
    trip = step(sup, 1, q=q2)[0]
    assert trip is not None and trip.name == JOINT_RANGE


def test_disabled_supervisor_outputs_zero_and_does_not_trip() -> None:
    """Not enabled: commands are zero, checks report their cause but do not latch."""
    sup = Supervisor(SupervisorParams.from_rig(RIG), enabled=False)
    assert sup.on_sample(0, Q_MID, np.full(4, 9.0), Z) is None
    assert sup.cause is not None and sup.cause.name == JOINT_VELOCITY
    assert sup.state is DriveState.DISABLED
    assert np.all(sup.on_command(np.ones(4), 0) == 0)


def test_params_are_validated() -> None:
    """Bad limits raise DriversConfigError naming the field."""
    with pytest.raises(DriversConfigError, match="watchdog_periods"):
        SupervisorParams.from_rig(RIG, watchdog_periods=0)
    with pytest.raises(DriversConfigError, match="checks"):
        SupervisorParams.from_rig(RIG, checks=["no_such_check"])
    with pytest.raises(DriversConfigError, match="v_c_max"):
        SupervisorParams.from_rig(RIG, v_c_max=[10.0, 0.0, 10.0, 10.0])


# --- issue 6: soft walls, raw-signal checks ---------------------------------------------
W = RIG.joints.soft_wall   # rad, rig.yaml joints.soft_wall_deg


def test_soft_wall_limit_scales_the_push_towards_the_end_only() -> None:
    """Within W of q_max a positive i_r scales linearly to 0 at q_max (and stays 0 beyond);
    a negative one passes; mirrored at q_min; outside the zones nothing changes."""
    from exo4_drivers.supervisor import soft_wall_limit
    q_min, q_max = RIG.joints.q_min, RIG.joints.q_max
    i_r = np.array([4.0, -4.0, 4.0, -4.0])
    q = np.array([q_max[0] - 1.01 * W, q_max[1] - 0.5 * W, q_max[2], q_max[3] + 0.1])
    out, walled = soft_wall_limit(i_r, q, q_min, q_max, W)
    np.testing.assert_allclose(out, [4.0, -4.0, 0.0, -4.0])
    np.testing.assert_array_equal(walled, [False, False, True, False])
    q = np.array([q_max[0] - 0.25 * W, q_min[1] + 0.5 * W, q_min[2] - 0.1,
                  q_min[3] + 2 * W])
    out, walled = soft_wall_limit(np.array([4.0, -4.0, -4.0, -4.0]), q, q_min, q_max, W)
    np.testing.assert_allclose(out, [1.0, -2.0, 0.0, -4.0])
    np.testing.assert_array_equal(walled, [True, True, True, False])
    same, none = soft_wall_limit(i_r, np.asarray(q_max), q_min, q_max, 0.0)
    assert same is i_r and not none.any()


def test_soft_wall_never_amplifies_or_flips_a_command() -> None:
    """For random q and i_r: |out| <= |i_r|, same sign, and out == i_r when q is at least
    W inside the range (seeded)."""
    from exo4_drivers.supervisor import soft_wall_limit
    rng = np.random.default_rng(6)
    q_min, q_max = RIG.joints.q_min, RIG.joints.q_max
    for _ in range(2000):
        q = rng.uniform(q_min - 0.2, q_max + 0.2)
        i_r = rng.uniform(-12.0, 12.0, 4)
        out, walled = soft_wall_limit(i_r, q, q_min, q_max, W)
        assert np.all(np.abs(out) <= np.abs(i_r) + 1e-15)
        assert np.all(out * i_r >= 0)
        inside = (q >= q_min + W) & (q <= q_max - W)
        np.testing.assert_array_equal(out[inside], i_r[inside])
        np.testing.assert_array_equal(walled, out != i_r)


def test_supervisor_applies_soft_walls_after_saturation_and_counts_the_duty() -> None:
    """A command answering a sample 1/4 W before q_max on q2 is clipped at 10 V, then
    scaled to 2.5 V; the duty counts it; soft_wall = 0 turns the walls off."""
    q = Q_MID.copy()
    q[1] = RIG.joints.q_max[1] - 0.25 * W
    sup = make()
    _, out = step(sup, 0, [1.0, 20.0, -1.0, 0.0], q=q)
    np.testing.assert_allclose(out, [1.0, 2.5, -1.0, 0.0])
    np.testing.assert_array_equal(sup.soft_wall_duty(), [0.0, 1.0, 0.0, 0.0])
    np.testing.assert_array_equal(sup.saturation_duty(), [0.0, 1.0, 0.0, 0.0])
    _, out = step(sup, 1, [1.0, -3.0, -1.0, 0.0], q=q)      # away from the end: passes
    np.testing.assert_allclose(out, [1.0, -3.0, -1.0, 0.0])
    np.testing.assert_array_equal(sup.take_window_soft_wall_duty(), [0.0, 0.5, 0.0, 0.0])
    off = make(soft_wall=0.0)
    _, out = step(off, 0, [1.0, 5.0, -1.0, 0.0], q=q)
    np.testing.assert_allclose(out, [1.0, 5.0, -1.0, 0.0])


def test_soft_wall_width_is_validated() -> None:
    """soft_wall must be >= 0 and leave the middle of every range free."""
    with pytest.raises(DriversConfigError, match="soft_wall"):
        SupervisorParams.from_rig(RIG, soft_wall=-0.01)
    with pytest.raises(DriversConfigError, match="soft_wall"):
        SupervisorParams.from_rig(RIG, soft_wall=1.0)
    assert SupervisorParams.from_rig(RIG).soft_wall == pytest.approx(np.radians(5.0))


def monitor(n: int = 4, frozen: int = 20, rail: float = 10.0):  # type: ignore[no-untyped-def]
    from exo4_drivers.supervisor import ChannelCheckParams, ChannelMonitor
    return ChannelMonitor(ChannelCheckParams(names=tuple(f"c{i}" for i in range(n)),
                                             frozen_samples=frozen, analog_range=rail))


def test_frozen_channel_trips_exactly_n_samples_after_it_stuck() -> None:
    """Noisy channels; channel 2 holds its value from sample 100 on: the trip comes at
    sample 100 + N, names channel 2 and its value; not one sample earlier."""
    from exo4_drivers.trips import SENSOR_FROZEN
    rng = np.random.default_rng(1)
    mon, N = monitor(), 20
    for k in range(100 + N + 1):
        v = rng.normal(0.0, 0.002, 4)
        if k >= 100:
            v[2] = 0.1234
        trip = mon.update(v)
        if k < 100 + N:
            assert trip is None, k
    assert trip is not None and trip.name == SENSOR_FROZEN
    assert trip.index == 2 and trip.value == 0.1234 and "c2" in trip.detail


def test_frozen_rule_ignores_still_groups_and_channels_that_never_moved() -> None:
    """No trip when every channel stands (a paused or noise-free still simulation), nor
    for a channel that never changed (an unattached support without noise)."""
    rng = np.random.default_rng(2)
    mon = monitor(6)
    for k in range(500):
        v = np.full(6, 0.05) if k >= 50 else rng.normal(0.0, 0.005, 6)
        assert mon.update(v) is None, k
    mon = monitor(6)
    for k in range(500):
        v = np.concatenate([np.zeros(3), rng.normal(0.0, 0.005, 3)])
        assert mon.update(v) is None, k


def test_frozen_rule_has_no_false_alarm_on_quantised_noise() -> None:
    """A 16-bit +/-10 V ADC with noise of 1 LSB rms (the quietest channel the rule is
    documented for): 100 000 samples (100 s at 1 kHz) of 4 channels, no trip (seeded);
    with N = 3 the same signal does trip (the test can fail)."""
    lsb = 20.0 / 2 ** 16
    rng = np.random.default_rng(3)
    v = np.round(rng.normal(0.0, lsb, (100_000, 4)) / lsb) * lsb
    mon = monitor()
    assert all(mon.update(row) is None for row in v)
    strict = monitor(frozen=3)
    assert any(strict.update(row) is not None for row in v[:20_000])


def test_non_finite_and_out_of_range_channels() -> None:
    """NaN/inf trip non_finite_sensor naming the channel; |v| >= the range trips
    sensor_out_of_range; 0 frozen samples and an infinite range turn those checks off."""
    from exo4_drivers.trips import NON_FINITE_SENSOR, SENSOR_OUT_OF_RANGE
    mon = monitor()
    trip = mon.update(np.array([0.0, np.nan, 0.0, 0.0]))
    assert trip is not None and trip.name == NON_FINITE_SENSOR and trip.index == 1
    assert mon.update(np.array([0.0, 0.0, 9.999, 0.0])) is None
    trip = mon.update(np.array([0.0, 0.0, -10.0, 0.0]))
    assert trip is not None and trip.name == SENSOR_OUT_OF_RANGE and trip.value == -10.0
    off = monitor(frozen=0, rail=np.inf)
    rng = np.random.default_rng(4)
    for k in range(200):
        v = rng.normal(0.0, 1.0, 4)
        v[0] = 50.0 if k > 10 else v[0]
        assert off.update(v) is None


def test_raw_cause_trips_and_blocks_re_enable_until_a_clean_sample() -> None:
    """A raw-signal fault given to on_sample latches under its own name, and enable() is
    refused while the latest sample still has it; sensor_fault() does the same for
    faults found between samples (a stamp that does not advance)."""
    from exo4_drivers.trips import SENSOR_FROZEN, SENSOR_STALE, Trip
    sup = make()
    step(sup, 0, np.ones(4))
    frozen = Trip(SENSOR_FROZEN, 0.5, "V", 1, detail="tau_L_q2")
    trip = sup.on_sample(1, Q_MID, Z, Z, raw_cause=frozen)
    assert trip is not None and trip.name == SENSOR_FROZEN and trip.sample == 1
    ok, reason = sup.enable()
    assert not ok and SENSOR_FROZEN in reason
    assert sup.on_sample(2, Q_MID, Z, Z) is None
    assert sup.enable()[0]
    step(sup, 3, np.ones(4))
    assert sup.sensor_fault(Trip(SENSOR_STALE, 1.0, "periods"))
    assert sup.trip is not None and sup.trip.name == SENSOR_STALE
    assert not sup.enable()[0]
    sup.on_sample(4, Q_MID, Z, Z)
    assert sup.enable()[0]


def test_recovery_enable_for_a_joint_just_outside_its_range() -> None:
    """q2 resting 1 deg below its range (within recovery_margin): the enable is a recovery
    enable; i_r pushing q2 further out is zeroed, pushing it in is limited to
    recovery_fraction v_c_max; q2 moving out by more than the margin trips joint_range;
    back in range (margin inside) the normal limits hold again.  3 deg + 1 deg out: the
    enable is refused with what the operator must do."""
    p = SupervisorParams.from_rig(RIG)
    assert p.recovery_margin == pytest.approx(np.radians(3.0))
    out = Q_MID.copy()
    out[1] = RIG.joints.q_min[1] - np.radians(1.0)
    sup = make()
    step(sup, 0, np.ones(4))
    trip, _ = step(sup, 1, q=out)
    assert trip is not None and trip.name == JOINT_RANGE
    ok, reason = sup.enable()
    assert ok and reason.startswith("recovery enable"), reason
    assert sup.recovering
    _, cmd = step(sup, 2, i_r=[1.0, -3.0, 1.0, 1.0], q=out)
    assert cmd is not None and cmd[1] == 0.0            # further out: not driven
    _, cmd = step(sup, 3, i_r=[1.0, 9.0, 1.0, 1.0], q=out)
    assert cmd is not None and cmd[1] == pytest.approx(p.recovery_fraction * p.v_c_max[1])
    fast = np.zeros(4)
    fast[1] = 1.5 * p.recovery_dq
    trip, _ = step(sup, 4, q=out, dq=fast)
    assert trip is not None and trip.name == JOINT_VELOCITY
    # Far out: refused, and the refusal says what to do.
    far = Q_MID.copy()
    far[1] = RIG.joints.q_min[1] - np.radians(4.0)
    sup = make()
    step(sup, 0, np.ones(4))
    step(sup, 1, q=far)
    ok, reason = sup.enable()
    assert not ok and "recovery_margin" in reason and "by hand" in reason, reason
    # Back in range (margin inside): recovery ends.
    sup = make()
    step(sup, 0, np.ones(4))
    step(sup, 1, q=out)
    assert sup.enable()[0] and sup.recovering
    step(sup, 2, np.ones(4), q=Q_MID)
    assert not sup.recovering
