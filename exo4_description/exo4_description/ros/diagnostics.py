"""A node's health on `/diagnostics` (diagnostic_msgs/DiagnosticArray) at ~1-2 Hz.

Each node gives a `report()` callable returning one `Health` (or several, keyed by a
component name); `DiagnosticsPublisher` calls it on a timer and publishes one
DiagnosticStatus per component, named "<node name>: <component>", hardware_id = the
robot namespace (e.g. "/exo4"), with the key/values as strings.

The timer runs on the steady clock, not ROS time: in lockstep the sim clock advances only
as fast as the plant steps (and stops when it pauses), but a stalled node is exactly when
the operator needs its diagnostics.  The message stamp is the node's (possibly sim) time.
Nothing here runs in the 1 kHz path.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from types import MappingProxyType
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from ..errors import ConfigError
from ..topics import DIAGNOSTICS
from .qos import DIAGNOSTICS_QOS

__all__ = ["Level", "Health", "DiagnosticsPublisher", "format_value", "DEFAULT_PERIOD"]

DEFAULT_PERIOD = 0.5  # s, 2 Hz


class Level(IntEnum):
    """diagnostic_msgs/DiagnosticStatus levels."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


@dataclass(frozen=True)
class Health:
    """One component's health: level, a one-line message, key/values (any printable)."""

    level: Level
    message: str
    values: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "level", Level(self.level))
        object.__setattr__(self, "values", MappingProxyType(dict(self.values)))


def format_value(value: Any) -> str:
    """A diagnostics value as text: floats to 6 significant digits, sequences as lists."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.6g}" if math.isfinite(value) else str(value)
    if isinstance(value, str):
        return value
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, list | tuple):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    return str(value)


Report = Callable[[], Health | Sequence[tuple[str, Health]]]


class DiagnosticsPublisher:
    """Publishes `report()` on /diagnostics every `period` s (steady clock)."""

    def __init__(self, node: Node, report: Report, *, period: float = DEFAULT_PERIOD,
                 component: str = "health", hardware_id: str | None = None) -> None:
        if not 0.05 <= period <= 10.0:
            raise ConfigError(f"diagnostics period must be in [0.05, 10] s, got {period}")
        self._node = node
        self._report = report
        self._component = component
        self._hardware_id = hardware_id if hardware_id is not None else node.get_namespace()
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        self._timer = node.create_timer(period, self.publish_now,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.published = 0

    def status(self) -> list[DiagnosticStatus]:
        """The statuses `report()` gives now (not published)."""
        report = self._report()
        items = [(self._component, report)] if isinstance(report, Health) else list(report)
        out = []
        for component, health in items:
            out.append(DiagnosticStatus(
                level=bytes([int(health.level)]), name=f"{self._node.get_name()}: {component}",
                message=health.message, hardware_id=self._hardware_id,
                values=[KeyValue(key=str(k), value=format_value(v))
                        for k, v in health.values.items()]))
        return out

    def publish_now(self) -> None:
        """Publish one DiagnosticArray at once."""
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = self.status()
        self._pub.publish(msg)
        self.published += 1

    def destroy(self) -> None:
        """Stop the timer and the publisher (the node's destroy_node does it too)."""
        self._node.destroy_timer(self._timer)
        self._node.destroy_publisher(self._pub)
