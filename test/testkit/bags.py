"""A recorded bag as the loop's signals, by lockstep tick (stamp // t_s)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from exo4_description import topics
from testkit.rig import RIG

__all__ = ["SIGNALS", "bag_signals", "by_tick", "read_bag"]

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)

Field = Callable[[Any], Any]


def _force(m: Any) -> tuple[float, float, float]:
    return (m.wrench.force.x, m.wrench.force.y, m.wrench.force.z)


# signal (the name of exo4_sim.experiments.closed_loop.Recording's array) -> (topic, field)
SIGNALS: dict[str, tuple[str, Field]] = {
    "q": (topics.JOINT_STATES, lambda m: m.position),
    "dq": (topics.JOINT_STATES, lambda m: m.velocity),
    "tau_L": (topics.JOINT_STATES, lambda m: m.effort),
    "f_e_la": (topics.LOWER_ARM_FORCE, _force),
    "f_e_ua": (topics.UPPER_ARM_FORCE, _force),
    "i_r_cmd": (topics.CURRENT_COMMAND, lambda m: m.effort),
    "i_r": (topics.DRIVE_COMMAND, lambda m: m.effort),
    "q_r_next": (topics.JOINT_REFERENCE, lambda m: m.points[0].positions),
    "x_hat_h_la": (topics.HUMAN_POSITION_ESTIMATE, lambda m: (m.point.x, m.point.y, m.point.z)),
}


def read_bag(bag: Path) -> dict[str, list[tuple[int, Any]]]:
    """topic -> [(header stamp ns or bag time, message)] for every topic of the bag."""
    out: dict[str, list[tuple[int, Any]]] = {}
    with Reader(bag) as reader:
        for conn, t, raw in reader.messages():
            msg = TYPESTORE.deserialize_cdr(raw, conn.msgtype)
            header = getattr(msg, "header", None)
            stamp = t if header is None else header.stamp.sec * 10**9 + header.stamp.nanosec
            out.setdefault(conn.topic, []).append((stamp, msg))
    return out


def by_tick(msgs: list[tuple[int, Any]], field: Field) -> dict[int, np.ndarray]:
    """tick index (stamp / t_s) -> the field's values."""
    t_s_ns = int(round(RIG.t_s * 1e9))
    return {stamp // t_s_ns: np.asarray(field(m), dtype=np.float64) for stamp, m in msgs}


def bag_signals(msgs: Mapping[str, list[tuple[int, Any]]], namespace: str,
                names: tuple[str, ...] = tuple(SIGNALS)) -> dict[str, dict[int, np.ndarray]]:
    """signal -> {tick: values} of a read_bag result, for the SIGNALS in `names`."""
    out = {}
    for name in names:
        topic, field = SIGNALS[name]
        out[name] = by_tick(msgs[f"{namespace}/{topic}"], field)
    return out
