"""The executor and QoS variants the bench's own processes can use (the nodes use theirs).

- executor "events": `rclpy.experimental.EventsExecutor`, spun with a finite timeout, as
  every exo4 node does (exo4_description.ros.spin); "single": SingleThreadedExecutor.
  MultiThreadedExecutor is not offered: it collapses to a few callbacks per second here.
- qos "loop": exo4's LOOP_QOS (reliable, keep-last 5, volatile), what the nodes use;
  "best_effort": best effort, keep-last 1 (the earlier floor measurements).
"""

from __future__ import annotations

from collections.abc import Callable

from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["EXECUTORS", "QOS_CHOICES", "make_executor", "qos_profile", "spin_executor"]

EXECUTORS = ("events", "single")
QOS_CHOICES = ("loop", "best_effort")
_SPIN_TIMEOUT = 0.1   # s; a ready callback runs at once, this only bounds shutdown latency


def make_executor(kind: str, *, context: Context | None = None) -> Executor:
    if kind == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"executor: expected one of {EXECUTORS}, got {kind!r}")


def qos_profile(kind: str) -> QoSProfile:
    if kind == "loop":
        from exo4_description.ros.qos import LOOP_QOS
        return LOOP_QOS
    if kind == "best_effort":
        return QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                          history=HistoryPolicy.KEEP_LAST, depth=1,
                          durability=DurabilityPolicy.VOLATILE)
    raise ValueError(f"qos: expected one of {QOS_CHOICES}, got {kind!r}")


def spin_executor(executor: Executor, ok: Callable[[], bool]) -> None:
    """spin_once with a finite timeout while ok(); SIGTERM/shutdown end it quietly."""
    try:
        while ok():
            executor.spin_once(timeout_sec=_SPIN_TIMEOUT)
    except ExternalShutdownException:
        pass
