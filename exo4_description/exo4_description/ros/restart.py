"""The (re)start triggers of a controller node: the drives re-enabled, and ~/reset.

A controller core must be re-initialised from the measured state whenever the loop
starts again, or its integrators and filters jump (Section 4.2: the lack of initial
conditions).  `RestartTriggers(node, request_reset)` calls `request_reset()` when

- hw/drive_enable (std_msgs/Bool, latched) goes True after having been False (a first
  True, with no False seen before, is the start itself and is not a restart), or
- the node's `~/reset` service (std_srvs/Trigger) is called.

The node decides what "re-initialise" means (`request_reset` marks it for the next
measured state).
"""

from __future__ import annotations

from collections.abc import Callable

from rclpy.node import Node
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from .. import topics
from .qos import LATCHED_QOS

__all__ = ["RestartTriggers"]


class RestartTriggers:
    """hw/drive_enable False -> True and ~/reset call `request_reset` (module docstring)."""

    def __init__(self, node: Node, request_reset: Callable[[], None], *,
                 follow_enable: bool = True) -> None:
        """follow_enable=False: hw/drive_enable is followed (`enabled`) but does not
        restart; only ~/reset does (a controller hosted by drive_io is told of the
        enable directly, in order with the samples)."""
        self._node = node
        self._request_reset = request_reset
        self._follow = follow_enable
        self.enabled: bool | None = None      # the last hw/drive_enable seen (None: none)
        self.subscription = node.create_subscription(Bool, topics.DRIVE_ENABLE,
                                                     self._on_enable, LATCHED_QOS)
        node.create_service(Trigger, "~/reset", self._on_reset)

    def _on_enable(self, msg: Bool) -> None:
        on = bool(msg.data)
        if on and self.enabled is False and self._follow:
            self._node.get_logger().info(
                "drives re-enabled: re-initialising from the measured state")
            self._request_reset()
        self.enabled = on

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        self._request_reset()
        response.success = True
        response.message = "re-initialising from the next measured state"
        return response
