"""The canopen backend inside drive_io: its executor, hw/support_raw, its log lines.

drive_io publishes the CiA 401 module's six support force channels on hw/support_raw
(sensor_msgs/JointState, names topics.SUPPORT_CHANNELS, effort = V, the joint sample's
stamp), the same contract as the simulated rig's, so support_sensing is unchanged; each
support sample goes out just before its joint sample is processed.  Like the topic
backend it publishes hw/drive_enable (latched; the controllers re-initialise on its edge)
and hw/drive_command (i_r as written, for the bags).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from exo4_description.ros.qos import LATCHED_QOS, WRITER_QOS
from exo4_description.ros.stamps import set_stamp_ns
from numpy.typing import NDArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from exo4_description import topics

from .backend import CanopenBackend
from .config import CanopenConfig, load_canopen_config

__all__ = ["make_canopen_backend"]


def make_canopen_backend(node: Node, joint_names: tuple[str, ...], *, t_s: float,
                         config: CanopenConfig | str | Path | None = None,
                         mode: str = "free_running",
                         sync_gate: Callable[[int], bool] | None = None,
                         before_sample: Callable[[int], None] | None = None) -> CanopenBackend:
    """A CanopenBackend whose samples run drive_io's on_sample on `node`'s executor.

    before_sample(stamp_ns) runs before each sample's hw/support_raw goes out (the
    simulated rig publishes its /clock there).
    """
    cfg = config if isinstance(config, CanopenConfig) else load_canopen_config(
        config or None, joint_names=joint_names)
    msg = JointState()
    msg.name = list(topics.SUPPORT_CHANNELS)
    pub = node.create_publisher(JointState, topics.SUPPORT_RAW, WRITER_QOS)

    def on_support(volts: NDArray[np.float64], stamp_ns: int) -> None:
        if before_sample is not None:
            before_sample(stamp_ns)
        set_stamp_ns(msg.header.stamp, stamp_ns)
        msg.effort = volts.tolist()
        pub.publish(msg)

    enable_msg = Bool()
    enable_pub = node.create_publisher(Bool, topics.DRIVE_ENABLE, LATCHED_QOS)
    cmd = JointState()
    cmd.name = list(joint_names)
    cmd_pub = node.create_publisher(JointState, topics.DRIVE_COMMAND, WRITER_QOS)

    def on_enable(on: bool) -> None:
        enable_msg.data = on
        enable_pub.publish(enable_msg)

    def on_write(i_r: NDArray[np.float64], stamp_ns: int) -> None:
        set_stamp_ns(cmd.header.stamp, stamp_ns)
        cmd.effort = i_r.tolist()
        cmd_pub.publish(cmd)

    logger = node.get_logger()

    def log(line: str) -> None:
        # Two call sites: rclpy refuses one call site logging at two severities.
        if "disabled" in line or "no TPDO" in line:
            logger.error(line)
        else:
            logger.info(line)

    def wakeup(callback: Callable[[], None]) -> Callable[[], None]:
        # The bus's receive thread hands the sample to the executor's thread.  A task, not
        # a guard condition: the EventsExecutor has no guard conditions (rclpy 7.1.6).
        def wake() -> None:
            executor = node.executor
            if executor is not None:          # not spinning yet: nobody to hand it to
                executor.create_task(callback)
        return wake

    return CanopenBackend(cfg, t_s=t_s, joint_names=joint_names, mode=mode, log=log,
                          on_support=on_support, sync_gate=sync_gate, wakeup=wakeup,
                          on_enable=on_enable, on_write=on_write)
