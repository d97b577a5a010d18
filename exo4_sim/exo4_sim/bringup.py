"""exo4-bringup: the simulated exo4 graph as separate processes, and the main job (`demo`).

    exo4-bringup [run] [options]   one trial: plant, drive_io, support_sensing, planner,
                                   current_loop (+ trial_recorder with --record)
    exo4-bringup demo [options]    the main job (`make demo`): the KUKA trial at
                                   k_s_la = 1245 and 312 N/m, both bags, Table 2 summary

What `run` does, in order:

1. picks a free ROS domain (unless --domain-id) with discovery limited to localhost, and
   a new run folder (never an existing one) for the child logs and graph.json;
2. starts every node as its own process (the recorder first, so that it hears the first
   sample), in the robot's namespace, with the packages' YAML defaults
   (`--params-file` drivers.yaml, control.yaml, sim.yaml) and the trial's parameters
   (`-p`, which win); in lockstep every node gets use_sim_time:=true, which makes the
   planner and the current loop synchronise by stamp, and the plant waits for ~/start;
3. waits until the graph is connected: every node is in the graph and every topic has
   as many subscribers and publishers as the node set implies, without a break for
   `settle` s; then calls plant/start (which checks its own matched endpoints too);
4. waits for every node's first output (each with the timeout and a message naming
   what is missing), then shows progress (plant time / duration, real-time factor, from
   the plant's /diagnostics) until trial/done;
5. stops the graph: the recorder first (it closes the bag and takes its stop snapshot
   of the others' parameters), then the rest; each child gets SIGINT, then SIGTERM and
   SIGKILL after timeouts.  Ctrl-C at any point does the same.

A child that dies, a stalled plant or a missed deadline ends the run with an error
naming it and the tail of its log.  `SimGraph` is the same machinery as a library (the
integration tests in test/test_graph_*.py use it).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from types import FrameType, TracebackType
from typing import Any

from exo4_description.errors import Exo4Error
from exo4_description.params import rig_default, rig_field
from exo4_description.topics import DEFAULT_NAMESPACE

from exo4_description import topics
from exo4_description.config import CurrentLoopDefaults, load_rig

from .errors import SimError
from .plant_node import DEFAULT_BARRIER

__all__ = ["BringupError", "NodeSpec", "TrialOptions", "TrialResult", "SimGraph",
           "sim_graph", "run_trial", "package_share", "installed_launcher", "installed_share",
           "main"]

# N/m: rig.yaml's (the paper's reference, Table 2) and a soft support [paper Table 2]
DEMO_STIFFNESS = (rig_default("supports.lower_arm.k_s", 0), 312.0)
DEMO_TURNS = 3.0


class BringupError(SimError):
    """The graph could not be started, did not come up, or failed while running."""


# --- where things are ---------------------------------------------------------------------
def package_share(package: str) -> Path:
    """The share directory of an exo4 package: ament index, then <prefix>/share, then source."""
    try:
        from ament_index_python.packages import get_package_share_directory
        try:
            return Path(get_package_share_directory(package))
        except Exception:  # noqa: BLE001 - not in the ament index: try the other places
            pass
    except ImportError:
        pass
    candidates = [Path(sys.prefix) / "share" / package]
    try:
        module = __import__(package)
        if module.__file__ is not None:
            candidates.append(Path(module.__file__).resolve().parents[1])
    except ImportError:
        pass
    for candidate in candidates:
        if (candidate / "package.xml").is_file():
            return candidate
    raise BringupError(f"cannot find the share directory of {package} (looked in the ament "
                       f"index and {', '.join(str(c) for c in candidates)})")


def _console_script(name: str) -> list[str]:
    found = Path(sys.executable).with_name(name)
    if found.exists():
        return [str(found)]
    import shutil
    which = shutil.which(name)
    if which is None:
        raise BringupError(f"executable {name!r} not found next to {sys.executable} or on "
                           f"PATH: is the package installed?")
    return [which]


Launcher = Callable[[str, str], list[str]]


def default_launcher(package: str, executable: str) -> list[str]:
    """The command prefix of a console script of the (editable or pip) installation."""
    return _console_script(executable)


def installed_launcher(install_base: Path) -> Launcher:
    """Run the colcon-installed executables install/<pkg>/lib/<pkg>/<exe> of `install_base`
    in a shell that has sourced install/setup.bash (as `ros2 run` would find them)."""
    setup = Path(install_base) / "setup.bash"

    def launch(package: str, executable: str) -> list[str]:
        exe = Path(install_base) / package / "lib" / package / executable
        return ["bash", "-c", f'source {shlex.quote(str(setup))} && exec "$0" "$@"', str(exe)]
    return launch


# --- what to start --------------------------------------------------------------------------
@dataclass(frozen=True)
class NodeSpec:
    """One node process: its executable, parameters and the topics it uses (relative)."""

    name: str                               # the node's name in the graph
    package: str
    executable: str
    params: Mapping[str, Any] = field(default_factory=dict)
    params_files: tuple[Path, ...] = ()
    subscribes: tuple[str, ...] = ()        # topics it must be subscribed to
    publishes: tuple[str, ...] = ()         # topics it must be publishing
    first_output: str | None = None         # a topic whose first message shows it works

    def command(self, launcher: Launcher, namespace: str) -> list[str]:
        """The full command line."""
        from exo4_description.ros.testing import format_param
        cmd = launcher(self.package, self.executable) + ["--ros-args", "-r",
                                                         f"__ns:={namespace}"]
        for path in self.params_files:
            cmd += ["--params-file", str(path)]
        for key, value in self.params.items():     # after the files: -p wins
            cmd += ["-p", f"{key}:={format_param(value)}"]
        return cmd


@dataclass(frozen=True)
class TrialOptions:
    """One simulated trial: the plant's trial and stiffness, the controller's settings."""

    label: str = "trial"
    mode: str = "lockstep"                  # lockstep | free_running
    trial: str = "kuka"
    duration: float = 0.0                   # s, 0 = the trial's own length
    kuka_turns: float = 2.0
    k_s_la: float = rig_field("supports.lower_arm.k_s", 0)  # N/m, every axis, rig.yaml's
    k_hat_s_la: float | None = None         # N/m, the planner's estimate; None = k_s_la
    m_vd: float | None = None               # kg, None = rig.yaml (b_vd follows the ratio)
    compensator: str | None = None          # dob_dltc | sltc | none; None = rig.yaml
    design: str = "arm"                     # arm (rig.yaml defaults) | paper (paper_design)
    seed: int = 0
    noise: bool = True
    perturbation: str = "default"
    record: bool = False
    bag: Path | None = None                 # the bag directory (must not exist)
    lockstep_timeout: float = 2.0           # s wall
    extra: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)  # node -> params

    def __post_init__(self) -> None:
        if self.mode not in ("lockstep", "free_running"):
            raise BringupError(f"mode: expected lockstep or free_running, got {self.mode!r}")
        if not (math.isfinite(self.k_s_la) and self.k_s_la > 0):
            raise BringupError(f"k_s_la: expected > 0 N/m, got {self.k_s_la}")
        if self.record and self.bag is None:
            raise BringupError("record: a bag path is needed")
        if self.design not in CurrentLoopDefaults.DESIGNS:
            raise BringupError(f"design: expected one of {CurrentLoopDefaults.DESIGNS}, "
                               f"got {self.design!r}")

    @property
    def lockstep(self) -> bool:
        return self.mode == "lockstep"

    def metadata(self) -> dict[str, Any]:
        """What the recorder stores as trial metadata."""
        from exo4_description.config import load_rig
        rig = load_rig()
        extra: dict[str, Any] = {}
        if self.trial == "kuka":
            # The KUKA circle the plant plays (analysis: Fig. 15 reference, tracking error).
            from exo4_description.model import ExoModel

            from .plant_node import make_trial
            from .trials import CircleMotion
            circle = make_trial("kuka", model=ExoModel(rig), kuka_turns=self.kuka_turns).motion
            if not isinstance(circle, CircleMotion):
                raise BringupError(f"the kuka trial's motion is not a circle: {circle!r}")
            extra["reference_circle"] = {
                "center": [float(v) for v in circle.centre],
                "radius": float(circle.radius), "plane": "xz"}
        return {**extra, "stiffness": self.k_s_la,
                "k_hat_s_la": self.k_s_la if self.k_hat_s_la is None else self.k_hat_s_la,
                "impedance": float(rig.planner.m_vd[0]) if self.m_vd is None else self.m_vd,
                "compensator": (rig.current_loop.mode if self.compensator is None
                                else self.compensator),
                "trial_type": {"kuka": "kuka_circle"}.get(self.trial, self.trial),
                "design": self.design,
                "seed": self.seed, "label": self.label, "mode": self.mode,
                "kuka_turns": self.kuka_turns, "noise": self.noise,
                "perturbation": self.perturbation}


_LOOP_IN_PLANNER = (topics.JOINT_STATES, topics.UPPER_ARM_FORCE, topics.LOWER_ARM_FORCE,
                    topics.DRIVE_ENABLE)


def installed_share(install_base: Path) -> Callable[[str], Path]:
    """The share directories of a colcon install (install/<pkg>/share/<pkg>)."""
    return lambda package: Path(install_base) / package / "share" / package


def sim_graph(opts: TrialOptions, *,
              share: Callable[[str], Path] = package_share) -> tuple[NodeSpec, ...]:
    """The node set of one simulated trial (recorder first when recording); `share`
    finds each package's share directory (for its config/*.yaml)."""
    sim = (share("exo4_sim") / "config" / "sim.yaml",)
    control = (share("exo4_control") / "config" / "control.yaml",)
    drivers = (share("exo4_drivers") / "config" / "drivers.yaml",)
    for f in sim + control + drivers:
        if not f.is_file():
            raise BringupError(f"missing parameter file {f}")
    clock = {"use_sim_time": True} if opts.lockstep else {}
    k3 = [float(opts.k_s_la)] * 3
    k_hat = [float(opts.k_s_la if opts.k_hat_s_la is None else opts.k_hat_s_la)] * 3
    plant_params: dict[str, Any] = {
        "mode": opts.mode, "trial": opts.trial, "duration": float(opts.duration),
        "kuka_turns": float(opts.kuka_turns), "k_s_la": k3, "seed": int(opts.seed),
        "noise": bool(opts.noise), "perturbation": opts.perturbation,
        "lockstep_timeout": float(opts.lockstep_timeout), "autostart": False}
    planner_params: dict[str, Any] = {**clock, "k_hat_s_la": k_hat}
    if opts.m_vd is not None:
        planner_params["m_vd"] = [float(opts.m_vd)] * 3
    loop_params: dict[str, Any] = dict(clock)
    loop_params.update({name: list(v) if isinstance(v, tuple) else v   # ROS arrays: lists
                        for name, v in load_rig().current_loop.design(opts.design)})
    if opts.compensator is not None:
        loop_params["mode"] = opts.compensator
    barrier = DEFAULT_BARRIER if opts.lockstep else ()
    nodes = []
    if opts.record:
        assert opts.bag is not None
        nodes.append(NodeSpec(
            "trial_recorder", "exo4_drivers", "trial_recorder",
            params={**clock, "output": str(opts.bag),
                    "trial_metadata": json.dumps(opts.metadata(), sort_keys=True)},
            subscribes=tuple(t for t in topics.LOOP_TOPICS if t != topics.DIAGNOSTICS)))
    nodes += [
        NodeSpec("plant", "exo4_sim", "plant", params=plant_params, params_files=sim,
                 subscribes=(topics.DRIVE_COMMAND, topics.DRIVE_ENABLE)
                 + tuple(t for t in barrier if t != topics.DRIVE_COMMAND),
                 publishes=(topics.JOINT_RAW, topics.SUPPORT_RAW, topics.TRUE_HUMAN_POSITION),
                 first_output=topics.JOINT_RAW),
        NodeSpec("drive_io", "exo4_drivers", "drive_io", params=dict(clock),
                 params_files=drivers, subscribes=(topics.JOINT_RAW, topics.CURRENT_COMMAND),
                 publishes=(topics.JOINT_STATES, topics.DRIVE_COMMAND, topics.DRIVE_ENABLE),
                 first_output=topics.DRIVE_COMMAND),
        NodeSpec("support_sensing", "exo4_drivers", "support_sensing", params=dict(clock),
                 params_files=drivers, subscribes=(topics.SUPPORT_RAW,),
                 publishes=(topics.UPPER_ARM_FORCE, topics.LOWER_ARM_FORCE),
                 first_output=topics.LOWER_ARM_FORCE),
        NodeSpec("planner", "exo4_control", "planner", params=planner_params,
                 params_files=control, subscribes=_LOOP_IN_PLANNER,
                 publishes=(topics.JOINT_REFERENCE, topics.HUMAN_POSITION_ESTIMATE),
                 first_output=topics.JOINT_REFERENCE),
        NodeSpec("current_loop", "exo4_control", "current_loop", params=loop_params,
                 params_files=control,
                 subscribes=(topics.JOINT_STATES, topics.JOINT_REFERENCE, topics.DRIVE_ENABLE),
                 publishes=(topics.CURRENT_COMMAND,), first_output=topics.CURRENT_COMMAND),
    ]
    out = []
    for spec in nodes:
        extra = opts.extra.get(spec.name, {})
        out.append(replace(spec, params={**spec.params, **extra}) if extra else spec)
    unknown = set(opts.extra) - {s.name for s in out}
    if unknown:
        raise BringupError(f"parameters given for unknown node(s) {sorted(unknown)}; the "
                           f"graph has {[s.name for s in out]}")
    return tuple(out)


