"""Helpers for tests that touch DDS (layers 2 and 3 of CONVENTIONS.md).

- Every such test gets its own ROS domain, localhost only (`ros_domain()`,
  `allocate_domain_id()`, `child_env()`: exo4_description.ros.domains, re-exported).
- `wait_for(predicate, timeout, what)` waits for a condition (spinning an executor if
  given) and fails with "timed out after Xs waiting for <what>" - never a bare sleep.
- `InProcessRos` is a fresh `rclpy.Context` on its own domain with an EventsExecutor;
  `MessageLog` collects what arrives on a topic.
- `NodeProcess` starts `python -m <module>` or a console script with
  `--ros-args -r __ns:=/exo4 -p name:=value ...`, writes its output to a file, and on
  exit sends SIGINT, then SIGTERM, then SIGKILL, each with a timeout, recording which
  one ended it (before SIGKILL it asks for the node's stacks, `stacks`).
"""

from __future__ import annotations

import contextlib
import itertools
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, Generic, TypeVar

import rclpy
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import QoSProfile

from ..errors import Exo4Error
from ..topics import DEFAULT_NAMESPACE
from .arguments import format_param, ros_arguments
from .domains import (
    DOMAIN_RANGE,
    allocate_domain_id,
    child_env,
    domain_lock_fds,
    release_domain_id,
    ros_domain,
)
from .qos import LOOP_QOS
from .spin import make_executor
from .stacks import kill_with_stacks

__all__ = ["WaitTimeoutError", "DOMAIN_RANGE", "allocate_domain_id", "release_domain_id",
           "ros_domain", "child_env", "wait_for", "InProcessRos", "MessageLog",
           "NodeProcess", "format_param", "ros_arguments"]

_log_counter = itertools.count()

M = TypeVar("M")


class WaitTimeoutError(AssertionError):
    """A condition a test waited for did not come true in time."""


def wait_for(predicate: Callable[[], bool], timeout: float, what: str, *,
             executor: Executor | None = None, poll: float = 0.01) -> None:
    """Return once `predicate()` is true; raise WaitTimeoutError naming `what` after `timeout` s.

    With an executor, each poll is one `spin_once(timeout_sec=poll)` (callbacks run while
    waiting); without one, the thread sleeps `poll` between checks.  The loop is bounded
    in time and in count (timeout / poll * 10 + 10 iterations).
    """
    deadline = time.monotonic() + timeout
    for _ in range(int(timeout / poll) * 10 + 10):
        if predicate():
            return
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            break
        if executor is not None:
            executor.spin_once(timeout_sec=min(poll, remaining))
        else:
            time.sleep(min(poll, remaining))
    if predicate():
        return
    raise WaitTimeoutError(f"timed out after {timeout:g} s waiting for {what}")


class MessageLog(Generic[M]):
    """Subscribes to `topic` and keeps what arrives (the newest `keep` messages)."""

    def __init__(self, node: Node, msg_type: type[M], topic: str, *,
                 qos: QoSProfile = LOOP_QOS, keep: int = 100_000) -> None:
        self.messages: list[M] = []
        self._keep = keep
        self.topic = topic
        self.subscription = node.create_subscription(msg_type, topic, self._store, qos)

    def _store(self, msg: M) -> None:
        self.messages.append(msg)
        if len(self.messages) > self._keep:
            del self.messages[: len(self.messages) - self._keep]

    def __len__(self) -> int:
        return len(self.messages)

    @property
    def last(self) -> M:
        if not self.messages:
            raise WaitTimeoutError(f"nothing received on {self.topic}")
        return self.messages[-1]

    def clear(self) -> None:
        self.messages.clear()


