"""The planner as a chainable controller of drive_io (entry point exo4.controllers).

Reads q, dq and the support forces f_h_ua, f_h_la; provides q_r, dq_r, ddq_r (eq. 24)
and x_hat_h_la (eq. 22).  It also reads `limited` as the previous tick left it: the
realizable reference that keeps q_r from winding up while a joint is saturated
(exo4_control.planner).  Chained after support_sensing, the forces are those of the
same sample and their topics are off; otherwise the latest received.  The hosted
`PlannerNode` keeps its name, parameters (blended between two ticks), ~/reset and
/diagnostics; it publishes joint_reference and human_position_estimate after the write.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from exo4_description.controller import HostedNode, Interfaces
from numpy.typing import NDArray

from exo4_description.config import RigConfig

from .planner_node import PlannerNode

__all__ = ["ChainedPlanner", "make_planner"]

Vec = NDArray[np.float64]


class ChainedPlanner(HostedNode):
    """ChainableController around a hosted PlannerNode (module docstring)."""

    name = "planner"
    interfaces = Interfaces(state=("q", "dq"), reference=("f_h_ua", "f_h_la"),
                            provides=("q_r", "dq_r", "ddq_r", "x_hat_h_la"),
                            feedback=("limited",))

    def __init__(self, node: PlannerNode) -> None:
        super().__init__(node)
        self._f: tuple[Vec | None, Vec | None] = (None, None)

    def configure(self, values: Mapping[str, Vec], *, chained: bool) -> None:
        self._q, self._dq, self._limited = values["q"], values["dq"], values["limited"]
        self._f = (values["f_h_ua"], values["f_h_la"]) if chained else (None, None)
        self._out = (values["q_r"], values["dq_r"], values["ddq_r"], values["x_hat_h_la"])
        if chained:
            self.node.chain()

    def update(self, stamp_ns: int) -> None:
        self.node.hosted_update(stamp_ns, self._q, self._dq, *self._f, self._out,
                                limited=self._limited)

    def publish(self, stamp_ns: int) -> None:
        self.node.publish_outputs(stamp_ns)


def make_planner(*, context: Any, namespace: str = "/",
                 rig: RigConfig | None = None) -> ChainedPlanner:
    """The exo4.controllers entry point `planner` (in the host's namespace)."""
    return ChainedPlanner(PlannerNode(rig=rig, hosted=True, context=context,
                                      namespace=namespace))