# --- child processes ------------------------------------------------------------------------
class _Child:
    """One node process with its log file; stopped with SIGINT, SIGTERM, SIGKILL."""

    def __init__(self, spec: NodeSpec, cmd: list[str], log_path: Path,
                 env: Mapping[str, str]) -> None:
        self.spec = spec
        self.cmd = cmd
        self.log_path = log_path
        self._env = dict(env)
        self.proc: subprocess.Popen[bytes] | None = None
        self.ended_by: str | None = None

    def start(self) -> None:
        with open(self.log_path, "wb") as log:
            log.write(("$ " + shlex.join(self.cmd) + "\n").encode())
            log.flush()
            # Own session: a terminal Ctrl-C reaches bringup only, which stops us in order.
            self.proc = subprocess.Popen(self.cmd, stdout=log, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL, env=self._env,
                                         start_new_session=True)

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    @property
    def returncode(self) -> int | None:
        return None if self.proc is None else self.proc.poll()

    def send(self, sig: int) -> None:
        if self.running:
            assert self.proc is not None
            self.proc.send_signal(sig)

    def wait(self, timeout: float) -> int | None:
        if self.proc is None:
            return None
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, *, first: int = signal.SIGINT, first_timeout: float = 10.0,
             term_timeout: float = 5.0, signalled: bool = False) -> int | None:
        """End it: `first` (unless already `signalled`), then SIGTERM, then SIGKILL."""
        if self.proc is None:
            return None
        if self.proc.poll() is not None:
            self.ended_by = self.ended_by or "exit"
            return self.proc.returncode
        steps = [(first, first_timeout)] + ([(signal.SIGTERM, term_timeout)]
                                            if first != signal.SIGTERM else [])
        for i, (sig, timeout) in enumerate(steps):
            if not (i == 0 and signalled):
                self.proc.send_signal(sig)
            code = self.wait(timeout)
            if code is not None:
                self.ended_by = signal.Signals(sig).name
                return code
        self.proc.kill()
        self.ended_by = "SIGKILL"
        return self.proc.wait(timeout=10.0)

    def output(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def tail(self, lines: int = 25) -> str:
        return "\n".join(self.output().splitlines()[-lines:])


# --- the graph --------------------------------------------------------------------------
@dataclass
class TrialResult:
    """What one run measured."""

    label: str
    sim_time: float          # s plant time at the end
    wall_time: float         # s from the first sample to trial/done
    real_time_factor: float  # plant time / wall time (the plant's own measurement)
    samples: int             # samples the plant published
    steps: int
    timeouts: int            # lockstep timeouts (0 in a healthy graph)
    bag: Path | None
    run_dir: Path
    startup_time: float      # s wall from the first process to the first sample
    exit_codes: dict[str, int | None] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"label": self.label, "sim_time": self.sim_time, "wall_time": self.wall_time,
                "real_time_factor": self.real_time_factor, "samples": self.samples,
                "steps": self.steps, "timeouts": self.timeouts,
                "bag": None if self.bag is None else str(self.bag),
                "run_dir": str(self.run_dir), "startup_time": self.startup_time,
                "exit_codes": self.exit_codes}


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
        self.children: dict[str, _Child] = {}
        self._ctx: Any = None
        self._node: Any = None
        self._executor: Any = None
        self.status: dict[str, dict[str, str]] = {}     # diagnostics name -> key/values
        self.status_stamp: dict[str, float] = {}        # name -> monotonic arrival
        self.first_seen: dict[str, float] = {}          # topic -> monotonic arrival
        self._first_subs: dict[str, Any] = {}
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
        from exo4_description.ros.testing import allocate_domain_id, child_env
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
            child = _Child(spec, cmd, self.run_dir / f"{spec.name}.log", env)
            commands[spec.name] = cmd
            self.children[spec.name] = child
            child.start()
        pids = {name: c.proc.pid for name, c in self.children.items() if c.proc is not None}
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
        for name, child in self.children.items():
            if not child.running:
                raise BringupError(f"{name} exited (status {child.returncode}) while the graph "
                                   f"was running; its log ({child.log_path}) ends:\n"
                                   f"{child.tail()}")

    def spin_for(self, seconds: float) -> None:
        """Run the monitor's callbacks for `seconds` (wall)."""
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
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
        client = self._node.create_client(Trigger, self.topic(service))
        try:
            self.wait(client.service_is_ready, timeout, f"service {self.topic(service)}")
            future = client.call_async(Trigger.Request())
            self.wait(future.done, timeout, f"the answer of {self.topic(service)}")
            result = future.result()
            return bool(result.success), str(result.message)
        finally:
            self._node.destroy_client(client)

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

    def set_parameters(self, node: str, values: Mapping[str, Any], *,
                       timeout: float = 10.0) -> list[tuple[bool, str]]:
        """Set parameters of one node (all at once); [(successful, reason)] per value."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        client = self._node.create_client(SetParameters, self.topic(f"{node}/set_parameters"))
        try:
            self.wait(client.service_is_ready, timeout, f"{node}/set_parameters")
            request = SetParameters.Request()
            request.parameters = [Parameter(k, value=v).to_parameter_msg()
                                  for k, v in values.items()]
            future = client.call_async(request)
            self.wait(future.done, timeout, f"the answer of {node}/set_parameters")
            return [(bool(r.successful), str(r.reason)) for r in future.result().results]
        finally:
            self._node.destroy_client(client)

    def get_parameters(self, node: str, names: Sequence[str], *,
                       timeout: float = 10.0) -> dict[str, Any]:
        """Current values of some parameters of one node."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        client = self._node.create_client(GetParameters, self.topic(f"{node}/get_parameters"))
        try:
            self.wait(client.service_is_ready, timeout, f"{node}/get_parameters")
            future = client.call_async(GetParameters.Request(names=list(names)))
            self.wait(future.done, timeout, f"the answer of {node}/get_parameters")
            return {n: parameter_value_to_python(v)
                    for n, v in zip(names, future.result().values, strict=True)}
        finally:
            self._node.destroy_client(client)

    def stop(self) -> dict[str, int | None]:
        """Stop every child (recorder first), the monitor; exit codes by node name."""
        codes: dict[str, int | None] = {}
        first = [c for c in self.children.values() if c.spec.executable == "trial_recorder"]
        rest = [c for c in self.children.values() if c not in first]
        for child in first:
            codes[child.spec.name] = child.stop(first_timeout=60.0)
        for child in rest:
            child.send(signal.SIGINT)
        for child in rest:
            codes[child.spec.name] = child.stop(first_timeout=10.0, signalled=True)
        if self._ctx is not None:
            try:
                if self._executor is not None:
                    self._executor.shutdown()
                if self._node is not None:
                    self._node.destroy_node()
            finally:
                self._ctx.try_shutdown()
                self._ctx = self._node = self._executor = None
        if self._held_domain:
            from exo4_description.ros.testing import release_domain_id
            release_domain_id(self.domain_id)
            self._held_domain = False
        return codes


