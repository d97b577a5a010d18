"""The current loop as a chainable controller of drive_io (entry point exo4.controllers).

Reads q, dq, tau_L and the reference q_r, provides i_r (eq. 25) and `limited`, the
direction of its own saturation per joint (drive_io adds its supervision's after the
write; the planner's realizable reference reads it in the next tick).  Chained after the
planner, q_r is the planner's of the same tick and joint_reference is not subscribed;
alone, q_r is the latest joint_reference received and a stale one trips
reference_stale (exo4_control.reference_age).  The hosted `CurrentLoopNode` keeps its
name, parameters, ~/reset and /diagnostics; it publishes current_command after the write.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from exo4_description.controller import HostedNode, Interfaces
from numpy.typing import NDArray

from exo4_description.config import RigConfig

from .current_loop_node import CurrentLoopNode

__all__ = ["ChainedCurrentLoop", "make_current_loop"]

Vec = NDArray[np.float64]


class ChainedCurrentLoop(HostedNode):
    """ChainableController around a hosted CurrentLoopNode (module docstring)."""

    name = "current_loop"
    interfaces = Interfaces(state=("q", "dq", "tau_L"), reference=("q_r",),
                            provides=("i_r", "limited"))

    def __init__(self, node: CurrentLoopNode) -> None:
        super().__init__(node)
        self._q_r: Vec | None = None

    def configure(self, values: Mapping[str, Vec], *, chained: bool) -> None:
        self._q, self._dq, self._tau = values["q"], values["dq"], values["tau_L"]
        self._i_r = values["i_r"]
        self._limited = values["limited"]
        self._q_r = values["q_r"] if chained else None
        if chained:
            self.node.chain()

    def update(self, stamp_ns: int) -> None:
        node = self.node
        try:
            node.hosted_update(stamp_ns, self._q, self._dq, self._tau, self._i_r, self._q_r)
        finally:       # a stop is raised after i_r is written
            np.multiply(np.sign(self._i_r), node.core.saturated, out=self._limited)

    def publish(self, stamp_ns: int) -> None:
        self.node.publish_command(stamp_ns, self._i_r)


def make_current_loop(*, context: Any, namespace: str = "/",
                      rig: RigConfig | None = None) -> ChainedCurrentLoop:
    """The exo4.controllers entry point `current_loop` (in the host's namespace)."""
    return ChainedCurrentLoop(CurrentLoopNode(rig=rig, hosted=True, context=context,
                                              namespace=namespace))
