"""The current loop as an in-thread controller of drive_io (entry point exo4.controllers).

`make_current_loop(context=..., rig=...)` builds a `CurrentLoopNode` in hosted mode in
drive_io's process and wraps it as an exo4_description.controller.JointController:
drive_io calls `update` on every checked sample, in its own thread, and spins the node
(parameters, ~/reset, /diagnostics, the joint_reference subscription) on the same
executor, so a parameter change is applied between two ticks, never during one.  The
node publishes current_command after drive_io's write, for the observers.  `update`
raises ControllerStop(reference_stale) when the planner's reference has been too old for
too long (exo4_control.reference_age); drive_io latches that trip in the same tick.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from exo4_description.config import RigConfig

from .current_loop_node import CurrentLoopNode

__all__ = ["InThreadCurrentLoop", "make_current_loop"]

Vec = NDArray[np.float64]


class InThreadCurrentLoop:
    """JointController around a hosted CurrentLoopNode (module docstring)."""

    name = "current_loop"

    def __init__(self, node: CurrentLoopNode) -> None:
        self.node = node
        self._update = node.hosted_update

    @property
    def nodes(self) -> Sequence[Any]:
        return (self.node,)

    def update(self, stamp_ns: int, q: Vec, dq: Vec, tau_L: Vec) -> Vec:
        return self._update(stamp_ns, q, dq, tau_L)

    def restart(self) -> None:
        self.node.request_reset()

    def publish(self, stamp_ns: int, i_r: Vec) -> None:
        self.node.publish_command(stamp_ns, i_r)

    def close(self) -> None:
        self.node.destroy_node()


def make_current_loop(*, context: Any, namespace: str = "/",
                      rig: RigConfig | None = None) -> InThreadCurrentLoop:
    """The exo4.controllers entry point `current_loop` (in the host's namespace)."""
    return InThreadCurrentLoop(CurrentLoopNode(rig=rig, hosted=True, context=context,
                                               namespace=namespace))
