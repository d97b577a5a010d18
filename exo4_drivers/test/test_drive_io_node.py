"""Layer 2: the drive_io node in its own Context - raw samples in, joint_states out,
current_command -> supervised hw/drive_command, watchdog latch, services, parameters."""

from __future__ import annotations

import numpy as np
import pytest
from drive_io_probe import NAMES, T0, TAU, DriveIoProbe, Q
from exo4_description.ros.stamps import set_stamp_ns, to_nanoseconds
from exo4_description.ros.testing import InProcessRos
from exo4_drivers.drive_io_node import parameter_specs
from exo4_drivers.encoders import counts_from_q_m
from exo4_drivers.supervisor import DriveState
from exo4_drivers.torque_sensing import TorqueCalibration, volts_from_tau
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, String
from testkit.rig import RIG

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]


def test_joint_states_from_raw_samples() -> None:
    """q (eq. 1), tau_L and the raw stamp are published at once for each raw sample."""
    with InProcessRos() as ros:
        h = DriveIoProbe(ros)
        stamp = h.sample()
        js = h.js.last
        assert list(js.name) == NAMES
        assert to_nanoseconds(js.header.stamp) == stamp
        np.testing.assert_allclose(js.position, Q, atol=1.0 / RIG.joints.counts_per_rad.min())
        np.testing.assert_allclose(js.effort, TAU, atol=1e-9)
        np.testing.assert_array_equal(js.velocity, np.zeros(4))   # first sample


def test_velocity_from_consecutive_samples() -> None:
    """A ramp in q gives a positive dq estimate of about the ramp's slope after a while."""
    with InProcessRos() as ros:
        h = DriveIoProbe(ros, [Parameter("velocity_cutoff", value=2000.0)])
        w = np.array([0.5, -0.5, 0.2, 1.0])
        for k in range(30):
            h.command(np.zeros(4), h.sample(Q + w * k * RIG.t_s))
        np.testing.assert_allclose(h.js.last.velocity, w, atol=0.05)


def test_command_is_supervised_and_answers_its_stamp() -> None:
    """hw/drive_command carries the command's stamp and i_r saturated at +/-10 V."""
    with InProcessRos() as ros:
        h = DriveIoProbe(ros)
        stamp = h.sample()
        h.command([12.0, -3.0, -15.0, 0.5], stamp)
        dc = h.dc.last
        assert to_nanoseconds(dc.header.stamp) == stamp
        np.testing.assert_array_equal(dc.effort, [10.0, -3.0, -10.0, 0.5])
        assert h.node.supervisor.state is DriveState.RUNNING
        # a second answer to the same sample is not written
        h.command([1.0, 1.0, 1.0, 1.0], stamp, expect_answer=False)
        assert len(h.dc) == 1 and h.node.late_commands == 1


def test_watchdog_zeroes_latches_and_enable_re_arms() -> None:
    """No command for > watchdog_periods samples: zero command, drive_enable False, latched;
    ~/enable re-arms (its answer names the sample it was taken at), then commands pass
    again."""
    with InProcessRos() as ros:
        h = DriveIoProbe(ros, [Parameter("watchdog_periods", value=3)])
        h.lockstep(5)
        n_dc = len(h.dc)
        for _ in range(3):
            h.sample()
        assert h.node.supervisor.running and len(h.dc) == n_dc
        h.sample()                                         # 4 periods since the last answer
        ros.wait_for(lambda: len(h.dc) > n_dc, 5.0, "the zero command of the watchdog")
        assert np.all(np.asarray(h.dc.last.effort) == 0)
        trip = h.node.supervisor.trip
        assert trip is not None and trip.name == "watchdog" and trip.value == 4
        ros.wait_for(lambda: len(h.enable_log) > 0 and not h.enable_log.last.data, 5.0,
                     "hw/drive_enable False")
        # latched: fresh commands are ignored and every sample is answered with zero
        stamp = h.sample()
        ros.wait_for(lambda: to_nanoseconds(h.dc.last.header.stamp) == stamp, 5.0,
                     "zero answer while stopped")
        h.command([5.0, 5.0, 5.0, 5.0], stamp, expect_answer=False)
        assert np.all(np.asarray(h.dc.last.effort) == 0)
        response = h.call("enable")
        assert response.success and "cleared watchdog" in response.message
        # The answer names the newest sample drive_io had when it took the enable.
        assert response.message.endswith(f"[sample stamp {stamp} ns]"), response.message
        ros.wait_for(lambda: h.enable_log.last.data, 5.0, "hw/drive_enable True")
        h.settle()
        h.lockstep(2, i_r=(1.0, 0.0, 0.0, 0.0))
        assert h.dc.last.effort[0] == 1.0 and h.node.supervisor.running


