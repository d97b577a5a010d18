"""`SimGraph`: the graph's processes on a private ROS domain and the node that monitors them
(connection counts, first outputs, the plant's status, trial/done, parameter services)."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

from exo4_description.ros.process import Process
from exo4_description.ros.signals import raise_if_stopped
from exo4_description.topics import DEFAULT_NAMESPACE

from exo4_description import topics

from .spec import BringupError, Launcher, NodeSpec, default_launcher

__all__ = ["SimGraph"]

# s a stopped node may take to leave the monitor's graph; its participant's goodbye comes
# at once on a clean exit, so this only bounds a lost one.
LEAVE_TIMEOUT = 5.0


class SimGraph:
    """The simulated graph's processes on one isolated ROS domain, and a monitor node.

        with SimGraph(sim_graph(opts), run_dir=path) as graph:
            graph.wait_connected(60.0)
            graph.start_plant(10.0)
            graph.wait_outputs(30.0)
            graph.wait_done(progress=print)
    """

    def __init__(self, nodes: Sequence[NodeSpec], *, run_dir: Path,
                 namespace: str = DEFAULT_NAMESPACE, domain_id: int | None = None,
                 launcher: Launcher = default_launcher, settle: float = 0.5,
                 env: Mapping[str, str] | None = None) -> None:
        names = [n.name for n in nodes]
        if len(set(names)) != len(names):
            raise BringupError(f"duplicate node names in {names}")
        self.nodes = tuple(nodes)
        self.run_dir = Path(run_dir)
        self.namespace = namespace.rstrip("/") or "/"
        self._requested_domain = domain_id
        self.domain_id = -1
        self._launcher = launcher
        self._settle = settle
        self._extra_env = dict(env or {})
        self.children: dict[str, Process] = {}           # node name -> its process
        self._ctx: Any = None
        self._node: Any = None
        self._executor: Any = None
        self.status: dict[str, dict[str, str]] = {}     # diagnostics name -> key/values
        self.status_stamp: dict[str, float] = {}        # name -> monotonic arrival
        self.first_seen: dict[str, float] = {}          # topic -> monotonic arrival
        self._first_subs: dict[str, Any] = {}
        self._clients: dict[tuple[Any, str], Any] = {}   # (type, service) -> its one client
        self.done = False
        self.t_launch = 0.0
        self.t_started = 0.0
        self.t_done = 0.0
        self._held_domain = False

    # -- life cycle --
    def __enter__(self) -> SimGraph:
        self.start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()

    def topic(self, name: str) -> str:
        """The fully qualified name of a relative topic."""
        if name.startswith("/"):
            return name
        return ("" if self.namespace == "/" else self.namespace) + "/" + name

    def start(self) -> None:
        """Allocate the domain, start the monitor and every process (in the given order)."""
        from exo4_description.ros.domains import allocate_domain_id, child_env, domain_lock_fds
        if self.run_dir.exists():
            raise BringupError(f"run folder {self.run_dir} exists already: not overwriting it")
        self.run_dir.mkdir(parents=True)
        if self._requested_domain is None:
            self.domain_id = allocate_domain_id()
            self._held_domain = True
        else:
            self.domain_id = self._requested_domain
        env = child_env(self.domain_id, self._extra_env)
        self._start_monitor()
        commands = {}
        self.t_launch = time.monotonic()
        for spec in self.nodes:
            cmd = spec.command(self._launcher, self.namespace)
            child = Process(cmd, label=spec.name, env=env,
                            log_path=self.run_dir / f"{spec.name}.log",
                            pass_fds=domain_lock_fds(self.domain_id))
            commands[spec.name] = cmd
            self.children[spec.name] = child
            child.start()
        pids = {name: c.pid for name, c in self.children.items()}
        (self.run_dir / "graph.json").write_text(json.dumps(
            {"domain_id": self.domain_id, "namespace": self.namespace, "pids": pids,
             "commands": commands}, indent=2) + "\n")

    def _start_monitor(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from exo4_description.ros.qos import DIAGNOSTICS_QOS, LATCHED_QOS
        from exo4_description.ros.spin import make_executor
        from rclpy.signals import SignalHandlerOptions
        from std_msgs.msg import Bool
        # rcl reads the discovery range when the context initialises.
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self._ctx = rclpy.Context()
        rclpy.init(context=self._ctx, domain_id=self.domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self._node = rclpy.create_node("_exo4_bringup", namespace=self.namespace,
                                       context=self._ctx)
        self._executor = make_executor(context=self._ctx)
        self._executor.add_node(self._node)
        self._node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS,
                                       self._on_diagnostics, DIAGNOSTICS_QOS)
        self._node.create_subscription(Bool, topics.TRIAL_DONE, self._on_done, LATCHED_QOS)

    def _on_diagnostics(self, msg: Any) -> None:
        now = time.monotonic()
        for st in msg.status:
            if st.hardware_id and st.hardware_id != self.namespace:
                continue
            values = {kv.key: kv.value for kv in st.values}
            values["_message"] = st.message
            self.status[st.name] = values
            self.status_stamp[st.name] = now

    def _on_done(self, msg: Any) -> None:
        if msg.data and not self.done:
            self.done = True
            self.t_done = time.monotonic()

    # -- waiting --
    def _check_children(self) -> None:
        raise_if_stopped()    # a Ctrl-C counted by bringup's StopSignals (ros.signals)
        for name, child in self.children.items():
            if not child.running:
                raise BringupError(f"{name} exited (status {child.returncode}) while the graph "
                                   f"was running; its log ({child.log_path}) ends:\n"
                                   f"{child.tail()}")

    def spin_for(self, seconds: float) -> None:
        """Run the monitor's callbacks for `seconds` (wall)."""
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            raise_if_stopped()
            self._executor.spin_once(timeout_sec=min(0.05, left))

    def wait(self, predicate: Callable[[], bool], timeout: float,
             what: Callable[[], str] | str) -> None:
        """Spin until predicate(); BringupError naming `what` after `timeout` s or when a
        child exits."""
        deadline = time.monotonic() + timeout
        for _ in range(int(timeout / 0.01) * 10 + 10):
            if predicate():
                return
            self._check_children()
            left = deadline - time.monotonic()
            if left <= 0:
                break
            self._executor.spin_once(timeout_sec=min(0.05, left))
        if predicate():
            return
        text = what() if callable(what) else what
        raise BringupError(f"timed out after {timeout:g} s waiting for {text}")

    def _wait_left(self, name: str, timeout: float) -> bool:
        """Until node `name` is out of the monitor's graph (False after `timeout` s)."""
        if self._node is None:
            return True
        node = self._node

        def gone() -> bool:
            return name not in node.get_node_names()
        deadline = time.monotonic() + timeout
        while not gone() and time.monotonic() < deadline:
            time.sleep(0.01)
        return gone()

    def expected_counts(self) -> tuple[dict[str, int], dict[str, int]]:
        """(subscribers, publishers) per fully qualified topic that the node set implies."""
        subs: dict[str, int] = {}
        pubs: dict[str, int] = {}
        for spec in self.nodes:
            for t in spec.subscribes:
                subs[self.topic(t)] = subs.get(self.topic(t), 0) + 1
            for t in spec.publishes:
                pubs[self.topic(t)] = pubs.get(self.topic(t), 0) + 1
        return subs, pubs

    def missing(self) -> list[str]:
        """What the graph still lacks (empty when connected)."""
        node = self._node
        present = {(ns.rstrip("/") or "/", name)
                   for name, ns in node.get_node_names_and_namespaces()}
        out = [f"node {spec.name}" for spec in self.nodes
               if (self.namespace, spec.name) not in present]
        subs, pubs = self.expected_counts()
        for t, n in sorted(subs.items()):
            have = node.count_subscribers(t)
            if have < n:
                out.append(f"{t}: {have}/{n} subscribers")
        for t, n in sorted(pubs.items()):
            have = node.count_publishers(t)
            if have < n:
                out.append(f"{t}: {have}/{n} publishers")
        return out + self.unmatched()

    def unmatched(self) -> list[str]:
        """Endpoints that the graph shows but that DDS has not matched yet, as far as the
        nodes report it on /diagnostics ('publishers <topic>' / 'subscribers <topic>': the
        exo4_control nodes, the plant and trial_recorder do).  A sample published before
        the match would be lost for that reader (volatile QoS), so the plant must not
        start earlier.  Every pair of the loop has at least one end that reports."""
        subs, pubs = self.expected_counts()
        out = []
        for spec in self.nodes:
            status = next((v for k, v in self.status.items()
                           if k.startswith(spec.name + ":")), None)
            if status is None:
                continue
            for t in spec.subscribes:
                have = status.get(f"publishers {t}")
                if have is not None and int(have) < pubs.get(self.topic(t), 0):
                    out.append(f"{spec.name}: {t} matched {have}/{pubs[self.topic(t)]} "
                               f"publishers")
            for t in spec.publishes:
                have = status.get(f"subscribers {t}")
                if have is not None and int(have) < subs.get(self.topic(t), 0):
                    out.append(f"{spec.name}: {t} matched {have}/{subs[self.topic(t)]} "
                               f"subscribers")
        return out

    def reporting(self) -> list[str]:
        """Nodes whose /diagnostics have not been seen yet (their match report is needed)."""
        return [spec.name for spec in self.nodes
                if not any(k.startswith(spec.name + ":") for k in self.status)]

    def wait_connected(self, timeout: float) -> None:
        """Every node in the graph and every topic connected, without a break for `settle`."""
        since: dict[str, float] = {}

        def connected() -> bool:
            if self.missing() or self.reporting():
                since.clear()
                return False
            t0 = since.setdefault("t", time.monotonic())
            return time.monotonic() - t0 >= self._settle

        self.wait(connected, timeout, lambda: "the graph to connect; missing: "
                  + (", ".join(self.missing() + [f"/diagnostics of {n}"
                                                 for n in self.reporting()])
                     or "(connected, but not yet for the settle time)"))

    def call_trigger(self, service: str, timeout: float) -> tuple[bool, str]:
        """Call a std_srvs/Trigger service (relative names are in the namespace)."""
        from std_srvs.srv import Trigger
        client = self._client(Trigger, self.topic(service))
        self.wait(client.service_is_ready, timeout, f"service {self.topic(service)}")
        future = client.call_async(Trigger.Request())
        self.wait(future.done, timeout, f"the answer of {self.topic(service)}")
        result = future.result()
        return bool(result.success), str(result.message)

    def _client(self, srv_type: Any, service: str) -> Any:
        """The one client of `service`, made at its first call and kept until `stop`: a
        client made just before its call can lose the answer on a loaded machine (the
        server sees the request before its reply writer has matched the new client's
        reader; an enable answer was lost so for 120 s)."""
        key = (srv_type, service)
        client = self._clients.get(key)
        if client is None:
            client = self._clients[key] = self._node.create_client(srv_type, service)
        return client

    def start_plant(self, timeout: float) -> None:
        """Call plant/start until it starts (it answers what it still misses)."""
        deadline = time.monotonic() + timeout
        reason = ""
        while time.monotonic() < deadline:
            ok, reason = self.call_trigger("plant/start", max(deadline - time.monotonic(), 0.5))
            if ok:
                self.t_started = time.monotonic()
                return
            self.spin_for(0.2)
        raise BringupError(f"plant/start refused for {timeout:g} s: {reason}")

    def watch_outputs(self) -> None:
        """Subscribe once to each node's first-output topic (dropped after one message)."""
        from exo4_description.ros.qos import LOOP_QOS
        from geometry_msgs.msg import WrenchStamped
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory
        types = {topics.JOINT_RAW: JointState, topics.DRIVE_COMMAND: JointState,
                 topics.LOWER_ARM_FORCE: WrenchStamped, topics.JOINT_REFERENCE: JointTrajectory,
                 topics.CURRENT_COMMAND: JointState, topics.JOINT_STATES: JointState}
        for spec in self.nodes:
            t = spec.first_output
            if t is None or t in self._first_subs or t in self.first_seen:
                continue
            if t not in types:
                raise BringupError(f"{spec.name}: no message type known for {t}")

            def seen(msg: Any, topic: str = t) -> None:
                self.first_seen.setdefault(topic, time.monotonic())
            self._first_subs[t] = self._node.create_subscription(types[t], t, seen, LOOP_QOS)

    def outputs_missing(self) -> list[str]:
        out = [f"{spec.name} ({spec.first_output})" for spec in self.nodes
               if spec.first_output is not None and spec.first_output not in self.first_seen]
        for spec in self.nodes:
            if spec.first_output is None and not any(
                    name.startswith(spec.name + ":") for name in self.status):
                out.append(f"{spec.name} (/diagnostics)")
        return out

    def wait_outputs(self, timeout: float) -> None:
        """Every node's first output seen (a topic, or its /diagnostics)."""
        self.watch_outputs()
        try:
            self.wait(lambda: not self.outputs_missing(), timeout,
                      lambda: "the first output of " + ", ".join(self.outputs_missing()))
        finally:
            for sub in self._first_subs.values():
                self._node.destroy_subscription(sub)
            self._first_subs.clear()

    def plant_status(self) -> dict[str, str]:
        """The plant's latest /diagnostics key/values (empty before the first)."""
        for name, values in self.status.items():
            if name.startswith("plant:"):
                return values
        return {}

    def wait_done(self, *, timeout: float | None = None, stall_timeout: float = 30.0,
                  progress: Callable[[dict[str, str]], None] | None = None,
                  progress_period: float = 5.0) -> None:
        """Until trial/done; progress(plant status) every progress_period s; BringupError
        when the plant's time has not moved for stall_timeout s or after `timeout`."""
        start = time.monotonic()
        last_t, last_move, last_report = -1.0, start, 0.0
        while not self.done:
            now = time.monotonic()
            if timeout is not None and now - start > timeout:
                raise BringupError(f"the trial did not end within {timeout:g} s "
                                   f"(plant: {self.plant_status().get('sim_time', '?')} s)")
            self._check_children()
            self._executor.spin_once(timeout_sec=0.05)
            status = self.plant_status()
            t = float(status.get("sim_time", "-1") or -1)
            if t > last_t:
                last_t, last_move = t, now
            elif now - last_move > stall_timeout:
                raise BringupError(f"the plant is stalled at t = {t:g} s for {stall_timeout:g} s"
                                   f" ({status.get('_message', '')})")
            if progress is not None and status and now - last_report >= progress_period:
                last_report = now
                progress(status)
        # The plant's final counts: its first /diagnostics after the end.
        self.wait(lambda: self.plant_status().get("done") == "true", 5.0,
                  "the plant's final /diagnostics")

    def wait_recorded(self, samples: int, timeout: float) -> int:
        """Until trial_recorder's /diagnostics count `samples` hw/joint_raw messages (in
        lockstep the plant does not wait for the recorder, which a busy machine starves);
        the number still missing then (0 = all, or no recorder in the graph)."""
        if not any(name in self.children for name in self._recorders()):
            return 0

        def missing() -> int:
            for name, values in self.status.items():
                if name.startswith("trial_recorder"):
                    return samples - int(values.get(f"count {topics.JOINT_RAW}", "0"))
            return samples

        try:
            self.wait(lambda: missing() <= 0, timeout, "the recorder")
        except BringupError:
            pass
        return max(0, missing())

    def set_parameters(self, node: str, values: Mapping[str, Any], *,
                       timeout: float = 10.0) -> list[tuple[bool, str]]:
        """Set parameters of one node (all at once); [(successful, reason)] per value."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        client = self._client(SetParameters, self.topic(f"{node}/set_parameters"))
        self.wait(client.service_is_ready, timeout, f"{node}/set_parameters")
        request = SetParameters.Request()
        request.parameters = [Parameter(k, value=v).to_parameter_msg()
                              for k, v in values.items()]
        future = client.call_async(request)
        self.wait(future.done, timeout, f"the answer of {node}/set_parameters")
        return [(bool(r.successful), str(r.reason)) for r in future.result().results]

    def get_parameters(self, node: str, names: Sequence[str], *,
                       timeout: float = 10.0) -> dict[str, Any]:
        """Current values of some parameters of one node."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        client = self._client(GetParameters, self.topic(f"{node}/get_parameters"))
        self.wait(client.service_is_ready, timeout, f"{node}/get_parameters")
        future = client.call_async(GetParameters.Request(names=list(names)))
        self.wait(future.done, timeout, f"the answer of {node}/get_parameters")
        return {n: parameter_value_to_python(v)
                for n, v in zip(names, future.result().values, strict=True)}

    def _recorders(self) -> list[str]:
        return [spec.name for spec in self.nodes if spec.executable == "trial_recorder"]

    def stop(self) -> dict[str, int | None]:
        """Stop every child (recorder first), the monitor; exit codes by node name.

        One child at a time, the next once the monitor has seen the last one leave the
        graph: a node deleting its DDS participant while another's endpoints go away can
        deadlock in Fast DDS 2.14 (ros.stacks, docs/howto/bringup.md).
        """
        codes: dict[str, int | None] = {}
        first = [n for n in self._recorders() if n in self.children]
        rest = [n for n in self.children if n not in first]
        for name in first + rest:
            codes[name] = self.children[name].stop(
                first_timeout=60.0 if name in first else 10.0, term_timeout=5.0)
            if codes[name] == 0:
                self._wait_left(name, LEAVE_TIMEOUT)
        if self._ctx is not None:
            try:
                if self._executor is not None:
                    self._executor.shutdown()
                if self._node is not None:
                    self._node.destroy_node()
            finally:
                self._ctx.try_shutdown()
                self._ctx = self._node = self._executor = None
                self._clients.clear()
        if self._held_domain:
            from exo4_description.ros.domains import release_domain_id
            release_domain_id(self.domain_id)
            self._held_domain = False
        return codes
