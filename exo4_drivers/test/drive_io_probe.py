"""A drive_io node in a test's Context with a probe around it (hw/joint_raw in,
current_command in, joint_states and hw/drive_command out), for the layer-2 tests."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from exo4_description.ros.qos import DIAGNOSTICS_QOS, LATCHED_QOS, LOOP_QOS, STOP_EVENT_QOS
from exo4_description.ros.stamps import set_stamp_ns, to_nanoseconds
from exo4_description.ros.testing import InProcessRos, MessageLog
from exo4_drivers.drive_io_node import DriveIo
from exo4_drivers.encoders import counts_from_q_m
from exo4_drivers.torque_sensing import TorqueCalibration, volts_from_tau
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, String
from std_srvs.srv import Trigger
from testkit.rig import RIG

from exo4_description import topics

__all__ = ["NAMES", "Q", "T0", "TAU", "DriveIoProbe"]

NAMES = ["q1", "q2", "q3", "q4"]
Q = np.radians([60.0, 300.0, 40.0, 80.0])          # D-H, inside Table C4
TAU = np.array([1.5, -6.0, 3.0, 0.25])              # Nm
T0 = 1_000_000_000                                  # ns, first stamp


class DriveIoProbe:
    """A drive_io node and a probe node playing the rig (hw/joint_raw) and the controller
    (current_command; with hosted `controllers`, drive_io does not listen to it)."""

    def __init__(self, ros: InProcessRos, overrides: list[Parameter] | None = None, *,
                 controllers: Sequence[Any] | None = None) -> None:
        self.ros = ros
        hosted = {} if controllers is None else {"controllers": list(controllers)}
        self.node = ros.add(DriveIo(context=ros.context, namespace=ros.namespace,
                                    parameter_overrides=overrides or [], **hosted))
        p = self.probe = ros.node("probe")
        self.raw = p.create_publisher(JointState, topics.JOINT_RAW, LOOP_QOS)
        # With hosted controllers nothing publishes current_command (a test checks that).
        self.cmd = (None if controllers else
                    p.create_publisher(JointState, topics.CURRENT_COMMAND, LOOP_QOS))
        self.estop = p.create_publisher(Bool, topics.EMERGENCY_STOP, LATCHED_QOS)
        self.pstop = p.create_publisher(String, topics.PROTECTIVE_STOP, STOP_EVENT_QOS)
        self.interlock = p.create_publisher(String, topics.ENABLE_INTERLOCK, STOP_EVENT_QOS)
        self.js = MessageLog(p, JointState, topics.JOINT_STATES)
        self.dc = MessageLog(p, JointState, topics.DRIVE_COMMAND)
        self.enable_log = MessageLog(p, Bool, topics.DRIVE_ENABLE, qos=LATCHED_QOS)
        self.diag = MessageLog(p, DiagnosticArray, topics.DIAGNOSTICS, qos=DIAGNOSTICS_QOS)
        self.k = 0
        inputs = [self.raw, self.estop, self.pstop, self.interlock]
        if self.cmd is not None:
            inputs.append(self.cmd)
        ros.wait_for(lambda: all(x.get_subscription_count() > 0 for x in inputs)
                     and self.js.subscription.get_publisher_count() > 0
                     and self.dc.subscription.get_publisher_count() > 0,
                     10.0, "discovery between the probe and drive_io")

    def sample(self, q: np.ndarray = Q, tau: np.ndarray = TAU, *, wait: bool = True) -> int:
        """Publish raw sample k (stamp T0 + k ms); wait for its joint_states."""
        cal = TorqueCalibration.from_rig(RIG)
        m = JointState()
        m.name = NAMES
        set_stamp_ns(m.header.stamp, T0 + self.k * 1_000_000)
        m.position = counts_from_q_m(q - RIG.q_0, RIG.joints.counts_per_rad).tolist()
        m.effort = volts_from_tau(tau, cal).tolist()
        n = len(self.js)
        self.raw.publish(m)
        self.k += 1
        if wait:
            self.ros.wait_for(lambda: len(self.js) > n, 5.0,
                              f"joint_states for sample {self.k - 1}")
        return T0 + (self.k - 1) * 1_000_000

    def command(self, i_r: Any, stamp_ns: int, *, expect_answer: bool = True) -> None:
        m = JointState()
        set_stamp_ns(m.header.stamp, stamp_ns)
        m.effort = [float(v) for v in i_r]
        n = len(self.dc)
        assert self.cmd is not None, "drive_io hosts its controllers: no current_command"
        self.cmd.publish(m)
        if expect_answer:
            self.ros.wait_for(lambda: len(self.dc) > n, 5.0, "hw/drive_command")
        else:
            self.ros.spin_some(20)

    def call(self, service: str) -> Trigger.Response:
        client = self.probe.create_client(Trigger, f"drive_io/{service}")
        self.ros.wait_for(client.service_is_ready, 10.0, f"service drive_io/{service}")
        future = client.call_async(Trigger.Request())
        self.ros.wait_for(future.done, 10.0, f"answer of drive_io/{service}")
        return future.result()  # type: ignore[return-value]

    def settle(self) -> None:
        """The samples after an enable that drive_io answers with zero on its own."""
        for _ in range(self.node.params.enable_settle_periods):
            n = len(self.dc)
            stamp = self.sample()
            self.ros.wait_for(lambda n=n: len(self.dc) > n, 5.0, "a settling zero answer")
            assert to_nanoseconds(self.dc.last.header.stamp) == stamp
            assert np.all(np.asarray(self.dc.last.effort) == 0)

    def lockstep(self, n: int, i_r: Any = (1.0, 2.0, 3.0, 4.0)) -> None:
        for _ in range(n):
            self.command(i_r, self.sample())