def test_emergency_stop_topic_blocks_enable_until_released() -> None:
    """emergency_stop True stops the drives; ~/enable is refused with a reason until False."""
    with InProcessRos() as ros:
        h = DriveIoProbe(ros)
        h.lockstep(2)
        h.estop.publish(Bool(data=True))
        ros.wait_for(lambda: h.node.supervisor.state is DriveState.TRIPPED, 5.0, "e-stop trip")
        assert h.node.supervisor.trip.name == "emergency_stop"  # type: ignore[union-attr]
        refused = h.call("enable")
        assert not refused.success and "emergency stop still active" in refused.message
        h.estop.publish(Bool(data=False))
        ros.wait_for(lambda: h.call("enable").success, 5.0, "enable after releasing the e-stop")


def test_emergency_stop_service_and_protective_stop() -> None:
    """~/emergency_stop latches; a protective_stop names its trip and value."""
    with InProcessRos() as ros:
        h = DriveIoProbe(ros, [Parameter("protective_hold_periods", value=0)])
        h.lockstep(2)
        assert h.call("emergency_stop").success
        assert h.node.supervisor.trip.name == "emergency_stop"  # type: ignore[union-attr]
        assert h.call("enable").success
        h.settle()
        h.lockstep(2)
        h.pstop.publish(String(data="lower_arm_force: 171.5 N (limit 160 N for 3 samples)"))
        ros.wait_for(lambda: h.node.supervisor.state is DriveState.TRIPPED, 5.0,
                     "protective stop")
        trip = h.node.supervisor.trip
        assert trip is not None and trip.name == "lower_arm_force" and trip.value == 171.5


def test_enable_interlock_holds_the_enable_back_without_a_stop() -> None:
    """enable_interlock leaves running drives running; after a stop it refuses ~/enable
    for protective_hold_periods samples, naming it and the operator's action."""
    with InProcessRos() as ros:
        h = DriveIoProbe(ros, [Parameter("protective_hold_periods", value=5)])
        h.lockstep(2)
        h.interlock.publish(String(data="lower_arm_support_moving: 0.2 m/s"))
        ros.wait_for(lambda: h.node.supervisor.interlock != "", 5.0, "the interlock")
        h.lockstep(2)
        assert h.node.supervisor.state is DriveState.RUNNING
        assert h.call("emergency_stop").success
        refused = h.call("enable")
        assert not refused.success, refused.message
        assert "lower_arm_support_moving: 0.2 m/s" in refused.message
        assert "wait until it is at rest, then call ~/enable" in refused.message
        for _ in range(3):
            h.sample()
        assert h.call("enable").success


def test_non_finite_command_and_joint_range_trip() -> None:
    """A NaN command writes zero and trips; a q outside Table C4 trips joint_range."""
    with InProcessRos() as ros:
        h = DriveIoProbe(ros)
        h.lockstep(2)
        h.command([0.0, float("nan"), 0.0, 0.0], h.sample())
        assert np.all(np.asarray(h.dc.last.effort) == 0)
        assert h.node.supervisor.trip.name == "non_finite_command"  # type: ignore[union-attr]
        assert h.call("enable").success
        h.settle()
        h.lockstep(1)
        h.sample(q=Q + np.array([0.0, 0.0, 3.0, 0.0]))
        trip = h.node.supervisor.trip
        assert trip is not None and trip.name == "joint_range" and trip.index == 2
        refused = h.call("enable")
        assert not refused.success and "joint_range" in refused.message


def test_disabled_at_start_answers_each_sample_with_zero() -> None:
    """auto_enable false: drive_enable False, every raw sample answered with zero at once."""
    with InProcessRos() as ros:
        h = DriveIoProbe(ros, [Parameter("auto_enable", value=False)])
        for _ in range(3):
            stamp = h.sample()
            ros.wait_for(lambda s=stamp: len(h.dc) > 0
                         and to_nanoseconds(h.dc.last.header.stamp) == s, 5.0, "zero answer")
            assert np.all(np.asarray(h.dc.last.effort) == 0)
        ros.wait_for(lambda: len(h.enable_log) > 0, 5.0, "latched hw/drive_enable")
        assert h.enable_log.last.data is False
        assert h.node.supervisor.state is DriveState.DISABLED


