"""trial_recorder: records a trial's topics, parameter snapshots and metadata into a bag.

What it writes (a rosbag2 directory, version 9, storage `storage`: mcap by default, see
exo4_drivers.bagio):

- every topic of `topics` (default: topics.LOOP_TOPICS, relative to the namespace) with
  its real message type, from the serialized messages as received (raw subscriptions:
  no deserialising);  the contract's types are known, so those subscriptions exist from
  the first moment; any other topic is subscribed once the graph shows its type;
- `trial/metadata` (std_msgs/String, JSON): stiffness, impedance, compensator, trial
  type, seed and software version, from the parameters and/or `trial_metadata` (a JSON
  object), plus the recorder's own settings;
- `trial/parameters` (std_msgs/String, JSON): every node's parameters in the namespace,
  via the standard list_parameters/get_parameters services: a "start" snapshot
  `snapshot_delay` s after the start, a "join" snapshot of each node that appears later
  (nodes start in any order), and a "stop" snapshot at the stop; each bounded by
  `snapshot_timeout`, a node that does not answer is listed as unreachable;
- metadata.yaml's custom_data: `exo4.trial` (the trial metadata JSON) and
  `exo4.parameters` (the snapshots merged: each node's newest parameters).

Bag timestamps are the node clock at reception (system time, or sim time with
use_sim_time), as `ros2 bag record` does; the header stamps stay inside the messages.
Diagnostics (/diagnostics, 2 Hz): per topic the messages received, committed and the
matched publishers.

It never overwrites: an existing `output` is refused (exit status 1) unless `numbered`
picks output_1, output_2...  On SIGINT or SIGTERM it takes what is still queued, takes
the stop snapshot, commits and writes metadata.yaml (a second signal skips the drain and
the snapshot).  A SIGKILL loses only what came after the last commit (every
`flush_period` s or `flush_messages` messages); recover a killed bag with

    trial_recorder --reindex BAG
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import rclpy
from exo4_description.errors import ConfigError, Exo4Error
from exo4_description.params import ANY_LENGTH, check_fields, param
from exo4_description.ros.diagnostics import DiagnosticsPublisher, Health, Level
from exo4_description.ros.params import ParameterSet, ParamSpec, ParamValue, format_help, specs_of
from exo4_description.ros.qos import CONTRACT_QOS, LATCHED_QOS, LOOP_QOS
from exo4_description.ros.signals import StopSignals
from exo4_description.ros.spin import SPIN_TIMEOUT, help_requested, make_executor
from exo4_description.ros.stacks import enable_stack_dump, teardown_watchdog
from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosbags.interfaces import Qos

from exo4_description import params as declared
from exo4_description import topics as contract
from exo4_drivers import bagio
from exo4_drivers.parameter_snapshot import ParameterSnapshot, nodes_in_namespace
from exo4_drivers.trial_metadata import trial_metadata

__all__ = ["NODE_NAME", "CONTRACT_TYPES", "SPECS", "RecorderSettings", "RecorderParams",
           "TrialRecorder",
           "ParameterSnapshot", "nodes_in_namespace", "trial_metadata", "main"]

NODE_NAME = "trial_recorder"

# The topic contract's types (exo4_description.topics), so that those subscriptions
# exist before any publisher does and the first samples are not missed.
CONTRACT_TYPES: Mapping[str, str] = contract.TYPES

# The publishers' QoS of the contract (exo4_description.ros.qos).
_CONTRACT_QOS: Mapping[str, QoSProfile] = CONTRACT_QOS

@dataclass(frozen=True)
class RecorderSettings:
    """The recorder's parameters, each declared once (all read-only: they shape the bag)."""

    output: str = param(str, unit="path", default="", description=(
        "bag directory to create; empty: trial_<UTC date-time> in the working directory"))
    storage: str = param(str, unit="-", default=bagio.STORAGE_ID, choices=bagio.STORAGE_IDS,
                         description="bag storage: mcap (Jazzy's default, read by Foxglove "
                         "and PlotJuggler) or sqlite3")
    numbered: bool = param(bool, unit="bool", default=False, description=(
        "when `output` exists, record into output_1, output_2, ... instead of refusing"))
    queue_depth: int = param(int, unit="messages", default=1000, bounds=(10, 100_000),
                             description="subscription queue per topic: 1 s of a 1 kHz "
                             "topic while the recorder is busy committing")
    flush_period: float = param(unit="s", default=0.25, bounds=(0.01, 10.0), description=(
        "commit period; a SIGKILL loses at most this much data"))
    flush_messages: int = param(int, unit="messages", default=2500, bounds=(1, 1_000_000),
                                description="commit after this many messages at the "
                                "latest; the SIGKILL loss bound in messages")
    snapshot_delay: float = param(unit="s", default=1.0, bounds=(0.0, 600.0), description=(
        "delay from the start to the first parameter snapshot (lets the trial's nodes come "
        "up)"))
    snapshot_timeout: float = param(unit="s", default=2.0, bounds=(0.1, 60.0), description=(
        "time limit of one parameter snapshot; nodes that have not answered by then are "
        "listed as unreachable"))
    drain_timeout: float = param(unit="s", default=0.5, bounds=(0.0, 10.0), description=(
        "at the stop, at most this long taking messages still queued (ends earlier after "
        "0.1 s without any)"))
    discovery_period: float = param(unit="s", default=0.5, bounds=(0.05, 10.0), description=(
        "how often topics of unknown type are looked up in the graph"))
    stiffness: float = param(unit="N/m", default=0.0, bounds=(0.0, 1.0e6), description=(
        "trial metadata: support stiffness k_s_la_i; 0 = not given"))
    impedance: float = param(unit="kg", default=0.0, bounds=(0.0, 1.0e3), description=(
        "trial metadata: desired mass m_vd_i of the impedance; 0 = not given"))
    compensator: str = param(str, unit="-", default="", description=(
        "trial metadata: dob_dltc, sltc or none; empty = not given"))
    trial_type: str = param(str, unit="-", default="", description=(
        "trial metadata: e.g. kuka_circle, step; empty = not given"))
    seed: int = param(int, unit="-", default=-1, bounds=(-1, 2 ** 31 - 1), description=(
        "trial metadata: the trial's random seed; -1 = not given"))
    software_version: str = param(str, unit="-", default="", description=(
        "trial metadata: software version; empty = the installed exo4 package versions"))
    trial_metadata: str = param(str, unit="JSON", default="", description=(
        "trial metadata as a JSON object (any further keys); a key also given as a "
        "parameter must agree with it"))
    topics: tuple[str, ...] = param(str, ANY_LENGTH, unit="names",
                                    default=tuple(contract.LOOP_TOPICS), description=(
                                        "topics to record, relative to the namespace (or "
                                        "absolute)"))

    def __post_init__(self) -> None:
        check_fields(self, ConfigError, NODE_NAME)


