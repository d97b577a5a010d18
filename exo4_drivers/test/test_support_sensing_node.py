"""Layer 2: the support_sensing node in its own Context - raw volts in, WrenchStamped per
support out (frame, stamp, force), tare services, protective stop, parameters."""

from __future__ import annotations

import numpy as np
import pytest
from exo4_description.ros.qos import LOOP_QOS, STOP_EVENT_QOS
from exo4_description.ros.stamps import set_stamp_ns, to_nanoseconds
from exo4_description.ros.testing import InProcessRos, MessageLog
from exo4_drivers.force_sensing import ForceCalibration, volts_from_force
from exo4_drivers.support_sensing_node import SupportSensing
from geometry_msgs.msg import WrenchStamped
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from testkit.rig import RIG

from exo4_description import topics

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]

CAL_UA = ForceCalibration.from_support(RIG.upper_arm)
CAL_LA = ForceCalibration.from_support(RIG.lower_arm)


class Harness:
    def __init__(self, ros: InProcessRos, overrides: list[Parameter] | None = None) -> None:
        self.ros = ros
        self.node = ros.add(SupportSensing(context=ros.context, namespace=ros.namespace,
                                           parameter_overrides=overrides or []))
        p = self.probe = ros.node("probe")
        self.raw = p.create_publisher(JointState, topics.SUPPORT_RAW, LOOP_QOS)
        self.ua = MessageLog(p, WrenchStamped, topics.UPPER_ARM_FORCE)
        self.la = MessageLog(p, WrenchStamped, topics.LOWER_ARM_FORCE)
        self.stops = MessageLog(p, String, topics.PROTECTIVE_STOP, qos=STOP_EVENT_QOS)
        self.interlocks = MessageLog(p, String, topics.ENABLE_INTERLOCK, qos=STOP_EVENT_QOS)
        self.k = 0
        ros.wait_for(lambda: self.raw.get_subscription_count() > 0
                     and self.ua.subscription.get_publisher_count() > 0
                     and self.la.subscription.get_publisher_count() > 0
                     and self.stops.subscription.get_publisher_count() > 0
                     and self.interlocks.subscription.get_publisher_count() > 0,
                     10.0, "discovery between the probe and support_sensing")

    def sample_volts(self, v: np.ndarray) -> int:
        m = JointState()
        m.name = list(topics.SUPPORT_CHANNELS)
        stamp = 5_000_000_000 + self.k * 1_000_000
        set_stamp_ns(m.header.stamp, stamp)
        m.effort = [float(x) for x in v]
        n = len(self.la)
        self.raw.publish(m)
        self.k += 1
        self.ros.wait_for(lambda: len(self.la) > n, 5.0, f"forces for sample {self.k - 1}")
        return stamp

    def sample(self, f_ua: np.ndarray, f_la: np.ndarray, bias: np.ndarray | None = None) -> int:
        v = np.concatenate([volts_from_force(f_ua, CAL_UA), volts_from_force(f_la, CAL_LA)])
        return self.sample_volts(v if bias is None else v + bias)

    def call(self, service: str) -> Trigger.Response:
        client = self.probe.create_client(Trigger, f"support_sensing/{service}")
        self.ros.wait_for(client.service_is_ready, 10.0, f"service {service}")
        future = client.call_async(Trigger.Request())
        self.ros.wait_for(future.done, 10.0, f"answer of {service}")
        return future.result()  # type: ignore[return-value]


def force_of(msg: WrenchStamped) -> np.ndarray:
    return np.array([msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z])


def test_forces_per_support_with_frame_and_stamp() -> None:
    """Each support's force comes out in its own frame, with the raw stamp, torque zero."""
    with InProcessRos() as ros:
        h = Harness(ros)
        f_ua, f_la = np.array([1.0, -2.0, 3.0]), np.array([-10.0, 20.0, 5.5])
        stamp = h.sample(f_ua, f_la)
        ua, la = h.ua.last, h.la.last
        assert ua.header.frame_id == "upper_arm_support"
        assert la.header.frame_id == "lower_arm_support"
        assert to_nanoseconds(ua.header.stamp) == stamp == to_nanoseconds(la.header.stamp)
        np.testing.assert_allclose(force_of(ua), f_ua, atol=1e-9)
        np.testing.assert_allclose(force_of(la), f_la, atol=1e-9)
        assert (la.wrench.torque.x, la.wrench.torque.y, la.wrench.torque.z) == (0.0, 0.0, 0.0)


