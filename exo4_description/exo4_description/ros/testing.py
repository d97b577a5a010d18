"""Helpers for tests that touch DDS (layers 2 and 3 of CONVENTIONS.md).

- Every such test gets its own ROS domain, localhost only (`ros_domain()`,
  `allocate_domain_id()`, `child_env()`: exo4_description.ros.domains, re-exported).
- `wait_for(predicate, timeout, what)` waits for a condition (spinning an executor if
  given) and fails with "timed out after Xs waiting for <what>" - never a bare sleep.
- `InProcessRos` is a fresh `rclpy.Context` on its own domain with an EventsExecutor;
  `MessageLog` collects what arrives on a topic.
- `NodeProcess` starts `python -m <module>` or a console script with
  `--ros-args -r __ns:=/exo4 -p name:=value ...` on the test's domain; starting,
  stopping and the log are `process.Process`'s (a child never outlives the test).
"""

from __future__ import annotations

import contextlib
import itertools
import os
import shutil
import sys
import tempfile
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
from .process import Process
from .qos import LOOP_QOS
from .spin import make_executor
from .waiting import WaitTimeoutError, wait_for

__all__ = ["WaitTimeoutError", "DOMAIN_RANGE", "allocate_domain_id", "release_domain_id",
           "ros_domain", "child_env", "wait_for", "InProcessRos", "MessageLog",
           "NodeProcess", "format_param", "ros_arguments"]

_log_counter = itertools.count()

M = TypeVar("M")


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


class NodeProcess(Process):
    """A node as a child process (`Process`): `python -m <module>` or a console script,
    on `domain_id` (`child_env`, holding the domain's lock).

    `target` with a dot (or with module=True) is a module ("exo4_drivers.drive_io_node");
    without, a console script looked up next to the interpreter, then on PATH
    ("drive_io").  ros=False leaves out the --ros-args part.  Its log goes to `log_dir`
    (default: a new temporary folder).
    """

    def __init__(self, target: str, *, domain_id: int, namespace: str = DEFAULT_NAMESPACE,
                 params: Mapping[str, Any] | None = None,
                 remaps: Mapping[str, str] | None = None,
                 params_files: Sequence[str | Path] = (), args: Sequence[str] = (),
                 ros_args: Sequence[str] = (), log_dir: str | Path | None = None,
                 env: Mapping[str, str] | None = None, ros: bool = True,
                 module: bool | None = None) -> None:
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
        self.target = target
        self.domain_id = domain_id
        log_root = Path(log_dir) if log_dir is not None else Path(
            tempfile.mkdtemp(prefix="exo4-node-"))
        name = target.rsplit(".", 1)[-1]
        super().__init__(cmd, label=target, env=child_env(domain_id, env),
                         log_path=log_root / f"{name}-{os.getpid()}-{next(_log_counter)}.log",
                         pass_fds=domain_lock_fds(domain_id))

    def start(self) -> NodeProcess:
        super().start()
        return self

    def __enter__(self) -> NodeProcess:
        return self.start()
