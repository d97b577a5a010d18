"""The exo4 node graph as data: which nodes, with which config files and overrides.

Two graphs: `sim_layout()` (the virtual rig `plant` with the drivers and controllers,
lockstep on the plant's /clock by default) and `rig_layout()` (the real rig,
free-running, the hardware backend, the drives disabled at start), each in one of two
loop layouts (`LOOPS`): `chained` (support_sensing, the planner and the current loop
hosted in drive_io's thread, docs/design/chained-loop.md; the rig's) or `separate` (each
its own process on topics; the lockstep simulation's default).  The launch files and
exo4-bringup are built from them.  A parameter value is a literal or refers to a launch argument
(`Arg`, `ArgVector`, `ArgEquals`); `resolve` evaluates it for given argument values.
No rclpy, no launch import here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from . import topics
from .config import load_rig
from .errors import ConfigError
from .params import rig_default

__all__ = ["Arg", "ArgEquals", "ArgVector", "Argument", "CANOPEN_BACKEND", "CHAIN",
           "CONTROL_YAML", "ConfigFile", "DRIVERS_YAML", "LOOPS", "Layout", "NodeEntry",
           "SIM_YAML", "rig_layout", "resolve", "sim_layout"]

# Gates for parameters that drive_io may not declare yet: an override of an undeclared
# parameter makes a node fail at start.  exo4_drivers/test/test_rig_launch.py fails when
# a gate disagrees with what drive_io declares.
CANOPEN_BACKEND = True            # drive_io has backend 'canopen' and canopen_config
LOOPS = ("chained", "separate")   # the loop layouts (module docstring)
CHAIN = ("support_sensing", "planner", "current_loop")   # drive_io's `controllers`, chained


@dataclass(frozen=True)
class ConfigFile:
    """A parameters file in a package's share directory."""

    package: str
    path: tuple[str, ...]           # relative to share/<package>, e.g. ("config", "x.yaml")


SIM_YAML = ConfigFile("exo4_sim", ("config", "sim.yaml"))
CONTROL_YAML = ConfigFile("exo4_control", ("config", "control.yaml"))
DRIVERS_YAML = ConfigFile("exo4_drivers", ("config", "drivers.yaml"))

_TYPES = {"str": str, "float": float, "int": int, "bool": bool}


@dataclass(frozen=True)
class Arg:
    """The value of launch argument `name`, as `type` (str | float | int | bool)."""

    name: str
    type: str = "str"

    def __post_init__(self) -> None:
        if self.type not in _TYPES:
            raise ConfigError(f"Arg {self.name}: type must be one of {sorted(_TYPES)}, "
                              f"got {self.type!r}")


@dataclass(frozen=True)
class ArgVector:
    """A float array of `length` copies of launch argument `name` (every axis)."""

    name: str
    length: int = 3


@dataclass(frozen=True)
class ArgEquals:
    """True when launch argument `name` equals `value` (a bool parameter)."""

    name: str
    value: str


Value = Any     # a literal ROS parameter value, Arg, ArgVector or ArgEquals


@dataclass(frozen=True)
class Argument:
    """A launch argument: its default (text, as on a command line) and meaning."""

    name: str
    default: str
    description: str


@dataclass(frozen=True)
class NodeEntry:
    """One node: its executable, parameters files and overrides, and the topics it uses."""

    name: str                       # the node's name in the graph
    package: str
    executable: str
    files: tuple[ConfigFile, ...] = ()
    params: Mapping[str, Value] = field(default_factory=dict)   # after the files: they win
    when: str | None = None         # a bool launch argument that starts it
    rename: bool = True             # False: no __node remap (it would rename hosted nodes)
    subscribes: tuple[str, ...] = ()
    publishes: tuple[str, ...] = ()
    first_output: str | None = None  # a topic whose first message shows it works


@dataclass(frozen=True)
class Layout:
    """A graph: its launch arguments and its nodes (in start order)."""

    name: str
    arguments: tuple[Argument, ...]
    nodes: tuple[NodeEntry, ...]

    def __post_init__(self) -> None:
        declared = {a.name for a in self.arguments}
        for node in self.nodes:
            used = {v.name for v in node.params.values() if isinstance(v, Arg | ArgVector
                                                                         | ArgEquals)}
            used |= {node.when} if node.when else set()
            if not used <= declared:
                raise ConfigError(f"{self.name} layout, node {node.name}: launch arguments "
                                  f"{sorted(used - declared)} are not declared")

    def node(self, name: str) -> NodeEntry:
        for node in self.nodes:
            if node.name == name:
                return node
        raise ConfigError(f"{self.name} layout: no node {name!r}; it has "
                          f"{[n.name for n in self.nodes]}")

    def defaults(self) -> dict[str, str]:
        """{argument: default text}."""
        return {a.name: a.default for a in self.arguments}