def test_bad_parameters_are_refused_with_a_reason() -> None:
    """Out of range, cross-field and read-only changes are refused; the old value is kept."""
    with InProcessRos() as ros:
        h = DriveIoProbe(ros)
        node = h.node
        cases = [
            (Parameter("watchdog_periods", value=0), "out of range"),
            (Parameter("command_timeout", value=0.003), "longer than the sample watchdog"),
            (Parameter("t_s", value=0.002), "read-only"),
            (Parameter("v_c_max", value=[10.0, 10.0, 10.0]), "exactly 4"),
            (Parameter("dq_trip", value=[1.0, float("nan"), 1.0, 1.0]), "finite"),
            (Parameter("checks", value=["joint_range", "bogus"]), "one of"),
        ]
        for param, words in cases:
            result = node.set_parameters([param])[0]
            assert not result.successful and words in result.reason, (param.name, result.reason)
        assert node.params.supervisor.watchdog_periods == 5
        assert node.params.command_timeout == 0.5
        assert node.get_parameter("watchdog_periods").value == 5
        ok = node.set_parameters([Parameter("watchdog_periods", value=8)])[0]
        assert ok.successful and node.supervisor.params.watchdog_periods == 8


def test_diagnostics_report_state_with_the_namespace_as_hardware_id() -> None:
    """/diagnostics carries drive_io's state, saturation duty and counters."""
    with InProcessRos() as ros:
        h = DriveIoProbe(ros, [Parameter("diagnostics_period", value=0.1)])
        h.command([11.0, 0.0, 0.0, 0.0], h.sample())
        ros.wait_for(lambda: any(s.name == "drive_io: health" and
                                 dict((kv.key, kv.value) for kv in s.values).get("state")
                                 == "running"
                                 for m in h.diag.messages for s in m.status),
                     5.0, "a drive_io diagnostics status in state running")
        status = next(s for m in h.diag.messages for s in m.status
                      if dict((kv.key, kv.value) for kv in s.values).get("state") == "running")
        values = {kv.key: kv.value for kv in status.values}
        assert status.hardware_id == "/exo4"
        assert values["saturation_duty_total"] == "[1, 0, 0, 0]"
        assert values["commands"] == "1"


def test_parameter_table_defaults_come_from_rig() -> None:
    """t_s, v_c_max, dq_trip, tau_trip, torque gains default to rig.yaml."""
    specs = {s.name: s for s in parameter_specs(RIG)}
    assert specs["t_s"].default == RIG.t_s and specs["t_s"].read_only
    assert specs["v_c_max"].default == (10.0, 10.0, 10.0, 10.0)
    assert specs["tau_trip"].default == tuple(RIG.joints.tau_rated)
    assert specs["torque_gain"].default == tuple(RIG.torque_sensors.gain)
    assert specs["backend"].read_only


# --- issue 6: raw-signal checks and soft walls in the node -------------------------------
def publish_raw(h: DriveIoProbe, counts: np.ndarray, volts: np.ndarray, *, k: int | None = None
                ) -> int:
    """Publish one raw sample with given counts and volts (stamp T0 + k ms)."""
    m = JointState()
    m.name = NAMES
    k = h.k if k is None else k
    stamp = T0 + k * 1_000_000
    set_stamp_ns(m.header.stamp, stamp)
    m.position = [float(c) for c in counts]
    m.effort = [float(v) for v in volts]
    h.raw.publish(m)
    h.k = max(h.k, k + 1)
    return stamp


def raw_of(q: np.ndarray = Q, tau: np.ndarray = TAU) -> tuple[np.ndarray, np.ndarray]:
    return (counts_from_q_m(q - RIG.q_0, RIG.joints.counts_per_rad).astype(float),
            volts_from_tau(tau, TorqueCalibration.from_rig(RIG)))


def test_nan_torque_volts_are_never_published_and_stop_the_drives() -> None:
    """A NaN torque-sensor channel: no joint_states for that sample, non_finite_sensor
    trip naming the channel, the sample answered with zero, enable refused until a good
    sample."""
    with InProcessRos() as ros:
        h = DriveIoProbe(ros)
        h.lockstep(3)
        n_js, n_dc = len(h.js), len(h.dc)
        counts, volts = raw_of()
        volts[2] = float("nan")
        stamp = publish_raw(h, counts, volts)
        ros.wait_for(lambda: len(h.dc) > n_dc, 5.0, "the zero answer to the NaN sample")
        assert to_nanoseconds(h.dc.last.header.stamp) == stamp
        assert np.all(np.asarray(h.dc.last.effort) == 0)
        ros.spin_some(20)
        assert len(h.js) == n_js, "a NaN sample reached joint_states"
        trip = h.node.supervisor.trip
        assert trip is not None and trip.name == "non_finite_sensor" and trip.index == 2
        assert "tau_L_q3" in trip.detail
        assert not h.call("enable").success
        h.sample()
        assert h.call("enable").success