def test_tare_upper_arm_only() -> None:
    """~/tare_upper_arm zeroes the upper arm's bias, sets its offset parameter, and leaves
    the lower arm alone."""
    with InProcessRos() as ros:
        h = Harness(ros, [Parameter("tare_window", value=5)])
        bias = np.array([0.2, -0.1, 0.05, 0.3, 0.3, 0.3])
        for _ in range(5):
            h.sample(np.zeros(3), np.zeros(3), bias)
        assert np.linalg.norm(force_of(h.ua.last)) > 4.0
        response = h.call("tare_upper_arm")
        assert response.success and "upper_arm offsets now" in response.message
        np.testing.assert_allclose(h.node.get_parameter("upper_arm.force_offset").value,
                                   bias[:3], atol=1e-12)
        h.sample(np.zeros(3), np.zeros(3), bias)
        np.testing.assert_allclose(force_of(h.ua.last), np.zeros(3), atol=1e-9)
        np.testing.assert_allclose(force_of(h.la.last), CAL_LA.gain * bias[3:], atol=1e-9)


def test_tare_before_any_sample_fails_with_a_reason() -> None:
    """A tare with no readings is refused, saying why."""
    with InProcessRos() as ros:
        h = Harness(ros)
        response = h.call("tare_lower_arm")
        assert not response.success and "before the first sample" in response.message


def test_protective_stop_over_the_limit_and_repeats() -> None:
    """|f_la| > 160 N for limit_samples samples publishes 'lower_arm_force: ...' on
    protective_stop, repeated every trip_republish_periods while it lasts."""
    with InProcessRos() as ros:
        h = Harness(ros, [Parameter("limit_samples", value=2),
                          Parameter("trip_republish_periods", value=3)])
        over = np.array([0.0, 120.0, 120.0])                # 169.7 N > 160 N
        h.sample(np.zeros(3), over)
        h.ros.spin_some(5)
        assert len(h.stops) == 0                            # one sample is not enough
        for _ in range(7):
            h.sample(np.zeros(3), over)
        ros.wait_for(lambda: len(h.stops) >= 3, 5.0, "three protective stops")
        assert h.stops.messages[0].data.startswith("lower_arm_force: 169.706 N")
        assert len(h.stops) == 3                            # samples 1, 4, 7
        # the upper arm at 149 N stays quiet
        for _ in range(3):
            h.sample(np.array([149.0, 0.0, 0.0]), np.zeros(3))
        h.ros.spin_some(5)
        assert all("upper_arm" not in m.data for m in h.stops.messages)


def test_enable_interlock_while_a_support_deflects_fast() -> None:
    """A support deflecting faster than settle_speed (over settle_window samples) gives
    '<support>_support_moving: <speed> m/s' on enable_interlock, repeated every
    trip_republish_periods while it lasts; a support at rest gives none, and no
    protective stop goes out."""
    with InProcessRos() as ros:
        h = Harness(ros, [Parameter("settle_window", value=3),
                          Parameter("trip_republish_periods", value=4)])
        k_la = float(RIG.lower_arm.k_s[0])
        f0 = np.array([5.0, 0.0, 0.0])
        for _ in range(6):
            h.sample(np.zeros(3), f0)
        step = np.array([k_la * 0.1 * RIG.t_s, 0.0, 0.0])    # 0.1 m/s
        for i in range(1, 10):
            h.sample(np.zeros(3), f0 + i * step)
        ros.wait_for(lambda: len(h.interlocks) >= 3, 5.0, "three enable interlocks")
        # ramp samples 1, 5, 9: the mean speed over the window, 1/3 of it at the first
        speeds = [m.data.split(" m/s")[0] for m in h.interlocks.messages]
        assert speeds == [f"lower_arm_support_moving: {v}" for v in ("0.0333", "0.1", "0.1")]
        for _ in range(6):
            h.sample(np.zeros(3), f0 + 9 * step)
        h.ros.spin_some(5)
        assert len(h.interlocks) == 3 and len(h.stops) == 0


def test_bad_samples_are_not_published() -> None:
    """NaN volts and wrong channel counts are counted, not turned into forces."""
    with InProcessRos() as ros:
        h = Harness(ros)
        h.sample(np.zeros(3), np.zeros(3))
        n = len(h.la)
        m = JointState()
        set_stamp_ns(m.header.stamp, 9_000_000_000)
        m.effort = [0.0, float("nan"), 0.0, 0.0, 0.0, 0.0]
        h.raw.publish(m)
        m2 = JointState()
        set_stamp_ns(m2.header.stamp, 9_001_000_000)
        m2.effort = [0.0] * 5
        h.raw.publish(m2)
        ros.wait_for(lambda: h.node.non_finite_samples == 1 and h.node.bad_samples == 1,
                     5.0, "both bad samples counted")
        assert len(h.la) == n


