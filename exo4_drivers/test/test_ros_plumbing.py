"""exo4_description.ros: params tables, stamps, QoS, test helpers (layer 1), and the
ParameterSet and spin wrapper on a real node in its own Context (layer 2)."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from exo4_description.errors import ConfigError
from exo4_description.params import ANY_LENGTH, Param
from exo4_description.params import param as declare
from exo4_description.ros import stamps
from exo4_description.ros.params import ParameterSet, ParamSpec, format_help, specs_of
from exo4_description.ros.qos import LATCHED_QOS, LOOP_QOS, with_deadline
from exo4_description.ros.signals import StopSignals, raise_if_stopped
from exo4_description.ros.spin import help_requested, run, spin, spin_until
from exo4_description.ros.testing import (
    DOMAIN_RANGE,
    InProcessRos,
    MessageLog,
    NodeProcess,
    WaitTimeoutError,
    allocate_domain_id,
    format_param,
    release_domain_id,
    ros_arguments,
    ros_domain,
    wait_for,
)
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from std_msgs.msg import Float64


@dataclass(frozen=True)
class DemoSettings:
    """The demo node's declarations (ROS-side defaults only: no rig needed)."""

    gain: float = declare(unit="1", default=1.0, bounds=(0.0, 10.0), runtime=True,
                        description="a gain")
    count: int = declare(int, unit="samples", default=5, bounds=(1, 100), runtime=True,
                       description="a count")
    fixed: float = declare(unit="s", default=0.5, description="a read-only value")
    vec: tuple[float, ...] = declare(shape=3, unit="m", default=(1.0, 2.0, 3.0),
                                   bounds=(-5.0, 5.0), runtime=True, description="a vector")
    mode: str = declare(str, unit="-", default="a", choices=("a", "b"), runtime=True,
                      description="a mode")
    names: tuple[str, ...] = declare(str, ANY_LENGTH, unit="-", default=("x",),
                                   choices=("x", "y"), runtime=True, description="a list")


SPECS = specs_of(DemoSettings, None)


@dataclass(frozen=True)
class Demo:
    gain: float
    count: int
    fixed: float
    vec: tuple[float, ...]
    mode: str
    names: tuple[str, ...]

    def __post_init__(self) -> None:
        if self.mode == "b" and self.count > 50:
            raise ConfigError("mode b needs count <= 50")


def cross(values: Any) -> str | None:
    return "gain must not exceed vec[2]" if values["gain"] > values["vec"][2] else None


# --- layer 1 ---------------------------------------------------------------------------
def test_param_spec_checks_values() -> None:
    """Type, length, finiteness, bounds and choices are checked with reasons naming them."""
    gain, vec, mode, names = SPECS[0], SPECS[3], SPECS[4], SPECS[5]
    assert gain.check(3.0) is None
    assert "finite" in (gain.check(math.nan) or "")
    assert "outside" in (gain.check(11.0) or "")
    assert "exactly 3" in (vec.check((1.0, 2.0)) or "")
    assert "outside" in (vec.check((1.0, 2.0, 9.0)) or "")
    assert "finite" in (vec.check((1.0, math.inf, 0.0)) or "")
    assert "one of" in (mode.check("c") or "")
    assert names.check(("x", "y", "x")) is None and "one of" in (names.check(("z",)) or "")
    with pytest.raises(ConfigError, match="default is invalid.*outside"):
        ParamSpec(Param(float, None, unit="-", description="x", default=20.0,
                        bounds=(0.0, 10.0), name="bad"), 20.0)
    with pytest.raises(ConfigError, match="default is invalid.*exactly 3"):
        ParamSpec(Param(float, 3, unit="-", description="x", default=(), name="bad"), ())


def test_param_spec_check_is_the_declarations() -> None:
    """One validator: a spec refuses exactly what its declaration's Param.check refuses,
    with the same reason (bounds as ROS enforces them)."""
    for spec in SPECS:
        for value in (spec.default, 11.0, -1, math.nan, (1.0, 2.0), (1.0, 2.0, 9.0), "c",
                      ("z",), ("x", "y")):
            assert spec.check(value) == spec.decl.check(value), (spec.name, value)
    narrowed = SPECS[0].with_bounds((0.0, 2.0))
    assert "outside" in (narrowed.check(3.0) or "") and SPECS[0].check(3.0) is None


