"""The fault suites' graph harness: the graph of real node processes with the injector
between the plant and the drivers, a probe on its domain, the steps of a fault phase
(enable, inject, wait for the stop, hold the plant while stopped) and the recorded bag
as per-sample series.  Every wait has a timeout that only ends a hung test, and says
what it waited for."""

from __future__ import annotations

import json
import re
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from exo4_description.ros.qos import DIAGNOSTICS_QOS, LATCHED_QOS
from exo4_description.ros.testing import InProcessRos, MessageLog, WaitTimeoutError
from exo4_sim.bringup import NodeSpec, SimGraph, TrialOptions, default_launcher, sim_graph
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, String
from testkit.rig import RIG

from exo4_description import topics

from . import injector

__all__ = ["NS", "T_S_NS", "RIG", "RUN_TIMEOUT", "FROZEN_TIMEOUT", "HOLD_TIMEOUT",
           "AFTER_STOP_TIMEOUT", "LEAD", "M_VD", "WAIT", "force_of", "read_bag", "Series",
           "Phase", "Probe", "FaultRig", "fault_graph", "GraphRun", "trial_options",
           "run_graph"]

NS = "/exo4"
T_S_NS = int(round(RIG.t_s * 1e9))
# drive_io's taken ~/enable answer ends with this (a cleared trip it names may hold one too).
_ENABLE_STAMP = re.compile(r"\[sample stamp (\d+) ns\]$")
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
INJECTOR_SCRIPT = Path(injector.__file__)
MAX_ATTEMPTS = 4          # per phase, when the loop stops by itself before the fault
# s, the plant's lockstep timeout while the loop runs (the plant's default): a node that
# stalls for longer than watchdog_periods timeouts would make the plant run ahead of its
# commands and trip drive_io's watchdog, not the fault (measured on CI: a stall > 1.2 s at
# 0.2 s).  At 2 s a stall that long is not seen on the loaded 2-core machine; the cost is
# 2 s per sample that nobody answers by design (the killed current loop: 6).
RUN_TIMEOUT = 2.0
HOLD_TIMEOUT = RUN_TIMEOUT
# s, graph B's after its force stop: support_sensing withholds the samples of the arm lying
# in the hard stops, and nothing that follows depends on the loop's timing.
AFTER_STOP_TIMEOUT = 0.2
FROZEN_TIMEOUT = 60.0     # s, graph A's lockstep timeout while the drives are stopped
LEAD = 2                  # periods between the drives running again and the injection
M_VD = 0.5                # kg, the planner's desired mass in these runs (rig.yaml's m_vd)
RECORDED = [*topics.LOOP_TOPICS, topics.DRIVE_ENABLE, topics.EMERGENCY_STOP,
            topics.PROTECTIVE_STOP, topics.ENABLE_INTERLOCK]
# s: every wait of the harness; it only ends a hung test (a loaded 2-core machine has
# stalled a node for seconds), so it is generous.
WAIT = 120.0
DEEP = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                  depth=20_000, durability=DurabilityPolicy.VOLATILE)


def read_bag(bag: Path) -> dict[str, list[tuple[int, int, Any]]]:
    """topic (relative) -> [(header stamp ns or -1, bag time ns, message)]."""
    out: dict[str, list[tuple[int, int, Any]]] = {}
    with Reader(bag) as reader:
        for conn, t, raw in reader.messages():
            msg = TYPESTORE.deserialize_cdr(raw, conn.msgtype)
            header = getattr(msg, "header", None)
            stamp = -1 if header is None else header.stamp.sec * 10**9 + header.stamp.nanosec
            name = conn.topic[len(NS) + 1:] if conn.topic.startswith(NS + "/") else conn.topic
            out.setdefault(name, []).append((stamp, t, msg))
    return out


def force_of(m: Any) -> tuple[float, float, float]:
    f = m.wrench.force
    return (f.x, f.y, f.z)


