"""support_sensing as a chainable controller of drive_io (entry point exo4.controllers).

Reads the supports' volts of each sample (v_s, support_age: the backend's read of the
same instant), provides the forces f_h_ua, f_h_la.  The hosted `SupportSensing` node
keeps its name, parameters, tare services and /diagnostics; its protective stops go to
drive_io in the same tick (`ControllerStop`) and out on protective_stop after the write.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from exo4_description.controller import ControllerStop, HostedNode, Interfaces
from numpy.typing import NDArray

from exo4_description.config import RigConfig

from .support_sensing_node import SupportSensing

__all__ = ["ChainedSupportSensing", "make_support_sensing"]

Vec = NDArray[np.float64]


class ChainedSupportSensing(HostedNode):
    """ChainableController around a hosted SupportSensing node (module docstring)."""

    name = "support_sensing"
    interfaces = Interfaces(state=("v_s", "support_age"), provides=("f_h_ua", "f_h_la"))

    def __init__(self, node: SupportSensing) -> None:
        super().__init__(node)

    def configure(self, values: Mapping[str, Vec], *, chained: bool) -> None:
        self._v_s, self._age = values["v_s"], values["support_age"]
        self._f_ua, self._f_la = values["f_h_ua"], values["f_h_la"]

    def activate(self) -> None:
        """Nothing restarts: the sensors run whatever the drives do."""

    def deactivate(self) -> None:
        """Nothing stops: the forces and their limits are watched while disabled too."""

    def update(self, stamp_ns: int) -> None:
        node = self.node
        node.hosted_update(stamp_ns, self._v_s, int(self._age[0]), self._f_ua, self._f_la)
        stop = node.stop_request
        if stop is not None:
            raise ControllerStop(stop.name, stop.value, stop.unit, stop.detail)

    def publish(self, stamp_ns: int) -> None:
        self.node.publish_outputs()


def make_support_sensing(*, context: Any, namespace: str = "/",
                         rig: RigConfig | None = None) -> ChainedSupportSensing:
    """The exo4.controllers entry point `support_sensing` (in the host's namespace)."""
    return ChainedSupportSensing(SupportSensing(rig=rig, hosted=True, context=context,
                                                namespace=namespace))