def test_param_spec_descriptor() -> None:
    """Descriptors carry description, read_only and floating_point_range / integer_range."""
    d = SPECS[0].descriptor()
    assert d.description == "a gain [1]" and not d.read_only
    assert d.floating_point_range[0].from_value == 0.0
    assert d.floating_point_range[0].to_value == 10.0
    assert SPECS[1].descriptor().integer_range[0].to_value == 100
    assert SPECS[2].descriptor().read_only
    assert "exactly 3 values" in SPECS[3].descriptor().additional_constraints


def test_format_help_lists_every_parameter() -> None:
    """--help text: description first line, usage, each parameter with default and range."""
    text = format_help("demo", "Demo node.\nLonger text.", SPECS)
    assert text.startswith("demo: Demo node.")
    for s in SPECS:
        assert f"  {s.name} (" in text
    assert "range [0.0, 10.0]" in text and "read-only" in text


def test_stamps_round_trip() -> None:
    """ns <-> Time is exact; seconds round to the nearest ns; negative/NaN refused."""
    t = Time()
    stamps.set_stamp_ns(t, 1_700_000_000_123_456_789)
    assert (t.sec, t.nanosec) == (1_700_000_000, 123_456_789)
    assert stamps.to_nanoseconds(t) == 1_700_000_000_123_456_789
    assert stamps.to_nanoseconds(stamps.from_seconds(12.0000000015)) == 12_000_000_002
    assert stamps.to_seconds(stamps.from_nanoseconds(1_500_000_000)) == 1.5
    u = Time()
    stamps.copy_stamp(u, t)
    assert (u.sec, u.nanosec) == (t.sec, t.nanosec)
    with pytest.raises(Exception, match=">= 0"):
        stamps.set_stamp_ns(t, -1)
    with pytest.raises(Exception, match="finite"):
        stamps.set_stamp_seconds(t, math.nan)


def test_qos_profiles() -> None:
    """Loop: reliable, volatile, small depth; latched: transient local; deadline >= 3 periods."""
    assert LOOP_QOS.reliability == ReliabilityPolicy.RELIABLE
    assert LOOP_QOS.durability == DurabilityPolicy.VOLATILE and LOOP_QOS.depth <= 10
    assert LATCHED_QOS.durability == DurabilityPolicy.TRANSIENT_LOCAL and LATCHED_QOS.depth == 1
    assert with_deadline(LOOP_QOS, t_s=1e-3, periods=3).deadline.nanoseconds == 3_000_000
    assert LOOP_QOS.deadline.nanoseconds == 0          # the original is not modified
    with pytest.raises(ConfigError, match="3"):
        with_deadline(LOOP_QOS, t_s=1e-3, periods=2)


def lockable(domain: int) -> bool:
    """Another process could take `domain`'s lock now."""
    code = ("import fcntl, os, sys, tempfile\n"
            f"p = os.path.join(tempfile.gettempdir(), 'exo4-ros-domains', '{domain}.lock')\n"
            "fd = os.open(p, os.O_RDWR)\n"
            "try:\n    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)\n"
            "except OSError:\n    sys.exit(3)\nsys.exit(0)\n")
    return subprocess.run([sys.executable, "-c", code], timeout=30).returncode == 0


def test_domain_ids_are_unique_and_locked_across_processes() -> None:
    """Allocated ids are in 1..100, distinct, and another process cannot take a held one."""
    ids = [allocate_domain_id() for _ in range(5)]
    try:
        assert len(set(ids)) == 5 and all(i in DOMAIN_RANGE for i in ids)
        assert not lockable(ids[0])
    finally:
        for i in ids:
            release_domain_id(i)


