"""`TopicBackend`: the simulated rig's I/O over topics (exo4_description.topics).

in:  hw/joint_raw      sensor_msgs/JointState  position = encoder counts, effort = torque V
out: hw/drive_command  sensor_msgs/JointState  effort = i_r V, stamp = the sample answered
out: hw/drive_enable   std_msgs/Bool           latched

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
from rclpy.node import Node
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from exo4_description.config import N_JOINTS

from .backend import HardwareBackend, RawJointSample

__all__ = ["TopicBackend"]

Vec = NDArray[np.float64]


class TopicBackend(HardwareBackend):
    """Raw samples from hw/joint_raw; commands to hw/drive_command and hw/drive_enable."""

    name = "topic"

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

    def start(self, on_sample: Callable[[], None]) -> None:
        self._on_sample = on_sample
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
        self._latest = msg
        if self._on_sample is not None:
            self._on_sample()

    def read(self) -> RawJointSample | None:
        msg, self._latest = self._latest, None
        if msg is None:
            return None
        return RawJointSample(counts=np.array(msg.position, dtype=np.float64),
                              volts=np.array(msg.effort, dtype=np.float64),
                              stamp_ns=to_nanoseconds(msg.header.stamp))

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