class InProcessRos:
    """A fresh rclpy Context on a private domain, with an EventsExecutor, for one test.

        with InProcessRos() as ros:
            node = ros.add(DriveIo(context=ros.context, parameter_overrides=[...]))
            probe = ros.node("probe")
            ros.wait_for(lambda: len(log) > 0, 2.0, "joint_states")
    """

    def __init__(self, *, domain_id: int | None = None, namespace: str = DEFAULT_NAMESPACE):
        self._requested = domain_id
        self.namespace = namespace
        self.domain_id = -1
        self.context = Context()
        self._executor: Executor | None = None
        self._nodes: list[Node] = []
        self._saved_range: str | None = None

    def __enter__(self) -> InProcessRos:
        self.domain_id = self._requested if self._requested is not None \
            else allocate_domain_id()
        # rcl reads the discovery range when the context initialises.
        self._saved_range = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        rclpy.init(context=self.context, domain_id=self.domain_id)
        self._executor = make_executor(context=self.context)
        return self

    @property
    def executor(self) -> Executor:
        if self._executor is None:
            raise Exo4Error("InProcessRos: use it as a context manager")
        return self._executor

    def add(self, node: Node) -> Node:
        """Spin `node` (and the nodes it hosts, `hosted_nodes`) in this test's executor;
        it is destroyed on exit."""
        self.executor.add_node(node)
        for hosted in getattr(node, "hosted_nodes", ()):
            self.executor.add_node(hosted)
        self._nodes.append(node)
        return node

    def node(self, name: str, **kwargs: Any) -> Node:
        """A plain helper node in the test's namespace, already added."""
        kwargs.setdefault("namespace", self.namespace)
        return self.add(rclpy.create_node(name, context=self.context, **kwargs))

    def wait_for(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        """`wait_for` spinning this test's executor."""
        wait_for(predicate, timeout, what, executor=self.executor)

    def spin_some(self, n: int, *, timeout_sec: float = 0.01) -> None:
        """Run up to `n` spin_once calls (each waits at most timeout_sec)."""
        for _ in range(n):
            self.executor.spin_once(timeout_sec=timeout_sec)

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        try:
            for node in reversed(self._nodes):
                for hosted in getattr(node, "hosted_nodes", ()):
                    with contextlib.suppress(Exception):
                        self.executor.remove_node(hosted)
                with contextlib.suppress(Exception):
                    self.executor.remove_node(node)
                node.destroy_node()
            if self._executor is not None:
                self._executor.shutdown()
            self.context.try_shutdown()
        finally:
            if self._saved_range is None:
                os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
            else:
                os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = self._saved_range
            if self._requested is None:
                release_domain_id(self.domain_id)


class NodeProcess:
    """A node as a child process: `python -m <module>` or a console script.

    `target` with a dot (or with module=True) is a module ("exo4_drivers.drive_io_node");
    without, a console script looked up next to the interpreter, then on PATH
    ("drive_io").  ros=False leaves out the --ros-args part.  Output (stdout
    and stderr) goes to `log_path`.  Use as a context manager; leaving it calls `stop()`.
    """

    def __init__(self, target: str, *, domain_id: int, namespace: str = DEFAULT_NAMESPACE,
                 params: Mapping[str, Any] | None = None,
                 remaps: Mapping[str, str] | None = None,
                 params_files: Sequence[str | Path] = (), args: Sequence[str] = (),
                 ros_args: Sequence[str] = (), log_dir: str | Path | None = None,
                 env: Mapping[str, str] | None = None, ros: bool = True,
                 module: bool | None = None) -> None:
        self.target = target
        if module if module is not None else "." in target:
            cmd = [sys.executable, "-m", target]
        else:
            script = Path(sys.executable).with_name(target)
            found = str(script) if script.exists() else shutil.which(target)
            if found is None:
                raise Exo4Error(f"NodeProcess: no console script {target!r} next to "
                                f"{sys.executable} or on PATH")
            cmd = [found]
        cmd += list(args)
        if ros:
            cmd += ros_arguments(namespace=namespace, params=params, remaps=remaps,
                                 params_files=params_files, extra=ros_args)
        self.cmd = cmd
        self.domain_id = domain_id
        log_root = Path(log_dir) if log_dir is not None else Path(
            tempfile.mkdtemp(prefix="exo4-node-"))
        log_root.mkdir(parents=True, exist_ok=True)
        self.log_path = log_root / f"{target.rsplit('.', 1)[-1]}-{os.getpid()}-" \
                                   f"{next(_log_counter)}.log"
        self._env = child_env(domain_id, env)
        self._proc: subprocess.Popen[bytes] | None = None
        self.ended_by: str | None = None   # "exit", "SIGINT", "SIGTERM" or "SIGKILL"

    def start(self) -> NodeProcess:
        if self._proc is not None:
            raise Exo4Error(f"NodeProcess {self.target}: already started")
        with open(self.log_path, "wb") as log:
            log.write(("$ " + " ".join(self.cmd) + "\n").encode())
            log.flush()
            # A new session: a Ctrl-C in the terminal running pytest does not reach the
            # child twice, and our signals reach only it.
            # It holds its domain's lock too (domains.domain_lock_fds).
            self._proc = subprocess.Popen(self.cmd, stdout=log, stderr=subprocess.STDOUT,
                                          stdin=subprocess.DEVNULL, env=self._env,
                                          start_new_session=True,
                                          pass_fds=domain_lock_fds(self.domain_id))
        return self

    def __enter__(self) -> NodeProcess:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()

    @property
    def pid(self) -> int:
        return self._require().pid

    @property
    def returncode(self) -> int | None:
        return self._require().poll()

    @property
    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def _require(self) -> subprocess.Popen[bytes]:
        if self._proc is None:
            raise Exo4Error(f"NodeProcess {self.target}: not started")
        return self._proc

    def output(self) -> str:
        """Everything the process has written so far."""
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def send_signal(self, sig: int) -> None:
        proc = self._require()
        if proc.poll() is None:
            proc.send_signal(sig)

    def wait(self, timeout: float) -> int | None:
        """The exit status, or None if it is still running after `timeout` s."""
        try:
            return self._require().wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def wait_for_output(self, text: str, timeout: float) -> None:
        """Wait until `text` appears in the output (or fail with the output so far)."""
        try:
            wait_for(lambda: text in self.output() or not self.running, timeout,
                     f"{text!r} in the output of {self.target}")
        except WaitTimeoutError as exc:
            raise WaitTimeoutError(f"{exc}\n--- output ---\n{self.output()}") from None
        if text not in self.output():
            raise WaitTimeoutError(f"{self.target} exited ({self.returncode}) before printing "
                              f"{text!r}\n--- output ---\n{self.output()}")

    def stop(self, *, sigint_timeout: float = 5.0, sigterm_timeout: float = 3.0,
             first: int = signal.SIGINT) -> int:
        """End the process: `first` (SIGINT), then SIGTERM, then SIGKILL; its exit status."""
        proc = self._require()
        if proc.poll() is not None:
            self.ended_by = self.ended_by or "exit"
            return proc.returncode
        steps: list[tuple[int, float]] = [(first, sigint_timeout)]
        if first != signal.SIGTERM:
            steps.append((signal.SIGTERM, sigterm_timeout))
        for sig, timeout in steps:
            proc.send_signal(sig)
            try:
                code = proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                continue
            self.ended_by = signal.Signals(sig).name
            return code
        self.ended_by = "SIGKILL"
        return kill_with_stacks(proc)   # its stacks first, in its log (ros.stacks)