def test_a_node_process_keeps_its_domain_taken(tmp_path: Path) -> None:
    """A NodeProcess inherits its domain's lock: released by the test while the process
    lives, the domain stays taken, and is free once the process has ended."""
    domain = allocate_domain_id()
    sleeper = NodeProcess("timeit", module=True, ros=False, domain_id=domain, log_dir=tmp_path,
                          args=["-n", "1", "-r", "1", "import time; time.sleep(600)"]).start()
    try:
        release_domain_id(domain)
        assert sleeper.running and not lockable(domain)
    finally:
        sleeper.stop()
    assert lockable(domain)


def stopped_script(tmp_path: Path, script: str, up: str,
                   **stop: float) -> tuple[NodeProcess, int | None]:
    """Run `script` as a process, wait for its line `up`, stop it with `stop`'s timeouts;
    the process and its exit status."""
    (tmp_path / "script_node.py").write_text(script)
    with ros_domain() as domain:
        proc = NodeProcess("script_node", module=True, ros=False, domain_id=domain,
                           log_dir=tmp_path, env={"PYTHONPATH": str(tmp_path)}).start()
        try:
            proc.wait_for_output(up, 60.0)
        finally:
            code = proc.stop(**stop)
    return proc, code


WEDGED = """
import signal, threading
from exo4_description.ros.stacks import enable_stack_dump
enable_stack_dump()
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.signal(signal.SIGTERM, signal.SIG_IGN)
def wedged_in_shutdown():
    print("deaf to SIGINT and SIGTERM", flush=True)
    threading.Event().wait()   # blocked for ever, as a stuck shutdown
wedged_in_shutdown()
"""


def test_a_process_that_will_not_stop_leaves_its_stacks_before_sigkill(tmp_path: Path) -> None:
    """NodeProcess.stop of a process deaf to SIGINT and SIGTERM: its stacks in its log
    (where it is stuck), then SIGKILL."""
    proc, code = stopped_script(tmp_path, WEDGED, "deaf to SIGINT",
                                first_timeout=0.5, term_timeout=0.5)
    assert (code, proc.ended_by) == (-signal.SIGKILL, "SIGKILL"), proc.output()
    assert "in wedged_in_shutdown" in proc.output(), proc.output()


HUNG_TEARDOWN = """
import sys, threading
from rclpy.node import Node
from exo4_description.ros.spin import run

class HangsInTeardown(Node):
    def __init__(self):
        super().__init__("hangs_in_teardown")
        print("hangs_in_teardown up", flush=True)

    def destroy_node(self):   # stands in for Fast DDS's deadlock in the participant's delete
        threading.Event().wait()

sys.exit(run(HangsInTeardown, name="hangs_in_teardown", description="", teardown_timeout=1.0))
"""


def test_a_teardown_that_hangs_ends_itself_with_its_stacks(tmp_path: Path) -> None:
    """run(): a node whose teardown never returns prints its stacks and exits 1 after
    teardown_timeout, on its own, after the SIGINT (no SIGTERM or SIGKILL needed)."""
    proc, code = stopped_script(tmp_path, HUNG_TEARDOWN, "hangs_in_teardown up",
                                first_timeout=60.0)
    assert (code, proc.ended_by) == (1, "SIGINT"), proc.output()
    assert "Timeout" in proc.output() and "in destroy_node" in proc.output(), proc.output()


def test_stop_signals_count_a_sigint_that_arrives_while_messages_do() -> None:
    """While a stream arrives, each SIGINT is counted and raise_if_stopped raises (Python's
    own KeyboardInterrupt is lost there: ros.signals); without StopSignals it is a no-op."""
    raise_if_stopped()
    with InProcessRos() as ros:
        node = ros.node("stream")
        pub = node.create_publisher(Float64, "stream", LOOP_QOS)
        got = MessageLog(node, Float64, "stream")
        for _ in range(5):
            with StopSignals() as stop:
                seen = len(got)
                for _ in range(100_000):
                    pub.publish(Float64())
                    ros.executor.spin_once(timeout_sec=0.001)
                    if len(got) > seen + 20 and stop.count == 0:
                        os.kill(os.getpid(), signal.SIGINT)
                    try:
                        raise_if_stopped()
                    except KeyboardInterrupt:
                        break
                assert stop.count == 1 and len(got) > seen + 20


