"""The raw rclpy floor's responder, and a stand-in current_loop for decomposing the loop.

- `--role floor`: takes hw/joint_raw and at once publishes hw/drive_command with the
  same stamp (names q1..q4, 4 efforts): the smallest thing that can answer the timing
  plant, i.e. one JointState out and the echo back between two processes, with the
  same executor, QoS and message sizes as the exo4 loop.
- `--role current_loop`: takes joint_states and publishes current_command with the same
  stamp, no computation: drive_io + this stand-in isolate what drive_io and the extra
  DDS hops cost, without the control law.

The answer carries i_r = 1 mV on every joint (non-zero, so the timing plant can tell a
real answer from drive_io's zero stop-path answer).  Pre-built messages, no logging in
the path.  Runs until SIGINT/SIGTERM.
"""

from __future__ import annotations

import argparse
import sys

import rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState
from transport_options import EXECUTORS, QOS_CHOICES, make_executor, qos_profile, spin_executor

from exo4_description import topics

__all__ = ["Echo", "main"]

_ROLES = {"floor": (topics.JOINT_RAW, topics.DRIVE_COMMAND),
          "current_loop": (topics.JOINT_STATES, topics.CURRENT_COMMAND)}
_NAMES = ["q1", "q2", "q3", "q4"]


class Echo(Node):
    """Answers each message on `source` with a stamped JointState on `sink`."""

    def __init__(self, role: str, qos_kind: str) -> None:
        super().__init__(f"echo_{role}")
        source, sink = _ROLES[role]
        qos = qos_profile(qos_kind)
        self.out = JointState()
        self.out.name = list(_NAMES)
        self.out.effort = [1e-3] * 4
        self.pub = self.create_publisher(JointState, sink, qos)
        self.create_subscription(JointState, source, self._on_msg, qos)
        self.count = 0

    def _on_msg(self, msg: JointState) -> None:
        stamp = self.out.header.stamp
        stamp.sec = msg.header.stamp.sec
        stamp.nanosec = msg.header.stamp.nanosec
        self.pub.publish(self.out)
        self.count += 1


def main(argv: list[str] | None = None) -> int:
    from rclpy.utilities import remove_ros_args
    full = list(sys.argv if argv is None else argv)
    p = argparse.ArgumentParser(prog="echo", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--role", choices=tuple(_ROLES), default="floor")
    p.add_argument("--executor", choices=EXECUTORS, default="events")
    p.add_argument("--qos", choices=QOS_CHOICES, default="loop")
    args = p.parse_args(remove_ros_args(full)[1:])
    rclpy.init(args=full)
    node = Echo(args.role, args.qos)
    executor = make_executor(args.executor, context=node.context)
    executor.add_node(node)
    try:
        spin_executor(executor, node.context.ok)
    except KeyboardInterrupt:
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