def test_frozen_torque_channel_trips_after_frozen_samples() -> None:
    """Noisy torque channels, one held bit-identical from sample s0: joint_states carry
    it until the N-th repeat, whose sample is not published and trips sensor_frozen."""
    with InProcessRos() as ros:
        n = 5
        h = DriveIoProbe(ros, [Parameter("frozen_samples", value=n)])
        rng = np.random.default_rng(7)
        counts, volts0 = raw_of()
        for i in range(10):
            v = volts0 + rng.normal(0.0, 0.002, 4)
            nj = len(h.js)
            stamp = publish_raw(h, counts, v)
            ros.wait_for(lambda nj=nj: len(h.js) > nj, 5.0, f"joint_states of sample {i}")
            h.command(np.zeros(4), stamp)
        stuck = float(volts0[1] + 0.01)
        for i in range(n + 1):
            v = volts0 + rng.normal(0.0, 0.002, 4)
            v[1] = stuck
            nj, nd = len(h.js), len(h.dc)
            stamp = publish_raw(h, counts, v)
            if i < n:
                ros.wait_for(lambda nj=nj: len(h.js) > nj, 5.0, f"joint_states {i}")
                h.command(np.zeros(4), stamp)
            else:
                ros.wait_for(lambda nd=nd: len(h.dc) > nd, 5.0, "the zero answer")
                ros.spin_some(20)
                assert len(h.js) == nj, "the frozen sample was published"
        trip = h.node.supervisor.trip
        assert trip is not None and trip.name == "sensor_frozen" and trip.index == 1
        assert trip.value == stuck
        assert not h.node.supervisor.enabled


def test_a_stamp_that_does_not_advance_trips_sensor_stale() -> None:
    """A raw sample repeating the previous stamp is not published and trips sensor_stale."""
    with InProcessRos() as ros:
        h = DriveIoProbe(ros)
        h.lockstep(3)
        n_js = len(h.js)
        counts, volts = raw_of()
        publish_raw(h, counts, volts, k=h.k - 1)
        ros.wait_for(lambda: h.node.supervisor.state is DriveState.TRIPPED, 5.0,
                     "the sensor_stale trip")
        assert h.node.supervisor.trip.name == "sensor_stale"  # type: ignore[union-attr]
        assert len(h.js) == n_js and h.node.bad_stamps == 1


def test_soft_wall_limits_the_command_near_a_range_end() -> None:
    """q3 at half the soft-wall width before q_max: a positive i_r on q3 is halved on
    hw/drive_command, a negative one passes."""
    with InProcessRos() as ros:
        h = DriveIoProbe(ros)
        q = Q.copy()
        q[2] = RIG.joints.q_max[2] - 0.5 * RIG.joints.soft_wall
        h.command([1.0, 1.0, 4.0, 1.0], h.sample(q))
        np.testing.assert_allclose(h.dc.last.effort, [1.0, 1.0, 2.0, 1.0], atol=0.01)
        h.command([1.0, 1.0, -4.0, 1.0], h.sample(q))
        np.testing.assert_allclose(h.dc.last.effort, [1.0, 1.0, -4.0, 1.0])


def test_after_an_enable_the_first_samples_are_answered_with_zero() -> None:
    """After ~/enable the next enable_settle_periods samples are answered with zero at
    once and a command answering one of them is ignored (it may have been computed
    before the controller saw the enable edge and re-initialised); the next passes."""
    with InProcessRos() as ros:
        h = DriveIoProbe(ros, [Parameter("enable_settle_periods", value=3)])
        h.lockstep(2)
        assert h.call("emergency_stop").success
        assert h.call("enable").success
        stamps = []
        for _ in range(3):
            n = len(h.dc)
            stamps.append(h.sample())
            ros.wait_for(lambda n=n: len(h.dc) > n, 5.0, "a settling zero answer")
            assert np.all(np.asarray(h.dc.last.effort) == 0)
        h.command([4.0, 4.0, 4.0, 4.0], stamps[-1], expect_answer=False)
        assert h.node.settle_ignored == 1 and np.all(np.asarray(h.dc.last.effort) == 0)
        h.lockstep(1, i_r=(2.0, 0.0, 0.0, 0.0))
        assert h.dc.last.effort[0] == 2.0 and h.node.supervisor.running