def _as_bool(text: Any) -> bool:
    if isinstance(text, bool):
        return text
    if str(text).lower() in ("true", "1"):
        return True
    if str(text).lower() in ("false", "0"):
        return False
    raise ConfigError(f"expected true or false, got {text!r}")


def resolve(value: Value, args: Mapping[str, Any]) -> Any:
    """A parameter value for the launch arguments `args` (text or typed values)."""
    if isinstance(value, Arg):
        raw = args[value.name]
        return _as_bool(raw) if value.type == "bool" else _TYPES[value.type](raw)
    if isinstance(value, ArgVector):
        return [float(args[value.name])] * value.length
    if isinstance(value, ArgEquals):
        return str(args[value.name]) == value.value
    return value


_NAMESPACE = Argument("namespace", topics.DEFAULT_NAMESPACE, "robot namespace")
_RECORD = (Argument("record", "false", "start trial_recorder"),
           Argument("bag", "", "bag directory to create"))
_LOOP_IN_PLANNER = (topics.JOINT_STATES, topics.UPPER_ARM_FORCE, topics.LOWER_ARM_FORCE,
                    topics.DRIVE_ENABLE)
_RECORDED = tuple(t for t in topics.LOOP_TOPICS if t != topics.DIAGNOSTICS)


def _drive_io(files: tuple[ConfigFile, ...], params: Mapping[str, Value], *,
              rename: bool = True) -> NodeEntry:
    return NodeEntry("drive_io", "exo4_drivers", "drive_io", files, params, rename=rename,
                     subscribes=(topics.JOINT_RAW, topics.CURRENT_COMMAND),
                     publishes=(topics.JOINT_STATES, topics.DRIVE_COMMAND, topics.DRIVE_ENABLE),
                     first_output=topics.DRIVE_COMMAND)


def _support_sensing(params: Mapping[str, Value]) -> NodeEntry:
    return NodeEntry("support_sensing", "exo4_drivers", "support_sensing", (DRIVERS_YAML,),
                     params, subscribes=(topics.SUPPORT_RAW,),
                     publishes=(topics.UPPER_ARM_FORCE, topics.LOWER_ARM_FORCE),
                     first_output=topics.LOWER_ARM_FORCE)


def _planner(params: Mapping[str, Value]) -> NodeEntry:
    return NodeEntry("planner", "exo4_control", "planner", (CONTROL_YAML,), params,
                     subscribes=_LOOP_IN_PLANNER,
                     publishes=(topics.JOINT_REFERENCE, topics.HUMAN_POSITION_ESTIMATE),
                     first_output=topics.JOINT_REFERENCE)


def _current_loop(params: Mapping[str, Value]) -> NodeEntry:
    return NodeEntry("current_loop", "exo4_control", "current_loop", (CONTROL_YAML,), params,
                     subscribes=(topics.JOINT_STATES, topics.JOINT_REFERENCE,
                                 topics.DRIVE_ENABLE),
                     publishes=(topics.CURRENT_COMMAND,), first_output=topics.CURRENT_COMMAND)


def _recorder(files: tuple[ConfigFile, ...], params: Mapping[str, Value]) -> NodeEntry:
    return NodeEntry("trial_recorder", "exo4_drivers", "trial_recorder", files,
                     {**params, "output": Arg("bag")}, when="record", subscribes=_RECORDED)


def _check_loop(loop: str) -> None:
    if loop not in LOOPS:
        raise ConfigError(f"loop layout: expected one of {list(LOOPS)}, got {loop!r}")


def _loop_nodes(loop: str, files: tuple[ConfigFile, ...], drive: Mapping[str, Value], *,
                sensing: Mapping[str, Value], planner: Mapping[str, Value],
                current_loop: Mapping[str, Value]) -> list[NodeEntry]:
    """drive_io and the three controllers: as processes of their own (separate) or
    hosted by drive_io (chained: one process, so every override reaches the node that
    declares it; drive_io keeps its name, a __node remap would rename the hosted nodes)."""
    if loop == "separate":
        return [_drive_io(files, drive), _support_sensing(sensing), _planner(planner),
                _current_loop(current_loop)]
    params = {**drive, **sensing, **planner, **current_loop, "controllers": list(CHAIN)}
    files = tuple(dict.fromkeys((*files, DRIVERS_YAML, CONTROL_YAML)))
    return [NodeEntry("drive_io", "exo4_drivers", "drive_io", files, params, rename=False,
                      subscribes=(topics.JOINT_RAW, topics.SUPPORT_RAW),
                      publishes=(topics.JOINT_STATES, topics.DRIVE_COMMAND,
                                 topics.DRIVE_ENABLE, topics.UPPER_ARM_FORCE,
                                 topics.LOWER_ARM_FORCE, topics.JOINT_REFERENCE,
                                 topics.HUMAN_POSITION_ESTIMATE, topics.CURRENT_COMMAND),
                      first_output=topics.DRIVE_COMMAND)]


