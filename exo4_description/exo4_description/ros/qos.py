"""The QoS profiles of the exo4 topics (one place, so publishers and subscribers match).

LOOP_QOS (RELIABLE, KEEP_LAST 5, VOLATILE) and its writers' WRITER_QOS (history 1000),
LATCHED_QOS (TRANSIENT_LOCAL, depth 1), STOP_EVENT_QOS, DIAGNOSTICS_QOS, CLOCK_QOS;
`with_deadline()` refuses deadlines under 3 periods.  Why each: docs/design/qos.md.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from types import MappingProxyType

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .. import topics
from ..errors import ConfigError

__all__ = ["LOOP_DEPTH", "LOOP_QOS", "WRITER_DEPTH", "WRITER_QOS", "LATCHED_QOS",
           "STOP_EVENT_QOS", "DIAGNOSTICS_QOS",
           "CLOCK_QOS", "MIN_DEADLINE_PERIODS", "with_deadline", "CONTRACT_QOS"]

LOOP_DEPTH = 5
MIN_DEADLINE_PERIODS = 3.0

LOOP_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=LOOP_DEPTH, durability=DurabilityPolicy.VOLATILE)
WRITER_DEPTH = 1000
WRITER_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                        depth=WRITER_DEPTH, durability=DurabilityPolicy.VOLATILE)
LATCHED_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST, depth=1,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
STOP_EVENT_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                            history=HistoryPolicy.KEEP_LAST, depth=10,
                            durability=DurabilityPolicy.VOLATILE)
DIAGNOSTICS_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                             history=HistoryPolicy.KEEP_LAST, depth=10,
                             durability=DurabilityPolicy.VOLATILE)
CLOCK_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                       depth=1, durability=DurabilityPolicy.VOLATILE)


def with_deadline(profile: QoSProfile, *, t_s: float, periods: float) -> QoSProfile:
    """A copy of `profile` with a deadline of `periods` sample times `t_s` (s).

    Raises ConfigError for fewer than MIN_DEADLINE_PERIODS periods (false alarms at 1 kHz).
    """
    if not t_s > 0:
        raise ConfigError(f"with_deadline: t_s must be > 0 s, got {t_s}")
    if not periods >= MIN_DEADLINE_PERIODS:
        raise ConfigError(f"with_deadline: a deadline under {MIN_DEADLINE_PERIODS} periods "
                          f"gives false alarms, got {periods}")
    out = copy.copy(profile)
    out.deadline = Duration(nanoseconds=int(round(periods * t_s * 1e9)))
    return out


_BY_NAME = {"loop": LOOP_QOS, "latched": LATCHED_QOS, "stop_event": STOP_EVENT_QOS,
            "clock": CLOCK_QOS, "diagnostics": DIAGNOSTICS_QOS}
# The QoS of each topic of the contract (exo4_description.topics.QOS), as a profile.
CONTRACT_QOS: Mapping[str, QoSProfile] = MappingProxyType(
    {topic: _BY_NAME[name] for topic, name in topics.QOS.items()})