def test_bad_parameters_are_refused_with_a_reason() -> None:
    """Gains are read-only, offsets need 3 finite values in +/-10 V, limits are ranged,
    and limit_samples * t_s must stay under 0.1 s; the old values are kept."""
    with InProcessRos() as ros:
        h = Harness(ros)
        node = h.node
        cases = [
            (Parameter("upper_arm.force_gain", value=[1.0, 1.0, 1.0]), "read-only"),
            (Parameter("lower_arm.force_offset", value=[0.0, 0.0]), "exactly 3"),
            (Parameter("lower_arm.force_offset", value=[0.0, float("nan"), 0.0]), "finite"),
            (Parameter("lower_arm.force_offset", value=[0.0, 11.0, 0.0]), "outside"),
            (Parameter("upper_arm.force_limit", value=-5.0), "out of range"),
            (Parameter("limit_samples", value=500), "within 0.1 s"),
        ]
        for param, words in cases:
            result = node.set_parameters([param])[0]
            assert not result.successful and words in result.reason, (param.name, result.reason)
        assert node.params.lower_arm.limit == 160.0 and node.params.upper_arm.limit == 150.0
        assert node.params.upper_arm.limit_samples == 1
        assert node.set_parameters([Parameter("upper_arm.force_limit", value=120.0)])[0].successful
        assert node.sensor("upper_arm").params.limit == 120.0


# --- issue 6: sensor checks ------------------------------------------------------------
def test_nan_force_volts_are_not_published_and_raise_a_protective_stop() -> None:
    """A NaN on la_y: no force message for that sample, and 'non_finite_sensor' naming
    la_y on protective_stop at once."""
    with InProcessRos() as ros:
        h = Harness(ros)
        h.sample(np.zeros(3), np.zeros(3))
        n = len(h.la)
        v = np.zeros(6)
        v[4] = float("nan")
        m = JointState()
        m.name = list(topics.SUPPORT_CHANNELS)
        set_stamp_ns(m.header.stamp, 5_000_000_000 + h.k * 1_000_000)
        m.effort = v.tolist()
        h.k += 1
        h.raw.publish(m)
        ros.wait_for(lambda: len(h.stops) > 0, 5.0, "the protective stop")
        assert h.stops.last.data.startswith("non_finite_sensor: nan V")
        assert "la_y" in h.stops.last.data
        ros.spin_some(10)
        assert len(h.la) == n and h.node.non_finite_samples == 1


def test_frozen_force_channel_raises_sensor_frozen() -> None:
    """Noisy force channels with ua_z stuck: sensor_frozen after frozen_samples repeats."""
    with InProcessRos() as ros:
        n = 4
        h = Harness(ros, [Parameter("frozen_samples", value=n)])
        rng = np.random.default_rng(8)
        for _ in range(5):
            h.sample_volts(rng.normal(0.0, 0.005, 6))
        for _ in range(n):
            v = rng.normal(0.0, 0.005, 6)
            v[2] = 0.25
            h.sample_volts(v)
        assert len(h.stops) == 0
        v = rng.normal(0.0, 0.005, 6)
        v[2] = 0.25
        m = JointState()
        m.name = list(topics.SUPPORT_CHANNELS)
        set_stamp_ns(m.header.stamp, 5_000_000_000 + h.k * 1_000_000)
        m.effort = v.tolist()
        h.raw.publish(m)
        ros.wait_for(lambda: len(h.stops) > 0, 5.0, "the sensor_frozen protective stop")
        assert h.stops.last.data.startswith("sensor_frozen: 0.25 V") and "ua_z" in \
            h.stops.last.data


def test_support_samples_lagging_behind_joint_states_raise_sensor_stale() -> None:
    """joint_states more than stale_periods ahead of the newest hw/support_raw sample
    raise sensor_stale; within the limit nothing is sent."""
    with InProcessRos() as ros:
        h = Harness(ros, [Parameter("stale_periods", value=5)])
        stamp = h.sample(np.zeros(3), np.zeros(3))
        js_pub = h.probe.create_publisher(JointState, topics.JOINT_STATES, LOOP_QOS)
        ros.wait_for(lambda: js_pub.get_subscription_count() > 0, 10.0,
                     "support_sensing subscribed to joint_states")
        for lag in (1, 3, 5):
            m = JointState()
            set_stamp_ns(m.header.stamp, stamp + lag * 1_000_000)
            js_pub.publish(m)
        ros.spin_some(20)
        assert len(h.stops) == 0
        m = JointState()
        set_stamp_ns(m.header.stamp, stamp + 6 * 1_000_000)
        js_pub.publish(m)
        ros.wait_for(lambda: len(h.stops) > 0, 5.0, "the sensor_stale protective stop")
        assert h.stops.last.data.startswith("sensor_stale: 6 periods")