def sim_layout(*, loop: str = "separate") -> Layout:
    """The simulated graph: plant, drive_io, support_sensing, planner, current_loop (as
    `loop` lays them out) and, with record:=true, trial_recorder (first, so that it hears
    the first sample).  In lockstep every node but the plant runs on the plant's /clock
    (use_sim_time), which makes the planner and the current loop synchronise by stamp."""
    _check_loop(loop)
    clock = {"use_sim_time": ArgEquals("mode", "lockstep")}
    k3 = ArgVector("k_s_la")
    arguments = (
        _NAMESPACE,
        Argument("mode", "lockstep", "lockstep | free_running"),
        Argument("trial", "kuka", "kuka | step_q1..step_q4 | step_all | none"),
        Argument("duration", "0.0", "s of plant time, 0 = the trial's own length"),
        Argument("kuka_turns", "2.0", "revolutions of the KUKA circle"),
        Argument("k_s_la", repr(float(rig_default("supports.lower_arm.k_s", 0))),
                 "N/m lower-arm support stiffness (every axis) and the planner's estimate"),
        Argument("compensator", load_rig().current_loop.mode, "dob_dltc | sltc | none"),
        Argument("seed", "0", "sensor-noise seed"),
        Argument("noise", "true", "sensor noise"),
        *_RECORD)
    plant = NodeEntry(
        "plant", "exo4_sim", "plant", (SIM_YAML,),
        {"mode": Arg("mode"), "trial": Arg("trial"), "duration": Arg("duration", "float"),
         "kuka_turns": Arg("kuka_turns", "float"), "k_s_la": k3,
         "seed": Arg("seed", "int"), "noise": Arg("noise", "bool")},
        subscribes=(topics.DRIVE_COMMAND, topics.DRIVE_ENABLE),
        publishes=(topics.JOINT_RAW, topics.SUPPORT_RAW, topics.TRUE_HUMAN_POSITION),
        first_output=topics.JOINT_RAW)
    recorder = _recorder((), {**clock, "stiffness": Arg("k_s_la", "float"),
                              "compensator": Arg("compensator"), "seed": Arg("seed", "int")})
    return Layout(f"sim ({loop})", arguments, (
        recorder, plant, *_loop_nodes(loop, (DRIVERS_YAML,), clock, sensing=clock,
                                      planner={**clock, "k_hat_s_la": k3},
                                      current_loop={**clock, "mode": Arg("compensator")})))


def rig_layout(*, canopen: bool = CANOPEN_BACKEND, loop: str = "chained") -> Layout:
    """The real rig, free-running on the wall clock: drive_io with the hardware backend,
    the drives disabled at start (the operator calls ~/enable), a 10 ms stale-sample
    trip; support_sensing, the planner and the current loop (hosted in drive_io's thread,
    or `loop` separate); trial_recorder with record:=true."""
    _check_loop(loop)
    backends = "canopen (CiA 402 drives) | daq (placeholder) | topic" if canopen \
        else "daq (rig I/O, placeholder) | topic"
    arguments = [_NAMESPACE, Argument("backend", "canopen" if canopen else "daq",
                                      f"drive_io backend: {backends}")]
    drive: dict[str, Value] = {
        "backend": Arg("backend"),
        "auto_enable": False,        # the operator enables the drives (~/enable)
        "sample_timeout": 0.01,      # s: 10 periods without a raw sample -> sensor_stale
        "command_timeout": 0.05,     # s: free-running, a sample waits at most 50 ms
    }
    if canopen:
        arguments.append(Argument("canopen_config", "", "backend canopen: its configuration "
                                  "file; empty = the installed config/canopen.yaml"))
        drive["canopen_config"] = Arg("canopen_config")
    nodes = [*_loop_nodes(loop, (DRIVERS_YAML,), drive, sensing={}, planner={},
                          current_loop={}),
             _recorder((DRIVERS_YAML,), {})]
    return Layout(f"rig ({loop})", (*arguments, *_RECORD), tuple(nodes))
