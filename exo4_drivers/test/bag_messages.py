"""Serialized test messages for the bag tests (exo4_drivers.bagio); no ROS needed."""

from __future__ import annotations

import numpy as np

from exo4_drivers import bagio

__all__ = ["JS", "PS", "TS", "joint_state", "point"]

TS = bagio.jazzy_typestore()
JS = "sensor_msgs/msg/JointState"
PS = "geometry_msgs/msg/PointStamped"


def joint_state(k: int) -> bytes:
    """A serialized JointState whose positions encode k (so the read-back can be checked)."""
    T, H = TS.types["builtin_interfaces/msg/Time"], TS.types["std_msgs/msg/Header"]
    msg = TS.types[JS](header=H(stamp=T(sec=k // 1000, nanosec=(k % 1000) * 1_000_000),
                                frame_id=""),
                       name=["q1", "q2", "q3", "q4"], position=np.arange(4.0) + k,
                       velocity=np.zeros(4), effort=np.zeros(4))
    return bytes(TS.serialize_cdr(msg, JS))


def point(k: int) -> bytes:
    """A serialized PointStamped at (k, 0, -k), stamped k ns."""
    T, H = TS.types["builtin_interfaces/msg/Time"], TS.types["std_msgs/msg/Header"]
    P = TS.types["geometry_msgs/msg/Point"]
    msg = TS.types[PS](header=H(stamp=T(sec=0, nanosec=k), frame_id="base"),
                       point=P(x=float(k), y=0.0, z=-float(k)))
    return bytes(TS.serialize_cdr(msg, PS))
