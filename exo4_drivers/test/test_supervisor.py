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

from exo4_description.config import load_rig

RIG = load_rig()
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