@dataclass
class Series:
    """Per-sample signals of one run from its bag (row k = plant sample k, NaN = none)."""

    n: int
    i_r: np.ndarray            # (n, 4) V, hw/drive_command
    i_cmd: np.ndarray          # (n, 4) V, current_command
    f_la: np.ndarray           # (n,) N, |lower_arm_support/force|
    f_ua: np.ndarray           # (n,) N, |upper_arm_support/force|
    q: np.ndarray              # (n, 4) rad, joint_states
    q_r: np.ndarray            # (n, 4) rad, joint_reference
    stops: list[str]           # protective_stop texts, in order
    enable: list[bool]         # hw/drive_enable values, in order
    messages: dict[str, list[tuple[int, int, Any]]]

    @classmethod
    def from_bag(cls, bag: Path) -> Series:
        msgs = read_bag(bag)
        n = max(s for s, _, _ in msgs[topics.DRIVE_COMMAND]) // T_S_NS + 1

        def table(topic: str, width: int, get: Callable[[Any], Any]) -> np.ndarray:
            out = np.full((n, width), np.nan)
            for s, _, m in msgs.get(topic, []):
                if 0 <= s // T_S_NS < n:
                    out[s // T_S_NS] = np.asarray(get(m), dtype=np.float64)
            return out
        return cls(n=n, i_r=table(topics.DRIVE_COMMAND, 4, lambda m: m.effort),
                   i_cmd=table(topics.CURRENT_COMMAND, 4, lambda m: m.effort),
                   f_la=np.linalg.norm(table(topics.LOWER_ARM_FORCE, 3, force_of), axis=1),
                   f_ua=np.linalg.norm(table(topics.UPPER_ARM_FORCE, 3, force_of), axis=1),
                   q=table(topics.JOINT_STATES, 4, lambda m: m.position),
                   q_r=table(topics.JOINT_REFERENCE, 4, lambda m: m.points[0].positions),
                   stops=[m.data for _, _, m in msgs.get(topics.PROTECTIVE_STOP, [])],
                   enable=[bool(m.data) for _, _, m in msgs.get(topics.DRIVE_ENABLE, [])],
                   messages=msgs)

    def zero(self, k: int) -> bool:
        return bool(np.all(self.i_r[k] == 0.0))

    def safe_from(self, k: int, until: int) -> int | None:
        """The first sample >= k from which every answer up to `until` (excl.) is zero."""
        until = min(until, self.n)
        if until <= k:
            return None
        nonzero = [j for j in range(k, until) if not self.zero(j)]
        first = k if not nonzero else nonzero[-1] + 1
        return first if first < until else None

    def running_from(self, k: int) -> int | None:
        """The first sample >= k answered with a non-zero i_r (drives running again)."""
        for j in range(k, self.n):
            if not self.zero(j) and np.all(np.isfinite(self.i_r[j])):
                return j
        return None


@dataclass
class Phase:
    """One injected fault and what happened."""

    name: str
    expect: tuple[str, ...]          # the trip name(s) that must come first
    delay: int = 0                   # periods from the fault to detectability, by design
    k_enable: int = -1               # newest answered sample when the drives ran again
    k_fault: int = -1                # first sample the fault affects
    trip: str = ""                   # drive_io's trip text
    trip_stamp_ns: int = -1          # newest sample drive_io had when the trip latched
    attempts: int = 0
    spontaneous: list[str] = field(default_factory=list)
    refusals: list[str] = field(default_factory=list)
    error: str = ""

    @property
    def k_detect(self) -> int:
        return self.k_fault + self.delay

    @property
    def k_trip(self) -> int:
        return self.trip_stamp_ns // T_S_NS if self.trip_stamp_ns >= 0 else -1


class Probe:
    """A probe node on the graph's domain, spun in a background thread (own Context)."""

    def __init__(self, domain_id: int) -> None:
        self.ros = InProcessRos(domain_id=domain_id, namespace=NS).__enter__()
        node = self.node = self.ros.node("fault_probe")
        self.dc = MessageLog(node, JointState, topics.DRIVE_COMMAND, qos=DEEP)
        self.enable = MessageLog(node, Bool, topics.DRIVE_ENABLE, qos=LATCHED_QOS)
        self.status = MessageLog(node, String, "fault/status", qos=injector.STATUS_QOS)
        self.diag = MessageLog(node, DiagnosticArray, topics.DIAGNOSTICS, qos=DIAGNOSTICS_QOS,
                               keep=500)
        self.fault_pub = node.create_publisher(String, "fault/command", injector.STATUS_QOS)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self.ros.context.ok():
            self.ros.executor.spin_once(timeout_sec=0.02)

    def k_now(self) -> int:
        """The newest plant sample drive_io has answered (-1 before the first)."""
        if not self.dc.messages:
            return -1
        s = self.dc.messages[-1].header.stamp
        return (s.sec * 10**9 + s.nanosec) // T_S_NS

    def running(self) -> bool:
        """The newest answer is non-zero (drive_io passes commands)."""
        return bool(self.dc.messages) and any(v != 0.0 for v in self.dc.messages[-1].effort)

    def health(self, node: str) -> dict[str, str]:
        """A node's newest /diagnostics key/values (empty before the first)."""
        for m in reversed(self.diag.messages):
            for st in m.status:
                if st.name.startswith(node + ":") and st.hardware_id == NS:
                    return {kv.key: kv.value for kv in st.values}
        return {}

    def close(self) -> None:
        self._stop.set()
        self.thread.join(timeout=5.0)
        self.ros.__exit__(None, None, None)


class FaultRig:
    """A running SimGraph, its probe, and the steps of the fault phases."""

    def __init__(self, graph: SimGraph, probe: Probe) -> None:
        self.graph = graph
        self.probe = probe
        self.dead: dict[str, Any] = {}      # killed children (out of graph.children)
        self.fault_id = 0
        self.spontaneous: list[str] = []
        self.frozen_plant = False            # freeze the plant during stops (graph A)
        self.enable_reason = ""              # drive_io's answer to the last accepted enable

    # -- waiting (never a bare sleep: every wait has a timeout and says what it awaits) --
    def wait(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            for name, child in self.graph.children.items():
                if not child.running:
                    raise WaitTimeoutError(f"{name} died while waiting for {what}:\n"
                                           f"{child.tail()}")
            if time.monotonic() > deadline:
                d = self.probe.health("drive_io")
                raise WaitTimeoutError(f"timed out after {timeout:g} s waiting for {what}; "
                                       f"drive_io {d.get('state')} {d.get('trip')}, answered "
                                       f"up to sample {self.probe.k_now()}")
            self.graph.spin_for(0.005)

    def wait_samples(self, n: int, timeout: float = WAIT) -> int:
        k0 = self.probe.k_now()
        self.wait(lambda: self.probe.k_now() >= k0 + n, timeout, f"{n} more samples")
        return self.probe.k_now()

    def kill(self, name: str, sig: int = signal.SIGKILL) -> int | None:
        """Kill a child; it leaves graph.children (SimGraph would call it a failure)."""
        if name not in self.graph.children:
            # A phase retried after a spontaneous stop cannot kill its node twice.
            raise WaitTimeoutError(f"{name} is not running any more (killed at "
                                   f"{'an earlier attempt' if name in self.dead else '?'})"
                                   f"; spontaneous stops: {self.spontaneous}")
        child = self.graph.children.pop(name)
        self.dead[name] = child
        child.send_signal(sig)
        return child.wait(10.0)

    def kill_planner(self) -> int | None:
        """SIGKILL the planner and take joint_reference off the plant's barrier, so the
        plant goes on stepping without it (the current loop holds its last reference)."""
        code = self.kill("planner")
        barrier = [t for t in self.graph.get_parameters("plant", ["barrier_topics"])[
            "barrier_topics"] if t != topics.JOINT_REFERENCE]
        (ok, reason), = self.graph.set_parameters("plant", {"barrier_topics": barrier})
        assert ok, reason
        return code

    # -- the injector --
    def _command(self, cmd: dict[str, Any], what: str) -> None:
        """Send a command; wait until the injector confirmed it (each fault of it)."""
        if "faults" in cmd:
            ids = {f["id"] for f in cmd["faults"]}
        else:
            self.fault_id += 1
            cmd = {**cmd, "id": self.fault_id}
            ids = {self.fault_id}
        n = len(self.probe.status)
        self.probe.fault_pub.publish(String(data=json.dumps(cmd)))
        self.wait(lambda: ids <= {json.loads(m.data).get("id")
                                  for m in self.probe.status.messages[n:]}, WAIT, what)

    def inject(self, kind: str, *, target: str = "", channel: int = 0,
               samples: int | None = None, also: tuple[tuple[str, int], ...] = (),
               start: int | None = None, after_enable: int | None = None) -> list[int]:
        """Queue a fault (and the same on the (target, channel) pairs of `also`, in one
        command) from sample `start`, or `after_enable` samples after the next enable of
        the drives (the injector schedules it, so the test's latency does not matter);
        the ids of its entries (see `applied_at`)."""
        faults = []
        for tgt, ch in ((target, channel), *also):
            self.fault_id += 1
            fault: dict[str, Any] = {"kind": kind, "target": tgt, "channel": ch,
                                     "samples": samples, "id": self.fault_id}
            if start is not None:
                fault.update(start=start, stop=None if samples is None else start + samples)
            else:
                fault["after_enable"] = LEAD if after_enable is None else after_enable
            faults.append(fault)
        self._command({"kind": "faults", "faults": faults}, f"the injector to queue {kind}")
        return [f["id"] for f in faults]

    def applied_at(self, fault_ids: list[int]) -> int | None:
        """The first sample any of the faults `fault_ids` was applied to (None: none)."""
        ks = [int(d["k"]) for d in (json.loads(m.data) for m in self.probe.status.messages)
              if d.get("event") == "applied" and d.get("id") in fault_ids]
        return min(ks, default=None)

    def wait_applied(self, fault_ids: list[int]) -> None:
        """Until the injector reports one of `fault_ids` applied."""
        self.wait(lambda: self.applied_at(fault_ids) is not None, WAIT,
                  "the injector's report of the fault it applied")

    def held_after(self, k: int) -> bool:
        """The injector holds a sample newer than k."""
        return any(d.get("event") == "held" and d.get("k", -1) > k
                   for d in (json.loads(m.data) for m in self.probe.status.messages[-50:]))

    def hold(self, on: bool) -> None:
        self._command({"kind": "hold", "on": on}, f"the injector to set hold {on}")

    def freeze(self, on: bool) -> None:
        """The plant's lockstep timeout: FROZEN_TIMEOUT while the injector holds samples
        after a stop (the plant then waits instead of advancing with zero i_r), RUN_TIMEOUT
        otherwise (a sample nobody answers, e.g. one drive_io refused to publish, costs
        that much wall time)."""
        self.lockstep_timeout(FROZEN_TIMEOUT if on else RUN_TIMEOUT)

    def lockstep_timeout(self, value: float) -> None:
        """Set the plant's lockstep timeout (s)."""
        (ok, reason), = self.graph.set_parameters("plant", {"lockstep_timeout": value})
        if not ok:
            raise WaitTimeoutError(f"plant refused lockstep_timeout {value}: {reason}")

    def release(self) -> None:
        """Have the injector forward its newest held sample and wait for its answer."""
        k0 = self.probe.k_now()
        self._command({"kind": "release"}, "the injector to release a sample")
        try:
            self.wait(lambda: self.probe.k_now() > k0, 2.0, "the released sample's answer")
        except WaitTimeoutError:
            pass     # nothing held yet (the plant is in a lockstep timeout): next round

    # -- the drives --
    def enabled(self) -> bool:
        return bool(self.probe.enable.messages) and bool(self.probe.enable.last.data)

    def stopped(self) -> bool:
        return bool(self.probe.enable.messages) and not self.probe.enable.last.data

    def trip(self) -> tuple[str, int]:
        d = self.probe.health("drive_io")
        return d.get("trip", ""), int(d.get("trip_stamp_ns", "-1") or -1)

    def ensure_running(self, phase: Phase | None = None, timeout: float = WAIT, *,
                       step: bool = True) -> int:
        """~/enable (retrying while the cause lasts, one released sample at a time) until
        drive_io passes commands again; drive_io's newest sample when it took the enable
        (its answer's stamp), or the newest answered one if it was running already.
        `timeout`: seconds without a new sample (a hung graph), not the whole wait: an
        arm that settles for thousands of periods is refused once per sample.
        step=False: after the first refusal the plant runs on (the injector holds no more
        samples), and the enable is retried once per new sample."""
        deadline = time.monotonic() + timeout
        previous = self.trip()[1]
        k_ok = self.probe.k_now()
        while not self.enabled():
            ok, reason = self.graph.call_trigger("drive_io/enable", WAIT)
            if self.probe.k_now() > k_ok:
                deadline = time.monotonic() + timeout
            k_ok = self.probe.k_now()
            if ok:
                self.enable_reason = reason
                # drive_io's own newest sample: the probe's can be newer by the time the
                # answer arrives (the plant is not frozen in every phase).
                taken = _ENABLE_STAMP.search(reason)
                if taken:
                    k_ok = int(taken.group(1)) // T_S_NS
                break
            if phase is not None:
                phase.refusals.append(reason)
            if time.monotonic() > deadline:
                raise WaitTimeoutError(f"drive_io/enable refused for {timeout:g} s with no new "
                                       f"sample: {reason}")
            if step:
                self.step_stopped()
            elif self.frozen_plant:
                self.frozen_plant = False
                self.hold(False)
                self.freeze(False)
            else:    # the next try with the next sample: an operator's pace
                k_tried = k_ok
                self.wait(lambda: self.probe.k_now() > k_tried or self.enabled(),  # noqa: B023
                          WAIT, "a new sample while the enable is refused")
        if self.frozen_plant:
            self.freeze(False)
        # A new stop has a later stamp; the cleared one reads -1 on /diagnostics, often
        # before hw/drive_enable True arrives (drive_io sends it with the next sample).
        self.wait(lambda: self.enabled() or self.trip()[1] > previous, WAIT,
                  "hw/drive_enable True")
        self.wait(lambda: self.probe.running() or self.trip()[1] > previous, WAIT,
                  "drive_io passing commands after the enable")
        return k_ok

    def step_stopped(self) -> None:
        """One more sample while stopped, so that drive_io sees whether the cause went:
        release the injector's newest held one; if the frozen plant is stuck on a sample
        nobody can answer (e.g. the lockstep current loop misses the previous tick's
        reference), let it time out once to the next sample first."""
        k0 = self.probe.k_now()
        self.release()
        if self.probe.k_now() > k0 or not self.frozen_plant:
            return
        h0 = self.newest_held()
        self.freeze(False)
        try:
            self.wait(lambda: self.held_after(h0), WAIT, "the plant to step once")
        finally:
            self.freeze(True)
        self.release()

    def newest_held(self) -> int:
        """The newest sample the injector reported holding (-1 if none)."""
        held = [d.get("k", -1) for d in (json.loads(m.data) for m in
                                         self.probe.status.messages[-50:])
                if d.get("event") == "held"]
        return max(held, default=-1)

    def wait_trip(self, previous: int, timeout: float = WAIT) -> tuple[str, int]:
        """A stop, and drive_io's report of it (a trip stamp other than `previous`)."""
        self.wait(self.stopped, timeout, "hw/drive_enable False (a stop)")
        self.wait(lambda: self.probe.health("drive_io").get("state") == "tripped"
                  and self.trip()[1] != previous, WAIT,
                  "drive_io reporting the new trip on /diagnostics")
        return self.trip()

    def run_phase(self, phase: Phase, *, queue: Callable[[], list[int]] | None = None,
                  act: Callable[[], int] | None = None,
                  queued: list[int] | None = None) -> Phase:
        """queue() (an injector fault, before the enable), enable, act() (after it;
        returns k_fault), wait for the stop; repeat when the loop stopped by itself first
        (counted as spontaneous).  `queued`: a fault queued already (the first phase)."""
        for attempt in range(1, MAX_ATTEMPTS + 1):
            phase.attempts = attempt
            try:
                previous = self.trip()[1]
                fault = queued if queued is not None and attempt == 1 else \
                    queue() if queue is not None else None
                phase.k_enable = self.ensure_running(phase)
                if act is not None:
                    phase.k_fault = act()
                phase.trip, phase.trip_stamp_ns = self.wait_trip(previous)
                if fault is not None:
                    if phase.trip.startswith(phase.expect):
                        # The injector's report comes on its own topic, maybe after the
                        # trip's (a loaded fresh-clone run read it too early: k_fault -1).
                        self.wait_applied(fault)
                    k = self.applied_at(fault)
                    phase.k_fault = -1 if k is None else k
                if self.frozen_plant:
                    # Let the plant leave the stopped sample (nobody but drive_io answers
                    # an invalid one) and reach the injector's hold, then freeze it there.
                    self.wait(lambda: self.held_after(phase.k_trip), WAIT,
                              f"the injector holding a sample after {phase.k_trip}")
                    self.freeze(True)
                    # One sample while stopped: the answer the plant gets after the stop.
                    self.step_stopped()
            except WaitTimeoutError as exc:
                phase.error = str(exc)
                return phase
            if phase.trip.startswith(phase.expect):
                return phase
            text = f"{phase.trip} at sample {phase.k_trip}"
            phase.spontaneous.append(text)
            self.spontaneous.append(f"{phase.name}: {text}")
        phase.error = (f"the loop stopped by itself before the fault in all {MAX_ATTEMPTS} "
                       f"attempts: {phase.spontaneous}")
        return phase


def fault_launcher(*, injector: bool) -> Callable[[str, str], list[str]]:
    """Console scripts, plus the injector (fault_harness.injector as a script) with the
    plant's raw outputs remapped to plant/* (a second --ros-args block), and a second
    recorder under another name."""
    def launch(package: str, executable: str) -> list[str]:
        if executable == "fault_injector":
            return [sys.executable, str(INJECTOR_SCRIPT)]
        if executable == "trial_recorder_kill":
            return default_launcher(package, "trial_recorder") + [
                "--ros-args", "-r", "__node:=trial_recorder_kill", "--"]
        cmd = default_launcher(package, executable)
        if executable == "plant" and injector:
            cmd += ["--ros-args", "-r", f"{topics.JOINT_RAW}:=plant/joint_raw",
                    "-r", f"{topics.SUPPORT_RAW}:=plant/support_raw", "--"]
        return cmd
    return launch


def fault_graph(opts: TrialOptions, *, injector: bool, kill_bag: Path | None = None,
                barrier: tuple[str, ...] | None = None) -> tuple[NodeSpec, ...]:
    """sim_graph(opts), with the injector between the plant and the drivers, a second
    recorder into kill_bag, and the plant's barrier topics as given."""
    specs = []
    for spec in sim_graph(opts):
        # The stop topics are volatile events: wait for them to be matched as well.
        if spec.name == "support_sensing":
            spec = NodeSpec(spec.name, spec.package, spec.executable, params=spec.params,
                            params_files=spec.params_files, subscribes=spec.subscribes,
                            publishes=spec.publishes + (topics.PROTECTIVE_STOP,
                                                        topics.ENABLE_INTERLOCK),
                            first_output=spec.first_output)
        if spec.name in ("drive_io", "trial_recorder"):
            hosts = spec.name == "drive_io" and opts.loop == "chained"  # support_sensing's
            spec = NodeSpec(spec.name, spec.package, spec.executable, params=spec.params,
                            params_files=spec.params_files,
                            subscribes=spec.subscribes + (topics.PROTECTIVE_STOP,
                                                          topics.ENABLE_INTERLOCK),
                            publishes=spec.publishes + ((topics.PROTECTIVE_STOP,
                                                         topics.ENABLE_INTERLOCK)
                                                        if hosts else ()),
                            first_output=spec.first_output)
        if spec.name == "plant":
            pubs, subs = spec.publishes, spec.subscribes
            if injector:
                pubs = tuple(t for t in pubs if t not in (topics.JOINT_RAW, topics.SUPPORT_RAW)
                             ) + ("plant/joint_raw", "plant/support_raw")
            if barrier is not None:
                subs = (topics.DRIVE_COMMAND, topics.DRIVE_ENABLE) + tuple(
                    t for t in barrier if t != topics.DRIVE_COMMAND)
            spec = NodeSpec(spec.name, spec.package, spec.executable,
                            params={**spec.params, **({} if barrier is None else
                                                      {"barrier_topics": list(barrier)})},
                            params_files=spec.params_files, subscribes=subs, publishes=pubs,
                            first_output=None if injector else spec.first_output)
        specs.append(spec)
    if injector:
        specs.append(NodeSpec("fault_injector", "test", "fault_injector",
                              params={"hold_on_stop": True, "use_sim_time": True},
                              subscribes=("plant/joint_raw", "plant/support_raw"),
                              publishes=(topics.JOINT_RAW, topics.SUPPORT_RAW),
                              first_output=topics.JOINT_RAW))
    if kill_bag is not None:
        rec = next(s for s in specs if s.name == "trial_recorder")
        specs.insert(1, NodeSpec("trial_recorder_kill", "exo4_drivers", "trial_recorder_kill",
                                 params={**rec.params, "output": str(kill_bag)}))
    return tuple(specs)


@dataclass
class GraphRun:
    """What a graph run left: its phases, bag(s), logs and figures."""

    phases: dict[str, Phase]
    series: Series | None
    bag: Path
    logs: dict[str, str]
    codes: dict[str, int | None]
    extra: dict[str, Any] = field(default_factory=dict)
    spontaneous: list[str] = field(default_factory=list)
    error: str = ""


def trial_options(base: Path, *, trial: str = "step_q1", duration: float = 30.0,
                  **extra: dict[str, Any]) -> TrialOptions:
    nodes: dict[str, dict[str, Any]] = {
        "plant": {"hold_at_start": True, "lockstep_timeout": RUN_TIMEOUT},
        "drive_io": {"diagnostics_period": 0.1},
        "planner": {"m_vd": [M_VD] * 3, "blend_time": 0.0},
        "trial_recorder": {"topics": RECORDED}}
    for node, values in extra.items():
        nodes[node] = {**nodes.get(node, {}), **values}
    return TrialOptions(label=base.name, trial=trial, duration=duration, k_s_la=1245.0,
                        seed=0, noise=True, record=True, bag=base / "bag",
                        lockstep_timeout=nodes["plant"].pop("lockstep_timeout", 0.2),
                        extra=nodes)


def run_graph(base: Path, specs: tuple[NodeSpec, ...],
               phases: Callable[[FaultRig, dict[str, Phase], dict[str, Any]], None], *,
               prepare: Callable[[FaultRig, dict[str, Any]], None] | None = None
               ) -> GraphRun:
    """Start the graph, run `phases`, SIGTERM the recorder, stop; read the bag."""
    graph = SimGraph(specs, run_dir=base / "logs", namespace=NS,
                     launcher=fault_launcher(
                         injector=any(s.name == "fault_injector" for s in specs)))
    out: dict[str, Phase] = {}
    extra: dict[str, Any] = {}
    rig: FaultRig | None = None
    probe: Probe | None = None
    error = ""
    try:
        graph.start()
        graph.wait_connected(WAIT)
        probe = Probe(graph.domain_id)
        rig = FaultRig(graph, probe)
        rig.wait(lambda: bool(probe.health("drive_io")), WAIT, "drive_io's /diagnostics")
        if "fault_injector" in graph.children:
            rig.wait(lambda: probe.fault_pub.get_subscription_count() > 0
                     and probe.status.subscription.get_publisher_count() > 0, WAIT,
                     "the probe and the fault injector to match")
        if prepare is not None:
            prepare(rig, extra)
        graph.start_plant(WAIT)
        rig.wait(lambda: probe.k_now() >= 20, WAIT, "the first 20 samples")
        phases(rig, out, extra)
    except (WaitTimeoutError, Exception) as exc:  # noqa: BLE001 - reported by every test
        error = f"{type(exc).__name__}: {exc}"
    finally:
        # Test 7: SIGTERM the recorder while the graph still runs.
        rec = graph.children.get("trial_recorder")
        if rec is not None and rec.running:
            extra["k_at_sigterm"] = probe.k_now() if probe is not None else -1
            if probe is not None:       # what an independent subscriber had by then
                extra["probe_dc_stamps"] = [
                    m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                    for m in list(probe.dc.messages)]
            rec.send_signal(signal.SIGTERM)
            extra["sigterm_code"] = rec.wait(60.0)
        if rig is not None:
            extra["spontaneous"] = list(rig.spontaneous)
        if probe is not None:
            extra["injector_events"] = [
                d for d in (json.loads(m.data) for m in probe.status.messages)
                if d.get("event") in ("accepted", "applied")]
        codes = graph.stop()
        if probe is not None:
            probe.close()
    logs = {name: child.output() for name, child in graph.children.items()}
    if rig is not None:
        logs.update({name: child.output() for name, child in rig.dead.items()})
        codes.update({name: child.returncode for name, child in rig.dead.items()})
    bag = base / "bag"
    series = None
    if (bag / "metadata.yaml").exists():
        try:
            series = Series.from_bag(bag)
        except KeyError as exc:         # e.g. the graph never answered a sample
            error = error or f"the bag has no {exc} messages"
    return GraphRun(phases=out, series=series, bag=bag, logs=logs, codes=codes, extra=extra,
                    spontaneous=extra.get("spontaneous", []), error=error)