SPECS: tuple[ParamSpec, ...] = specs_of(RecorderSettings, None)

# A node that has not answered this many snapshots is left to the stop snapshot.
_MAX_ATTEMPTS = 3

@dataclass(frozen=True)
class RecorderParams:
    """The recorder's parameters (all read-only: they shape the bag)."""

    output: str
    storage: str               # bagio.STORAGE_IDS
    numbered: bool
    queue_depth: int
    flush: bagio.FlushPolicy
    snapshot_delay: float      # s
    snapshot_timeout: float    # s
    drain_timeout: float       # s
    discovery_period: float    # s
    metadata: Mapping[str, Any]
    topics: tuple[str, ...]    # as requested: relative to the namespace, or absolute

    @classmethod
    def from_values(cls, values: Mapping[str, ParamValue]) -> RecorderParams:
        """Build from the ParameterSet values; ConfigError on inconsistent metadata."""
        s = declared.from_values(RecorderSettings, values)
        try:
            flush = bagio.FlushPolicy(period=s.flush_period, max_messages=s.flush_messages)
        except bagio.BagError as exc:
            raise ConfigError(str(exc)) from exc
        return cls(output=s.output, storage=s.storage, numbered=s.numbered,
                   queue_depth=s.queue_depth, flush=flush,
                   snapshot_delay=s.snapshot_delay, snapshot_timeout=s.snapshot_timeout,
                   drain_timeout=s.drain_timeout, discovery_period=s.discovery_period,
                   metadata=trial_metadata(values), topics=s.topics)


