"""The QoS profiles of the exo4 topics (one place, so publishers and subscribers match).

- `LOOP_QOS` (hw/*, joint_states, forces, joint_reference, current_command, ...):
  RELIABLE, KEEP_LAST depth `LOOP_DEPTH` = 5, VOLATILE.
  Reliable because in lockstep the plant waits for the answer to each sample: a lost
  message would stall the simulation or trip the watchdog.  Keep-last with a small depth
  because a control sample older than a few periods is useless (and the drive watchdog,
  5 periods by default, stops the drives by then anyway); the queue must not grow into
  seconds of stale commands when a subscriber stalls.  Volatile: a late joiner must not
  act on old samples.  A recorder that must not drop anything may subscribe with a deeper
  RELIABLE queue; it stays compatible.
- `WRITER_QOS` (the loop topics' publishers): LOOP_QOS with a writer history of
  `WRITER_DEPTH` = 1000.  A reliable keep-last writer drops a sample from its history
  once `depth` newer ones follow before every reader acknowledged it, so with depth 5 a
  trial_recorder starved of CPU for 5 ms loses samples (measured on the loaded 2-core
  machine: 16 in a row on hw/joint_raw, 34 on hw/drive_command).  1000 = 1 s of slack at
  1 kHz; compatible with every LOOP_QOS reader, whose own depth still bounds its queue.
- `LATCHED_QOS` (hw/drive_enable, emergency_stop): RELIABLE, KEEP_LAST 1,
  TRANSIENT_LOCAL: they are states, and a node that starts or reconnects late must see
  the current one at once (an e-stop pressed before the drive node came up still holds).
- `STOP_EVENT_QOS` (protective_stop): RELIABLE, KEEP_LAST 10, VOLATILE: events, each a
  named trip; not latched so that a restarted drive node does not re-trip on an old one
  (it starts disabled or with its own checks anyway).
- `DIAGNOSTICS_QOS` (/diagnostics): RELIABLE, KEEP_LAST 10, VOLATILE, as
  diagnostic_updater publishes, so rqt_robot_monitor and the aggregator receive it.
- `CLOCK_QOS` (/clock from the lockstep plant): RELIABLE, KEEP_LAST 1; rclpy's
  TimeSource subscribes BEST_EFFORT depth 1, which matches a reliable publisher.

`with_deadline()` adds a QoS deadline for liveliness supervision.  Measured with this
rclpy/Fast DDS at 1 kHz, a deadline under 3 periods raises false "deadline missed"
events, so fewer than 3 periods is refused.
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
