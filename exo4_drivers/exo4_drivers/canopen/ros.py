"""The canopen backend inside drive_io: its node's guard condition, hw/support_raw, logs.

drive_io publishes the CiA 401 module's six support force channels on hw/support_raw
(sensor_msgs/JointState, names topics.SUPPORT_CHANNELS, effort = V, the joint sample's
stamp), the same contract as the simulated rig's, so support_sensing is unchanged; each
support sample goes out just before its joint sample is processed.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from exo4_description.ros.qos import WRITER_QOS
from exo4_description.ros.stamps import set_stamp_ns
from numpy.typing import NDArray
from rclpy.node import Node
from sensor_msgs.msg import JointState

from exo4_description import topics

from .backend import CanopenBackend
from .config import CanopenConfig, load_canopen_config

__all__ = ["make_canopen_backend"]


def make_canopen_backend(node: Node, joint_names: tuple[str, ...], *, t_s: float,
                         config: CanopenConfig | str | Path | None = None,
                         mode: str = "free_running",
                         sync_gate: Callable[[int], bool] | None = None) -> CanopenBackend:
    """A CanopenBackend whose samples wake `node`'s executor (guard condition)."""
    cfg = config if isinstance(config, CanopenConfig) else load_canopen_config(
        config or None, joint_names=joint_names)
    msg = JointState()
    msg.name = list(topics.SUPPORT_CHANNELS)
    pub = node.create_publisher(JointState, topics.SUPPORT_RAW, WRITER_QOS)

    def on_support(volts: NDArray[np.float64], stamp_ns: int) -> None:
        set_stamp_ns(msg.header.stamp, stamp_ns)
        msg.effort = volts.tolist()
        pub.publish(msg)

    logger = node.get_logger()

    def log(line: str) -> None:
        (logger.error if "disabled" in line or "no TPDO" in line else logger.info)(line)

    return CanopenBackend(cfg, t_s=t_s, joint_names=joint_names, mode=mode, log=log,
                          on_support=on_support, sync_gate=sync_gate,
                          wakeup=lambda cb: node.create_guard_condition(cb).trigger)