def _to_bag_qos(profile: QoSProfile) -> Qos:
    """The rosbags record of an rclpy profile (stored as the topic's offered QoS)."""
    return bagio.qos(reliable=profile.reliability == ReliabilityPolicy.RELIABLE,
                     depth=int(profile.depth),
                     transient_local=profile.durability == DurabilityPolicy.TRANSIENT_LOCAL)


def _subscription_qos(offered: QoSProfile, depth: int) -> QoSProfile:
    """Matches a publisher offering `offered`, with a deep keep-last queue."""
    return QoSProfile(reliability=offered.reliability, durability=offered.durability,
                      history=HistoryPolicy.KEEP_LAST, depth=depth)


def _message_class(msgtype: str) -> Any:
    """The rclpy message class of `pkg/msg/Type` (ConfigError if it is not installed)."""
    try:
        pkg, kind, name = msgtype.split("/")
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ValueError, ImportError, AttributeError) as exc:
        raise ConfigError(f"message type {msgtype!r} is not installed for Python") from exc


class TrialRecorder(Node):
    """The trial recorder node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._params = ParameterSet(self, SPECS, build=RecorderParams.from_values)
        p = self._params.value
        requested = list(p.topics)
        if not requested:
            raise ConfigError(f"{NODE_NAME}: `topics` is empty; nothing to record")
        self._namespace = self.get_namespace()
        try:
            resolved = [(t, self.resolve_topic_name(t)) for t in requested]
        except Exception as exc:  # rclpy raises its own InvalidTopicNameException
            raise ConfigError(f"{NODE_NAME}: invalid topic name in {requested}: {exc}") \
                from exc

        path = self._output_path(p)
        self._bag = bagio.TrialBagWriter(path, flush=p.flush, storage=p.storage)
        self._bag.open()
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._handles: dict[str, int] = {}           # absolute topic -> bag handle
        self._relative: dict[str, str] = {}          # absolute topic -> as requested
        self._received: list[int] = []               # per handle, DDS messages written
        self._write_errors = 0
        self._unknown: dict[str, str] = {}           # absolute -> as requested, type unknown
        self._subs: dict[str, Any] = {}             # absolute topic -> subscription
        self._meta_handle = self._bag.add_topic(self.resolve_topic_name(bagio.METADATA_TOPIC),
                                                bagio.STRING_TYPE, offered_qos=(
                                                    _to_bag_qos(LATCHED_QOS),))
        self._param_handle = self._bag.add_topic(
            self.resolve_topic_name(bagio.PARAMETERS_TOPIC), bagio.STRING_TYPE,
            offered_qos=(_to_bag_qos(LATCHED_QOS),))
        for rel, absolute in resolved:
            if absolute in self._relative:
                raise ConfigError(f"{NODE_NAME}: topic {absolute} is listed twice in `topics`")
            self._relative[absolute] = rel
            key = self._contract_key(absolute)
            if key is None:
                self._unknown[absolute] = rel
                continue
            self._subscribe(absolute, CONTRACT_TYPES[key], _CONTRACT_QOS.get(key, LOOP_QOS),
                            p.queue_depth)

        self._metadata = dict(p.metadata)
        self._metadata["recorder"] = {
            "bag": str(path.resolve()), "namespace": self._namespace,
            "topics": [self._relative[a] for a in self._relative],
            "started_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            "flush_period_s": p.flush.period, "flush_messages": p.flush.max_messages,
            "sigkill_loss_bound": p.flush.describe(), "queue_depth": p.queue_depth,
        }
        self._bag.write_json(self._meta_handle, self.get_clock().now().nanoseconds,
                             self._metadata)

        self._snapshot: ParameterSnapshot | None = None
        self._snapshots_written = 0
        self._start_snapshot_due = time.monotonic() + p.snapshot_delay
        self._start_snapshot_taken = False
        self._snapshotted: set[str] = set()      # nodes whose parameters are in the bag
        self._attempts: dict[str, int] = {}      # node -> snapshots it did not answer
        self._next_join_check = 0.0
        self._flush_timer = self.create_timer(p.flush.period, self._flush, clock=self._steady)
        self._poll_timer = self.create_timer(0.05, self._poll_snapshot, clock=self._steady)
        self._discovery_timer = self.create_timer(p.discovery_period, self._discover,
                                                  clock=self._steady)
        self._diagnostics = DiagnosticsPublisher(self, self._health)
        self._closed = False
        self.get_logger().info(
            f"recording {len(self._handles)} topics to {path} "
            f"({len(self._unknown)} waiting for their type); {p.flush.describe()}")

    # -- set-up -------------------------------------------------------------------

    @staticmethod
    def _output_path(p: RecorderParams) -> Path:
        if p.output:
            try:
                return bagio.fresh_bag_path(p.output, numbered=p.numbered)
            except bagio.BagError as exc:
                raise ConfigError(f"{NODE_NAME}: {exc}") from exc
        stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
        return bagio.fresh_bag_path(Path.cwd() / f"trial_{stamp}", numbered=True)

    def _contract_key(self, absolute: str) -> str | None:
        """The topic contract's name of a resolved topic (relative, or absolute for
        /clock and /diagnostics), or None if the contract does not know it."""
        prefix = self._namespace.rstrip("/") + "/"
        rel = absolute[len(prefix):] if absolute.startswith(prefix) else absolute
        for key in (rel, absolute):
            if key in CONTRACT_TYPES:
                return key
        return None

    def _subscribe(self, absolute: str, msgtype: str, offered: QoSProfile, depth: int) -> None:
        msg_class = _message_class(msgtype)
        handle = self._bag.add_topic(absolute, msgtype, offered_qos=(_to_bag_qos(offered),))
        self._handles[absolute] = handle
        while len(self._received) <= handle:
            self._received.append(0)
        self._subs[absolute] = self.create_subscription(
            msg_class, absolute, self._writer_for(handle), _subscription_qos(offered, depth),
            raw=True)

    def _writer_for(self, handle: int) -> Callable[[bytes], None]:
        clock, bag, received = self.get_clock(), self._bag, self._received

        def on_message(data: bytes) -> None:
            try:
                bag.write(handle, clock.now().nanoseconds, data)
            except Exception as exc:  # a full disk must not kill the other topics
                self._write_errors += 1
                self.get_logger().error(f"bag write failed: {exc}", throttle_duration_sec=5.0)
                return
            received[handle] += 1

        return on_message

    # -- timers ---------------------------------------------------------------------

    def _flush(self) -> None:
        if self._closed:
            return
        try:
            self._bag.flush()
        except Exception as exc:
            self._write_errors += 1
            self.get_logger().error(f"bag commit failed: {exc}", throttle_duration_sec=5.0)

    def _discover(self) -> None:
        if not self._unknown or self._closed:
            return
        graph = dict(self.get_topic_names_and_types())
        for absolute in list(self._unknown):
            types = graph.get(absolute)
            if not types:
                continue
            msgtype = types[0]
            infos = self.get_publishers_info_by_topic(absolute)
            offered = infos[0].qos_profile if infos else LOOP_QOS
            try:
                self._subscribe(absolute, msgtype, offered, self._params.value.queue_depth)
            except (ConfigError, bagio.BagError) as exc:
                self.get_logger().error(f"cannot record {absolute}: {exc}")
            else:
                self.get_logger().info(f"recording {absolute} ({msgtype})")
            del self._unknown[absolute]

    def _poll_snapshot(self) -> None:
        """Start snapshot after snapshot_delay; then a "join" snapshot of each node that
        appears later (nodes start in any order); one snapshot in flight at a time."""
        if self._closed:
            return
        p = self._params.value
        now = time.monotonic()
        if self._snapshot is not None:
            self._snapshot.poll()
            if self._snapshot.done:
                self._write_snapshot(self._snapshot)
                self._snapshot = None
            return
        if not self._start_snapshot_taken:
            if now >= self._start_snapshot_due:
                self._start_snapshot_taken = True
                self._snapshot = ParameterSnapshot(
                    self, nodes_in_namespace(self, self._namespace), when="start",
                    timeout=p.snapshot_timeout)
            return
        if now < self._next_join_check:
            return
        self._next_join_check = now + p.discovery_period
        new = [n for n in nodes_in_namespace(self, self._namespace)
               if n not in self._snapshotted and self._attempts.get(n, 0) < _MAX_ATTEMPTS]
        if new:
            self._snapshot = ParameterSnapshot(self, new, when="join",
                                               timeout=p.snapshot_timeout)

    def _write_snapshot(self, snap: ParameterSnapshot) -> None:
        data = snap.result()
        snap.destroy()
        self._bag.write_json(self._param_handle, snap.stamp_ns, data)
        self._snapshots_written += 1
        self._snapshotted.update(data["nodes"])
        for name in data["unreachable"]:
            self._attempts[name] = self._attempts.get(name, 0) + 1
        if data["unreachable"]:
            self.get_logger().warning(f"parameter snapshot ({snap.when}): no answer from "
                                      f"{data['unreachable']}")

    # -- diagnostics ------------------------------------------------------------------

    def counts(self) -> dict[str, int]:
        """Messages received and written per recorded topic (as requested, e.g. relative)."""
        return {self._relative[a]: self._received[h] for a, h in self._handles.items()}

    def committed_counts(self) -> dict[str, int]:
        """Messages per recorded topic that are committed (would survive a SIGKILL)."""
        committed = self._bag.committed_counts()
        return {self._relative[a]: committed[a] for a in self._handles}

    @property
    def bag_path(self) -> Path:
        """The bag being written."""
        return self._bag.path

    def _health(self) -> Health:
        values: dict[str, Any] = {"bag": str(self._bag.path),
                                  "received": sum(self._received),
                                  "on disk": sum(self.committed_counts().values()),
                                  "pending": self._bag.pending,
                                  "write errors": self._write_errors,
                                  "parameter snapshots": self._snapshots_written,
                                  "nodes in snapshots": sorted(self._snapshotted)}
        if self._unknown:
            values["waiting for type"] = sorted(self._unknown.values())
        for rel, n in self.counts().items():
            values[f"count {rel}"] = n
        for rel, n in self.committed_counts().items():
            values[f"on disk {rel}"] = n
        # Matched publishers per topic: a sample sent before the match may be lost.
        for absolute, sub in self._subs.items():
            values[f"publishers {self._relative[absolute]}"] = sub.get_publisher_count()
        if self._write_errors:
            return Health(Level.ERROR, f"{self._write_errors} bag write errors", values)
        if self._unknown:
            return Health(Level.WARN, f"{len(self._unknown)} topics not yet seen (type "
                                      f"unknown)", values)
        return Health(Level.OK, f"recording {len(self._handles)} topics", values)

    # -- stop ---------------------------------------------------------------------------

    def finish(self, executor: Executor, *, hurry: Callable[[], bool] = lambda: False) -> Path:
        """The orderly stop: drain the queues, take the stop snapshot, close the bag.

        Spins `executor` (which holds this node) for at most drain_timeout +
        snapshot_timeout s; `hurry()` true skips what is left of both.
        """
        if self._closed:
            return self._bag.path
        p = self._params.value
        for timer in (self._discovery_timer, self._poll_timer):
            self.destroy_timer(timer)
        # Drain: take what DDS still holds, until 0.1 s pass without a new message.
        deadline = time.monotonic() + p.drain_timeout
        last_total, quiet_since = sum(self._received), time.monotonic()
        while time.monotonic() < deadline and not hurry():
            executor.spin_once(timeout_sec=0.02)
            total = sum(self._received)
            if total != last_total:
                last_total, quiet_since = total, time.monotonic()
            elif time.monotonic() - quiet_since >= 0.1:
                break
        if self._snapshot is not None:       # an unfinished start snapshot
            self._snapshot.destroy()
            self._snapshot = None
        if not hurry() and self.context.ok():
            snap = ParameterSnapshot(self, nodes_in_namespace(self, self._namespace),
                                     when="stop", timeout=p.snapshot_timeout)
            while not snap.done and not hurry():
                snap.poll()
                executor.spin_once(timeout_sec=0.02)
            self._write_snapshot(snap)
        return self._close()

    def _close(self) -> Path:
        self._closed = True
        path = self._bag.close()
        counts = ", ".join(f"{k}={v}" for k, v in self.counts().items())
        self.get_logger().info(f"closed {path}: {sum(self._received)} messages "
                               f"({counts}); {self._snapshots_written} parameter snapshots")
        return path

    def close_bag(self) -> None:
        """Close the bag if `finish` did not (data received so far is kept)."""
        if not getattr(self, "_closed", True):
            try:
                self._close()
            except Exception as exc:
                self.get_logger().error(f"closing the bag failed: {exc}")

    def destroy_node(self) -> None:
        """Closes the bag first (`close_bag`)."""
        self.close_bag()
        super().destroy_node()


def _parse_cli(extra: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog=NODE_NAME, add_help=False)
    parser.add_argument("--reindex", metavar="BAG", type=Path)
    return parser.parse_args(list(extra))


def main(args: Sequence[str] | None = None) -> int:
    """Run the recorder (exit status 0 after SIGINT/SIGTERM, 1 on a refused start), or
    `--reindex BAG` to recover a killed bag without ROS."""
    wants_help, extra = help_requested(args)
    if wants_help:
        print(format_help(NODE_NAME, __doc__ or "", SPECS))
        print(f"\nusage: {NODE_NAME} --reindex BAG   (recover a killed bag: metadata.yaml)")
        return 0
    try:
        cli = _parse_cli(extra)
    except SystemExit:
        print(f"{NODE_NAME}: unknown arguments {list(extra)}; see {NODE_NAME} --help",
              file=sys.stderr)
        return 2
    if cli.reindex is not None:
        try:
            meta = bagio.reindex_bag(cli.reindex)
        except bagio.BagError as exc:
            print(f"{NODE_NAME}: {exc}", file=sys.stderr)
            return 1
        print(f"{NODE_NAME}: recovered {cli.reindex}: wrote {meta}")
        return 0

    ros_args = None if args is None else list(args)
    enable_stack_dump()   # SIGUSR1: the stacks in the log (exo4_description.ros.stacks)
    rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    node: TrialRecorder | None = None
    status = 0
    with StopSignals() as stop:   # counts only: the context stays up for the snapshot
        try:
            node = TrialRecorder()
            executor = make_executor(context=node.context)
            executor.add_node(node)
            while stop.count == 0 and node.context.ok():
                executor.spin_once(timeout_sec=SPIN_TIMEOUT)
            node.finish(executor, hurry=lambda: stop.count > 1)
            executor.shutdown()
        except Exo4Error as exc:
            print(f"{NODE_NAME}: {exc}", file=sys.stderr)
            status = 1
        finally:
            if node is not None:
                node.close_bag()        # before the watchdog: a bag is never cut short
            with teardown_watchdog():   # a DDS teardown that deadlocks ends (ros.stacks)
                if node is not None:
                    node.destroy_node()
                rclpy.try_shutdown()
    return status


if __name__ == "__main__":
    sys.exit(main())