# --- one trial ------------------------------------------------------------------------------
def _progress_printer(label: str, stream: Any) -> Callable[[dict[str, str]], None]:
    def show(status: dict[str, str]) -> None:
        t = float(status.get("sim_time", "0") or 0)
        dur = float(status.get("duration", "nan") or math.nan)
        rtf = float(status.get("real_time_factor", "0") or 0)
        eta = (dur - t) / rtf if rtf > 0 and math.isfinite(dur) else math.nan
        eta_text = f", ETA {eta:.0f} s" if math.isfinite(eta) else ""
        print(f"[{label}] t = {t:7.2f} / {dur:.2f} s, real-time factor {rtf:.2f}{eta_text}",
              file=stream, flush=True)
    return show


def run_trial(opts: TrialOptions, run_dir: Path, *, namespace: str = DEFAULT_NAMESPACE,
              domain_id: int | None = None, launcher: Launcher = default_launcher,
              startup_timeout: float = 90.0, quiet: bool = False,
              stream: Any = None) -> TrialResult:
    """Start the graph of `opts`, run the trial to its end, stop the graph."""
    stream = sys.stderr if stream is None else stream
    say: Callable[[str], None] = (lambda text: None) if quiet else (
        lambda text: print(f"[{opts.label}] {text}", file=stream, flush=True))
    graph = SimGraph(sim_graph(opts), run_dir=run_dir, namespace=namespace,
                     domain_id=domain_id, launcher=launcher)
    codes: dict[str, int | None] = {}
    try:
        graph.start()
        say(f"started {len(graph.nodes)} processes on ROS domain {graph.domain_id} "
            f"(namespace {graph.namespace}); logs in {run_dir}")
        graph.wait_connected(startup_timeout)
        graph.start_plant(20.0)
        graph.wait_outputs(30.0)
        say(f"graph up ({graph.t_started - graph.t_launch:.1f} s): every node's first output "
            f"seen; {opts.mode}")
        graph.wait_done(progress=None if quiet else _progress_printer(opts.label, stream))
        status = graph.plant_status()
    finally:
        codes = graph.stop()
    bad = {k: v for k, v in codes.items() if v != 0}
    if bad:
        logs = "\n".join(f"--- {k} ({graph.children[k].log_path}):\n{graph.children[k].tail()}"
                         for k in bad)
        raise BringupError(f"node(s) exited with an error status {bad}\n{logs}")
    result = TrialResult(
        label=opts.label, sim_time=float(status["sim_time"]),
        wall_time=graph.t_done - graph.t_started,
        real_time_factor=float(status["real_time_factor"]),
        samples=int(status["samples_published"]), steps=int(status["steps"]),
        timeouts=int(status["timeouts"]), bag=opts.bag if opts.record else None,
        run_dir=run_dir, startup_time=graph.t_started - graph.t_launch, exit_codes=codes)
    say(f"done: {result.sim_time:.2f} s plant time in {result.wall_time:.1f} s wall "
        f"(real-time factor {result.real_time_factor:.3f}), {result.samples} samples, "
        f"{result.timeouts} lockstep timeouts" + (f"; bag {result.bag}" if result.bag else ""))
    (run_dir / "result.json").write_text(json.dumps(result.as_dict(), indent=2) + "\n")
    return result


