"""`TopicBackend`: the simulated rig's I/O over topics (exo4_description.topics).

in:  hw/joint_raw      sensor_msgs/JointState  position = encoder counts, effort = torque V
in:  hw/support_raw    sensor_msgs/JointState  effort = support force-sensor V (`supports`)
out: hw/drive_command  sensor_msgs/JointState  effort = i_r V, stamp = the sample answered
out: hw/drive_enable   std_msgs/Bool           latched

With `supports`, a joint sample is delivered once the support sample of the same stamp
is in; when the next joint sample comes first, the waiting one goes out without it
(`support_age` > 0: the hosted support_sensing holds its forces and counts it stale).
The virtual rig (exo4_sim's plant) has no hardware e-stop line, so `estop_active()` is
always False; the `emergency_stop` topic is handled by drive_io itself.
"""

from __future__ import annotations

from collections.abc import Callable

import exo4_description.topics as topics
import numpy as np
from exo4_description.ros.qos import LATCHED_QOS, LOOP_QOS, WRITER_QOS
from exo4_description.ros.stamps import set_stamp_ns, to_nanoseconds
from numpy.typing import NDArray
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from exo4_description.config import N_JOINTS

from .backend import HardwareBackend, RawJointSample

__all__ = ["TopicBackend"]

Vec = NDArray[np.float64]
CLOSE_ACK_TIMEOUT = 1.0   # s, at most, for the readers to acknowledge the final disable


class TopicBackend(HardwareBackend):
    """Raw samples from hw/joint_raw; commands to hw/drive_command and hw/drive_enable."""

    name = "topic"
    reads_supports = True

    def __init__(self, node: Node, *, joint_names: tuple[str, ...]) -> None:
        self._node = node
        self._names = list(joint_names)
        self._latest: JointState | None = None
        self._on_sample: Callable[[], None] | None = None
        self.bad_samples = 0           # wrong length or joint names
        self.bad_reason = ""
        # Pre-built: the 1 kHz path only fills numbers and the stamp.
        self._cmd = JointState()
        self._cmd.name = list(joint_names)
        self._cmd.effort = [0.0] * N_JOINTS
        self._enable_msg = Bool()
        self._cmd_pub = node.create_publisher(JointState, topics.DRIVE_COMMAND, WRITER_QOS)
        self._enable_pub = node.create_publisher(Bool, topics.DRIVE_ENABLE, LATCHED_QOS)
        self._sub: Subscription | None = None
        self._support_sub: Subscription | None = None
        self._supports: dict[int, JointState] = {}     # stamp (ns) -> support sample
        self._support_ns = -1                          # newest support stamp
        self._period_ns = 1
        self.unpaired = 0              # joint samples delivered without their support one

    def start(self, on_sample: Callable[[], None], *, supports: bool = False) -> None:
        self._on_sample = on_sample
        if supports:
            t_s = float(self._node.get_parameter("t_s").value)
            self._period_ns = max(1, int(round(t_s * 1e9)))
            self._support_sub = self._node.create_subscription(
                JointState, topics.SUPPORT_RAW, self._support, LOOP_QOS)
        self._sub = self._node.create_subscription(JointState, topics.JOINT_RAW, self._raw,
                                                   LOOP_QOS)

    @property
    def publisher_count(self) -> int:
        """Writers of hw/joint_raw matched by this reader (0 before start)."""
        return 0 if self._sub is None else self._sub.get_publisher_count()

    def _raw(self, msg: JointState) -> None:
        if len(msg.position) != N_JOINTS or len(msg.effort) != N_JOINTS or \
                (msg.name and list(msg.name) != self._names):
            self.bad_samples += 1
            self.bad_reason = (f"expected names {self._names} (or none) with {N_JOINTS} "
                               f"positions and efforts, got names {list(msg.name)}, "
                               f"{len(msg.position)} positions, {len(msg.effort)} efforts")
            return
        if self._support_sub is not None and self._latest is not None:
            self._deliver()               # its support sample never came: out without it
        self._latest = msg
        if self._support_sub is None or to_nanoseconds(msg.header.stamp) in self._supports:
            self._deliver()

    def _support(self, msg: JointState) -> None:
        if len(msg.effort) != 6:
            self.bad_samples += 1
            self.bad_reason = f"hw/support_raw: expected 6 efforts, got {len(msg.effort)}"
            return
        ns = to_nanoseconds(msg.header.stamp)
        self._supports[ns] = msg
        self._support_ns = max(self._support_ns, ns)
        if len(self._supports) > 16:
            del self._supports[min(self._supports)]
        if self._latest is not None and to_nanoseconds(self._latest.header.stamp) == ns:
            self._deliver()

    def _deliver(self) -> None:
        if self._on_sample is not None:
            self._on_sample()

    def read(self) -> RawJointSample | None:
        msg, self._latest = self._latest, None
        if msg is None:
            return None
        ns = to_nanoseconds(msg.header.stamp)
        support, age = None, 0
        if self._support_sub is not None:
            for old in [s for s in self._supports if s < ns]:
                del self._supports[old]
            paired = self._supports.pop(ns, None)
            if paired is None:
                self.unpaired += 1
                age = max(1, (ns - self._support_ns) // self._period_ns)
            else:
                support = np.array(paired.effort, dtype=np.float64)
        return RawJointSample(counts=np.array(msg.position, dtype=np.float64),
                              volts=np.array(msg.effort, dtype=np.float64),
                              stamp_ns=ns, support=support, support_age=age)

    def write(self, i_r: Vec, stamp_ns: int) -> None:
        set_stamp_ns(self._cmd.header.stamp, stamp_ns)
        self._cmd.effort = i_r.tolist()
        self._cmd_pub.publish(self._cmd)

    def _publish_enable(self, on: bool) -> None:
        self._enable_msg.data = on
        self._enable_pub.publish(self._enable_msg)

    def enable(self) -> None:
        self._publish_enable(True)

    def disable(self) -> None:
        self._publish_enable(False)

    def estop_active(self) -> bool:
        return False

    def close(self) -> None:
        self._publish_enable(False)
        # The last word on hw/drive_enable: reach every reader before the writer goes.
        self._enable_pub.wait_for_all_acked(Duration(seconds=CLOSE_ACK_TIMEOUT))