def test_wait_for_names_what_did_not_arrive() -> None:
    """wait_for returns as soon as the predicate holds, else fails naming what it waited for."""
    calls = []
    wait_for(lambda: calls.append(1) or len(calls) >= 3, 1.0, "three calls")
    assert len(calls) == 3
    with pytest.raises(WaitTimeoutError, match="waiting for the impossible"):
        wait_for(lambda: False, 0.05, "the impossible")


def test_command_line_helpers() -> None:
    """-p values are YAML (quoted strings, lowercase bools, lists); --help is detected."""
    assert format_param(True) == "true" and format_param("topic") == '"topic"'
    assert format_param(5) == "5" and format_param(2.0) == "2.0" and format_param(1e-5) == "1e-05"
    assert format_param(np.array([1.0, 2.5])) == "[1.0, 2.5]"
    args = ros_arguments(params={"a": 1.5})
    assert args == ["--ros-args", "-r", "__ns:=/exo4", "-p", "a:=1.5"]
    assert help_requested(["--help"]) == (True, [])
    assert help_requested(["prog", "--ros-args", "-p", "x:=1"]) == (False, [])
    assert help_requested(["prog", "-x"]) == (False, ["-x"])


def test_run_help_and_bad_arguments_do_not_init_ros(capsys: pytest.CaptureFixture[str]) -> None:
    """run(): --help prints the table and returns 0, unknown args return 2, no rclpy.init."""
    def factory() -> rclpy.node.Node:
        raise AssertionError("the node must not be built for --help")
    assert run(factory, ["--help"], name="demo", description="Demo.", parameters=SPECS) == 0
    assert "gain (double" in capsys.readouterr().out
    assert run(factory, ["--bogus"], name="demo", description="Demo.") == 2
    assert "unknown arguments" in capsys.readouterr().err
    assert not rclpy.ok()