# --- command line ---------------------------------------------------------------------------
def _timestamp() -> str:
    return datetime.now(UTC).strftime("%Y%m%d-%H%M%S")


def _new_folder(path: Path | None, default_name: str) -> Path:
    out = Path("results") / f"{default_name}-{_timestamp()}" if path is None else Path(path)
    if out.exists():
        raise BringupError(f"{out} exists already: not overwriting it (pick another --out)")
    return out


def _parse_extra(items: Sequence[str]) -> dict[str, dict[str, Any]]:
    import yaml
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        node, sep, rest = item.partition(":")
        name, sep2, value = rest.partition("=")
        if not (sep and sep2 and node and name):
            raise BringupError(f"--param {item!r}: expected NODE:NAME=VALUE, e.g. "
                               f"planner:m_vd=[1.0,1.0,1.0]")
        out.setdefault(node, {})[name] = yaml.safe_load(value)
    return out


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=None,
                        help="the run folder to create (must not exist); default "
                             "results/<command>-<UTC time>")
    parser.add_argument("--namespace", default=DEFAULT_NAMESPACE, help="robot namespace")
    parser.add_argument("--domain-id", type=int, default=None,
                        help="ROS domain id; default: a free one (1..100)")
    parser.add_argument("--seed", type=int, default=0, help="sensor-noise seed")
    parser.add_argument("--no-noise", action="store_true", help="noise-free sensors")
    parser.add_argument("--startup-timeout", type=float, default=90.0,
                        help="s to wait for the graph to connect")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")


