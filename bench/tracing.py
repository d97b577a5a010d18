"""In-process tracing of the loop's instants: each publish and each receive of a stamped
message, and each garbage-collector pass, on CLOCK_MONOTONIC.

CLOCK_MONOTONIC is one clock for every process on the machine, so the instants of the
timing plant, drive_io and current_loop line up: matching them by the message stamp
splits the round trip into its hops (DDS transport + executor wake-up, and the work in
each node) without touching the nodes' code.  `install()` patches rclpy *before* the
node is built:

- `Publisher.publish` records (topic, stamp, t) on entry (PUBLISH_CALL, the instant a
  sample is "taken" by a plant that publishes it) and after the message is handed to
  rmw (PUBLISH);
- `Node.create_subscription` wraps the callback so that it records (topic, stamp, t) on
  entry, before the node's own code runs;
- `gc.callbacks` records the start and duration of every collection and its generation.

Cost per event: one Python call, `time.monotonic_ns()` and three array stores, about
1 us; the floor's echo is traced the same way, so ratios stay fair.  Storage is
pre-allocated (`capacity` events); events beyond it are counted, not stored.  `save()`
writes an .npz: `topics` (names), `kind` (0 publish, 1 receive, 2 publish call),
`topic`, `stamp_ns`, `t_ns`, `gc_start_ns`, `gc_duration_ns`, `gc_generation`,
`dropped`.  A message without a header has stamp -1, except std_msgs/Bool (e.g.
hw/drive_enable), whose stamp field holds its value, 0 or 1.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["PUBLISH", "RECEIVE", "PUBLISH_CALL", "Tracer", "install", "stamp_ns_of"]

PUBLISH = 0
RECEIVE = 1
PUBLISH_CALL = 2
_GC_CAPACITY = 100_000


def stamp_ns_of(msg: Any) -> int:
    """Integer nanoseconds of msg.header.stamp; -1 without a header (Bool: its value)."""
    header = getattr(msg, "header", None)
    if header is None:
        data = getattr(msg, "data", None)
        return int(data) if isinstance(data, bool) else -1
    stamp = header.stamp
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class Tracer:
    """Pre-allocated event store; `record()` is the hot path."""

    def __init__(self, capacity: int, *, topics: tuple[str, ...] | None = None) -> None:
        self.capacity = int(capacity)
        self.kind = np.zeros(self.capacity, dtype=np.int8)
        self.topic = np.zeros(self.capacity, dtype=np.int16)
        self.stamp_ns = np.zeros(self.capacity, dtype=np.int64)
        self.t_ns = np.zeros(self.capacity, dtype=np.int64)
        self.n = 0
        self.dropped = 0
        self._wanted = topics            # None: every topic; else suffixes to trace
        self._topic_ids: dict[str, int] = {}
        self.gc_start_ns = np.zeros(_GC_CAPACITY, dtype=np.int64)
        self.gc_duration_ns = np.zeros(_GC_CAPACITY, dtype=np.int64)
        self.gc_generation = np.zeros(_GC_CAPACITY, dtype=np.int8)
        self.gc_n = 0
        self._gc_t0 = 0

    def topic_id(self, name: str) -> int | None:
        """The id of a topic to trace, or None when it is not traced."""
        if self._wanted is not None and not any(name.endswith(w) for w in self._wanted):
            return None
        return self._topic_ids.setdefault(name, len(self._topic_ids))

    def record(self, kind: int, topic: int, stamp_ns: int, t_ns: int) -> None:
        i = self.n
        if i >= self.capacity:
            self.dropped += 1
            return
        self.kind[i] = kind
        self.topic[i] = topic
        self.stamp_ns[i] = stamp_ns
        self.t_ns[i] = t_ns
        self.n = i + 1

    def on_gc(self, phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            self._gc_t0 = time.monotonic_ns()
            return
        i = self.gc_n
        if i < _GC_CAPACITY:
            self.gc_start_ns[i] = self._gc_t0
            self.gc_duration_ns[i] = time.monotonic_ns() - self._gc_t0
            self.gc_generation[i] = info.get("generation", -1)
            self.gc_n = i + 1

    def save(self, path: str | Path) -> None:
        names = sorted(self._topic_ids, key=self._topic_ids.__getitem__)
        n, g = self.n, self.gc_n
        np.savez(path, topics=np.array(names, dtype=str), kind=self.kind[:n],
                 topic=self.topic[:n], stamp_ns=self.stamp_ns[:n], t_ns=self.t_ns[:n],
                 gc_start_ns=self.gc_start_ns[:g], gc_duration_ns=self.gc_duration_ns[:g],
                 gc_generation=self.gc_generation[:g], dropped=np.int64(self.dropped))


def install(tracer: Tracer) -> None:
    """Patch rclpy's Publisher.publish and Node.create_subscription, and hook the GC."""
    from rclpy.node import Node
    from rclpy.publisher import Publisher

    monotonic_ns = time.monotonic_ns
    original_publish = Publisher.publish
    ids: dict[int, int | None] = {}

    def publish(self: Publisher, msg: Any) -> None:
        t_call = monotonic_ns()
        original_publish(self, msg)
        t_done = monotonic_ns()
        key = id(self)
        tid = ids.get(key, -2)
        if tid == -2:
            tid = ids[key] = tracer.topic_id(self.topic_name)
        if tid is not None:
            stamp = stamp_ns_of(msg)
            tracer.record(PUBLISH_CALL, tid, stamp, t_call)
            tracer.record(PUBLISH, tid, stamp, t_done)

    original_create = Node.create_subscription

    def create_subscription(self: Node, msg_type: Any, topic: str,
                            callback: Callable[[Any], None], *args: Any,
                            **kwargs: Any) -> Any:
        holder: dict[str, int | None] = {}

        def traced(msg: Any) -> None:
            tid = holder.get("id")
            if tid is not None:
                tracer.record(RECEIVE, tid, stamp_ns_of(msg), monotonic_ns())
            callback(msg)

        sub = original_create(self, msg_type, topic, traced, *args, **kwargs)
        holder["id"] = tracer.topic_id(sub.topic_name)
        return sub

    Publisher.publish = publish  # type: ignore[method-assign]
    Node.create_subscription = create_subscription  # type: ignore[method-assign]
    gc.callbacks.append(tracer.on_gc)
