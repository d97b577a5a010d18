"""The one executor wrapper every exo4 node and test uses, and the Jazzy `main()` pattern.

`spin()` loops `spin_once(timeout_sec=SPIN_TIMEOUT)` on an EventsExecutor while the
context is ok; `run()` is every node's `main()`, and answers `--help` before
`rclpy.init`.  Why the wrapper: docs/design/spin.md.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Sequence

import rclpy
from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from ..errors import Exo4Error
from .params import ParamSpec, format_help
from .signals import StopSignals, raise_if_stopped
from .stacks import TEARDOWN_TIMEOUT, enable_stack_dump, teardown_watchdog

__all__ = ["SPIN_TIMEOUT", "make_executor", "spin", "spin_until", "run", "help_requested"]

# s. Bounds how long a SIGINT/SIGTERM or a context shutdown waits to be noticed; a
# callback that is ready runs at once, so this does not limit the loop rate.
SPIN_TIMEOUT = 0.1

ParamSource = Sequence[ParamSpec] | Callable[[], Sequence[ParamSpec]]


def make_executor(*, context: Context | None = None) -> Executor:
    """A new EventsExecutor on `context` (the default context if None).

    Use it only through `spin()` / `spin_until()` or `spin_once` with a finite timeout.
    """
    from rclpy.experimental import EventsExecutor
    return EventsExecutor(context=context)


def _executor_for(target: Node | Executor) -> tuple[Executor, Context, bool]:
    if isinstance(target, Node):
        executor = make_executor(context=target.context)
        executor.add_node(target)
        # Nodes a node hosts in its thread (drive_io's in-thread controller: its
        # parameters, services and diagnostics run on the same executor).
        for hosted in getattr(target, "hosted_nodes", ()):
            executor.add_node(hosted)
        return executor, target.context, True
    context = getattr(target, "context", None)
    if context is None:
        raise Exo4Error("spin: the executor has no context; pass a Node or an EventsExecutor")
    return target, context, False


def spin(target: Node | Executor, *, timeout_sec: float = SPIN_TIMEOUT) -> None:
    """Run callbacks until the target's context shuts down.

    `target` is a node (an EventsExecutor is made for it and shut down afterwards) or an
    executor that already holds the nodes.  It returns normally once the context is
    shut down (SIGTERM, `try_shutdown()` from a callback); SIGINT surfaces as
    KeyboardInterrupt.  `run()` treats both as a clean exit.
    """
    if not timeout_sec > 0:
        raise Exo4Error(f"spin: timeout_sec must be > 0 (EventsExecutor busy-loops "
                        f"without one), got {timeout_sec}")
    executor, context, owned = _executor_for(target)
    try:
        while context.ok():
            raise_if_stopped()   # a SIGINT / SIGTERM counted by run()'s StopSignals
            try:
                executor.spin_once(timeout_sec=timeout_sec)
            except ExternalShutdownException:
                break  # the context was shut down (SIGTERM, try_shutdown): stop spinning
            except (KeyboardInterrupt, SystemExit):
                raise
            except Exception as exc:
                if context.ok() and "Unable to convert call argument" in str(exc):
                    # Measured with rclpy 7.1.6: a SIGINT that lands while pybind11
                    # converts a callback argument surfaces as this RuntimeError, before
                    # the context is down.  It is the Ctrl-C; report it as such.
                    raise KeyboardInterrupt from exc
                if context.ok():
                    raise
                # Measured with rclpy 7.1.6: when SIGINT/SIGTERM shuts the context down
                # while messages are arriving, EventsExecutor.spin_once sometimes raises
                # a RuntimeError ("Unable to convert call argument '0' to Python object")
                # instead of KeyboardInterrupt.  The shutdown is what happened; say so.
                print(f"spin: ignoring {type(exc).__name__} from the executor during "
                      f"shutdown: {exc}", file=sys.stderr)
                break
    finally:
        if owned:
            executor.shutdown()


def spin_until(executor: Executor, predicate: Callable[[], bool], *, timeout: float,
               max_callbacks: int = 1_000_000, step: float = 0.01) -> bool:
    """Spin until `predicate()` is true; False when `timeout` (s) or the count bound is hit.

    Bounded in both wall time and number of `spin_once` calls, as tests require.
    """
    deadline = time.monotonic() + timeout
    for _ in range(max_callbacks):
        if predicate():
            return True
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            break
        executor.spin_once(timeout_sec=min(step, remaining))
    return bool(predicate())


def help_requested(args: Sequence[str] | None) -> tuple[bool, list[str]]:
    """(whether -h/--help was given, the other non-ROS arguments) of a command line.

    With `args` None the process's `sys.argv` is used and its program name dropped.
    """
    argv = list(sys.argv if args is None else args)
    user = remove_ros_args(argv)
    if args is None or (user and user[0] == argv[0] and not user[0].startswith("-")):
        user = user[1:]
    wants = any(a in ("-h", "--help") for a in user)
    return wants, [a for a in user if a not in ("-h", "--help")]


def run(node_factory: Callable[[], Node], args: Sequence[str] | None = None, *,
        name: str, description: str, parameters: ParamSource = (),
        teardown_timeout: float = TEARDOWN_TIMEOUT) -> int:
    """The `main()` of every exo4 node (the Jazzy pattern of CONTRIBUTING.md); exit status.

    --help prints `description` and the parameter table and returns 0 before rclpy.init.
    Unknown non-ROS arguments return 2.  A node that cannot start because of its own
    configuration (an Exo4Error, e.g. a refused parameter override) returns 1 with the
    reason on stderr.  SIGINT and SIGTERM return 0 after destroying the node; they only
    count (signals.StopSignals, no rclpy handlers), so the context is still up while the
    node is destroyed and its teardown can publish (drive_io's drives off).  A teardown
    (destroy_node, rclpy shutdown) still running after `teardown_timeout` s prints every
    thread's stack and exits 1 (`stacks.teardown_watchdog`).
    """
    wants_help, extra = help_requested(args)
    if wants_help:
        specs = parameters() if callable(parameters) else parameters
        try:
            print(format_help(name, description, specs), flush=True)
        except BrokenPipeError:  # `drive_io --help | head`: the reader left, not an error
            # As the Python docs advise: point stdout at devnull so the exit flush is quiet.
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    if extra:
        print(f"{name}: unknown arguments {extra}; parameters go after --ros-args -p "
              f"name:=value (see {name} --help)", file=sys.stderr)
        return 2
    enable_stack_dump()   # `kill -USR1 <pid>`: every thread's stack in the log (stacks)
    node: Node | None = None
    status = 0
    with StopSignals():
        rclpy.init(args=None if args is None else list(args),
                   signal_handler_options=SignalHandlerOptions.NO)
        try:
            node = node_factory()
            spin(node)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except Exo4Error as exc:
            print(f"{name}: {exc}", file=sys.stderr)
            status = 1
        finally:
            with teardown_watchdog(teardown_timeout):   # a DDS teardown that deadlocks ends
                if node is not None:
                    node.destroy_node()
                rclpy.try_shutdown()
    return status