def test_run_reports_a_configuration_error(capsys: pytest.CaptureFixture[str],
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """A node factory raising an Exo4Error: exit status 1, reason on stderr, ROS shut down."""
    domain = allocate_domain_id()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

    def factory() -> rclpy.node.Node:
        raise ConfigError("t_s must be > 0")
    try:
        assert run(factory, ["prog"], name="demo", description="Demo.") == 1
    finally:
        release_domain_id(domain)
    assert "demo: t_s must be > 0" in capsys.readouterr().err
    assert not rclpy.ok()


# --- layer 2 ---------------------------------------------------------------------------
def make_set(ros: InProcessRos, overrides: list[Parameter] | None = None
             ) -> tuple[rclpy.node.Node, ParameterSet[Demo], list[tuple[Demo, Demo]]]:
    node = ros.node("demo", parameter_overrides=overrides or [])
    changes: list[tuple[Demo, Demo]] = []
    pset = ParameterSet(node, SPECS, build=lambda v: Demo(**v), check=cross,
                        on_change=lambda old, new: changes.append((old, new)))
    return node, pset, changes


def test_parameter_set_refuses_bad_values_and_keeps_the_old_one() -> None:
    """Each kind of bad value is refused with a reason; the frozen value is unchanged."""
    with InProcessRos() as ros:
        node, pset, changes = make_set(ros)
        before = pset.value
        cases = {
            "gain": (Parameter("gain", value=math.nan), ""),
            "vec": (Parameter("vec", value=[1.0, 2.0]), "exactly 3"),
            "vec_nan": (Parameter("vec", value=[1.0, math.nan, 3.0]), "finite"),
            "mode": (Parameter("mode", value="c"), "one of"),
            "fixed": (Parameter("fixed", value=0.7), "read-only"),
            "cross": (Parameter("gain", value=4.0), "gain must not exceed vec[2]"),
            "build": (Parameter("count", value=60), ""),
            "type": (Parameter("mode", value=3), "type"),
        }
        node.set_parameters([Parameter("mode", value="b")])   # so count=60 breaks build()
        before = pset.value
        for label, (param, words) in cases.items():
            result = node.set_parameters([param])[0]
            assert not result.successful, label
            assert words in result.reason, (label, result.reason)
        assert "mode b needs count <= 50" in node.set_parameters(
            [Parameter("count", value=60)])[0].reason
        assert pset.value == before
        assert node.get_parameter("gain").value == 1.0
        assert len(changes) == 1                       # only the mode change went through


def test_parameter_set_accepts_good_values_and_swaps_a_new_object() -> None:
    """A valid change builds a new frozen object; an int for a double is taken as a double."""
    with InProcessRos() as ros:
        node, pset, changes = make_set(ros)
        old = pset.value
        assert node.set_parameters([Parameter("gain", value=2)])[0].successful
        assert pset.value.gain == 2.0 and isinstance(pset.value.gain, float)
        assert old.gain == 1.0 and changes == [(old, pset.value)]
        assert node.set_parameters([Parameter("vec", value=[0.0, 0.0, 4.5])])[0].successful
        assert pset.value.vec == (0.0, 0.0, 4.5)


def test_parameter_set_never_refuses_names_it_does_not_own() -> None:
    """use_sim_time and other parameters pass through untouched."""
    with InProcessRos() as ros:
        node, pset, _ = make_set(ros)
        assert node.set_parameters([Parameter("use_sim_time", value=True)])[0].successful
        node.declare_parameter("other", 1.0)
        assert node.set_parameters([Parameter("other", value=-1e9)])[0].successful
        assert pset.value.gain == 1.0


def test_parameter_set_checks_start_up_overrides() -> None:
    """A bad override makes the constructor raise ConfigError with the reason."""
    with InProcessRos() as ros:
        node, pset, _ = make_set(ros, [Parameter("gain", value=3.0)])
        assert pset.value.gain == 3.0
    with InProcessRos() as ros, pytest.raises(ConfigError, match="gain must not exceed"):
        make_set(ros, [Parameter("gain", value=3.5), Parameter("vec", value=[0.0, 0.0, 1.0])])
    with InProcessRos() as ros, pytest.raises(ConfigError, match="count"):
        make_set(ros, [Parameter("count", value=500)])
    with InProcessRos() as ros, pytest.raises(ConfigError, match="type double"):
        make_set(ros, [Parameter("gain", value=2)])


@pytest.mark.timeout(30)
def test_spin_runs_callbacks_and_returns_on_shutdown() -> None:
    """spin(node) runs a pub/sub round trip and returns once the context shuts down."""
    with InProcessRos() as ros:
        node = rclpy.create_node("spinner", context=ros.context)
        got: list[float] = []
        pub = node.create_publisher(Float64, "ping", LOOP_QOS)

        def on_ping(msg: Float64) -> None:
            got.append(msg.data)
            if len(got) >= 5:
                ros.context.try_shutdown()
        node.create_subscription(Float64, "ping", on_ping, LOOP_QOS)
        node.create_timer(0.01, lambda: pub.publish(Float64(data=1.0)))
        spin(node)
        assert len(got) >= 5 and not ros.context.ok()
        node.destroy_node()


@pytest.mark.timeout(30)
def test_spin_until_is_bounded() -> None:
    """spin_until returns True when the predicate holds and False at its timeout."""
    with InProcessRos() as ros:
        node = ros.node("ticker")
        ticks: list[int] = []
        node.create_timer(0.005, lambda: ticks.append(1))
        assert spin_until(ros.executor, lambda: len(ticks) >= 3, timeout=5.0)
        assert not spin_until(ros.executor, lambda: False, timeout=0.05)
        with pytest.raises(Exception, match="timeout_sec"):
            spin(node, timeout_sec=0.0)


def test_in_process_ros_restores_the_environment() -> None:
    """InProcessRos sets LOCALHOST discovery only for its duration."""
    saved = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    with InProcessRos() as ros:
        assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
        assert ros.domain_id in DOMAIN_RANGE
    assert os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == saved