def build_parser() -> argparse.ArgumentParser:
    """The exo4-bringup command line."""
    parser = argparse.ArgumentParser(
        prog="exo4-bringup", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command")
    run = sub.add_parser("run", help="one trial over real topics (the default command)")
    _common(run)
    run.add_argument("--mode", choices=("lockstep", "free_running"), default="lockstep")
    run.add_argument("--trial", default="kuka",
                     choices=("kuka", "step_q1", "step_q2", "step_q3", "step_q4", "step_all",
                              "none"))
    run.add_argument("--duration", type=float, default=0.0,
                     help="s of plant time; 0 = the trial's own length")
    run.add_argument("--turns", type=float, default=2.0, help="kuka: revolutions")
    run.add_argument("--k-s-la", type=float, default=rig_default("supports.lower_arm.k_s", 0),
                     help="N/m lower-arm support stiffness (the planner's estimate too)")
    run.add_argument("--k-hat-s-la", type=float, default=None,
                     help="N/m the planner's stiffness estimate, if not k_s_la")
    run.add_argument("--m-vd", type=float, default=None, help="kg desired mass (b = 40 m)")
    run.add_argument("--compensator", choices=("dob_dltc", "sltc", "none"), default=None)
    run.add_argument("--design", choices=CurrentLoopDefaults.DESIGNS, default="arm",
                     help="current-loop design: arm = rig.yaml's defaults (c(s) for drive + "
                          "link), paper = its current_loop.paper_design (c(s) on the drive "
                          "alone; unstable in the KUKA trial, README \"Status\")")
    run.add_argument("--record", action="store_true",
                     help="record a bag with trial_recorder (into the run folder)")
    run.add_argument("--param", action="append", default=[], metavar="NODE:NAME=VALUE",
                     help="an extra node parameter (YAML value), repeatable")
    demo = sub.add_parser("demo", help="the main job: KUKA trial at 1245 and 312 N/m, bags, "
                                       "Table 2 summary and plots")
    _common(demo)
    demo.add_argument("--turns", type=float, default=DEMO_TURNS,
                      help="revolutions of the circle per trial")
    demo.add_argument("--stiffness", type=float, nargs="+", default=list(DEMO_STIFFNESS),
                      help="N/m values of k_s_la; the first is the reference")
    demo.add_argument("--design", choices=CurrentLoopDefaults.DESIGNS, default="arm",
                      help="current-loop design (default arm: rig.yaml's defaults, stable "
                           "in this trial; paper: current_loop.paper_design, unstable here, "
                           "README \"Status\")")
    return parser


@contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM ends bringup like Ctrl-C: the graph is stopped in order."""
    def handler(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt
    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _cmd_run(ns: argparse.Namespace) -> int:
    out = _new_folder(ns.out, "bringup")
    opts = TrialOptions(
        label=ns.trial, mode=ns.mode, trial=ns.trial, duration=ns.duration,
        kuka_turns=ns.turns, k_s_la=ns.k_s_la, k_hat_s_la=ns.k_hat_s_la, m_vd=ns.m_vd,
        compensator=ns.compensator, design=ns.design, seed=ns.seed, noise=not ns.no_noise,
        record=ns.record,
        bag=out / "bag" if ns.record else None, extra=_parse_extra(ns.param))
    result = run_trial(opts, out / "logs", namespace=ns.namespace, domain_id=ns.domain_id,
                       startup_timeout=ns.startup_timeout, quiet=ns.quiet)
    print(json.dumps(result.as_dict(), indent=2))
    return 0


def _cmd_demo(ns: argparse.Namespace) -> int:
    wall0 = time.monotonic()
    out = _new_folder(ns.out, "demo")
    out.mkdir(parents=True)
    results = []
    stiffness = [float(k) for k in ns.stiffness]
    for i, k in enumerate(stiffness):
        label = f"kuka_k{k:g}"
        print(f"== exo4 demo {i + 1}/{len(stiffness)}: KUKA trial, {ns.turns:g} turns, "
              f"k_s_la = K_hat_s_la = {k:g} N/m, {ns.design} design, lockstep",
              file=sys.stderr, flush=True)
        opts = TrialOptions(label=label, trial="kuka", kuka_turns=ns.turns, k_s_la=k,
                            design=ns.design, seed=ns.seed, noise=not ns.no_noise, record=True,
                            bag=out / "bags" / label)
        (out / "bags").mkdir(exist_ok=True)
        results.append(run_trial(opts, out / "logs" / label, namespace=ns.namespace,
                                 domain_id=ns.domain_id, startup_timeout=ns.startup_timeout,
                                 quiet=ns.quiet))
    print("== exo4 demo: analysis (exo4-analyze)", file=sys.stderr, flush=True)
    reference = results[0].bag
    assert reference is not None
    analysis_dir = out / "analysis"
    cmd = _console_script("exo4-analyze") + [str(r.bag) for r in results] + [
        "--reference", str(reference), "--out", str(analysis_dir)]
    proc = subprocess.run(cmd, capture_output=True, text=True, stdin=subprocess.DEVNULL)
    (out / "analysis.log").write_text("$ " + shlex.join(cmd) + "\n" + proc.stdout + proc.stderr)
    wall = time.monotonic() - wall0
    summary = {"wall_time": wall, "runs": [r.as_dict() for r in results],
               "analysis": {"command": cmd, "returncode": proc.returncode,
                            "out": str(analysis_dir)}}
    (out / "demo.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(proc.stdout, end="")
    if proc.returncode != 0:
        print(proc.stderr, end="", file=sys.stderr)
        raise BringupError(f"exo4-analyze failed ({proc.returncode}); see {out / 'analysis.log'}")
    print(f"\nexo4 demo done in {wall:.0f} s wall; lockstep real-time factors "
          + ", ".join(f"{r.label} {r.real_time_factor:.3f}" for r in results)
          + f"\nresults: {out} (bags/, analysis/, logs/, demo.json)")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `exo4-bringup`."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] not in ("run", "demo", "-h", "--help"):
        args = ["run"] + args
    ns = build_parser().parse_args(args)
    try:
        with _sigterm_as_interrupt():
            return _cmd_demo(ns) if ns.command == "demo" else _cmd_run(ns)
    except KeyboardInterrupt:
        print("exo4-bringup: interrupted; the graph was stopped", file=sys.stderr)
        return 130
    except Exo4Error as exc:
        print(f"exo4-bringup: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
