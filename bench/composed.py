"""drive_io and current_loop composed in one process on one EventsExecutor.

    python bench/composed.py [--nodes MOD:CLASS,...] --ros-args -r __ns:=/exo4 [-p ...]

The alternative process layout to the default (one process per node): the two nodes of
the 1 kHz path share a process, a context (one DDS participant: Fast DDS delivers
between them intra-process) and one executor thread, so joint_states -> current_loop
-> current_command -> drive_io costs two callbacks instead of two inter-process hops.
The node classes are the real ones, instantiated unchanged (`--nodes` names them as
module:Class; a module alone means "the one rclpy Node subclass defined in it").
Global `--ros-args` (namespace, `-p` parameters) apply to every node, as one process's
arguments do; node-specific parameters go in a `--params-file` with per-node sections.

`--inline` (a prototype of the ros2_control-like layout, for the benchmark only): drive_io
hands each joint_states message to current_loop's callback directly, and current_loop hands
its current_command to drive_io's callback directly, *before* either is published over
DDS for the observers (recorder, planner).  The two loop subscriptions stay (the nodes'
diagnostics report them): their DDS copies arrive after the answer and are dropped as
already answered (current_loop `duplicates`, drive_io `late_commands`).  The
critical path is then hw/joint_raw -> drive_io's sample work -> the current loop ->
drive_io's command checks -> hw/drive_command, one thread, no DDS in between.

The loop ends on SIGINT (KeyboardInterrupt) or SIGTERM (context shutdown), then the
nodes are destroyed in reverse order (drive_io last, so it disables the drives last).
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import sys
from collections.abc import Callable
from typing import Any

import rclpy
from exo4_description.ros.spin import make_executor, spin
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import JointState

__all__ = ["DEFAULT_NODES", "node_class", "main"]

DEFAULT_NODES = ("exo4_drivers.drive_io_node:DriveIo", "exo4_control.current_loop_node")


def node_class(spec: str) -> type[Node]:
    """The Node subclass named by 'module:Class', or the only one defined in 'module'."""
    module_name, _, class_name = spec.partition(":")
    module = importlib.import_module(module_name)
    if class_name:
        cls = getattr(module, class_name)
    else:
        found = [c for _, c in inspect.getmembers(module, inspect.isclass)
                 if issubclass(c, Node) and c is not Node and c.__module__ == module_name]
        if len(found) != 1:
            raise SystemExit(f"composed: {module_name} defines {len(found)} Node classes "
                             f"({[c.__name__ for c in found]}); name one as {module_name}:Class")
        cls = found[0]
    if not (isinstance(cls, type) and issubclass(cls, Node)):
        raise SystemExit(f"composed: {spec} is not an rclpy Node class")
    return cls


def inline(drive_io: Any, current_loop: Any) -> None:
    """--inline: call the loop's callbacks directly, then publish for the observers.
    Reaches into the two nodes' private publishers and callbacks: a benchmark prototype."""
    js_pub, cmd_pub = drive_io._js_pub, current_loop._pub
    on_state, on_command = current_loop._on_joint_state, drive_io._on_command
    publish_state, publish_command = js_pub.publish, cmd_pub.publish

    def state_then_publish(msg: JointState) -> None:
        on_state(msg)
        publish_state(msg)

    def command_then_publish(msg: JointState) -> None:
        on_command(msg)
        publish_command(msg)

    js_pub.publish = state_then_publish
    cmd_pub.publish = command_then_publish


def main(argv: list[str] | None = None) -> int:
    from rclpy.utilities import remove_ros_args
    full = list(sys.argv if argv is None else argv)
    p = argparse.ArgumentParser(prog="composed", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--nodes", default=",".join(DEFAULT_NODES),
                   help="comma-separated module:Class list, built in this order")
    p.add_argument("--inline", action="store_true",
                   help="drive_io calls current_loop directly (the default two nodes only)")
    args = p.parse_args(remove_ros_args(full)[1:])
    classes = [node_class(s) for s in args.nodes.split(",") if s]
    rclpy.init(args=full)
    nodes: list[Node] = []
    executor = make_executor()
    try:
        for cls in classes:
            factory: Callable[[], Node] = cls  # the exo4 nodes take keyword options only
            nodes.append(factory())
            executor.add_node(nodes[-1])
        if args.inline:
            if [type(n).__name__ for n in nodes] != ["DriveIo", "CurrentLoopNode"]:
                raise SystemExit("composed: --inline needs the default --nodes")
            inline(*nodes)
        spin(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in reversed(nodes):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
