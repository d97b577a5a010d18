"""Talking to node processes from a test's probe: matched readers, Trigger services."""

from __future__ import annotations

from exo4_description.ros.testing import InProcessRos, MessageLog
from rclpy.node import Node
from std_srvs.srv import Trigger

__all__ = ["call", "readers_matched"]


def readers_matched(diag: MessageLog, node: str, topic: str) -> bool:
    """`node`'s own reader of `topic` has matched a writer, as its /diagnostics report
    (`publishers <topic>`): a writer can see its reader before the reader sees it, and
    samples sent in between are lost."""
    return any(kv.key == f"publishers {topic}" and int(kv.value) >= 1
               for m in diag.messages for st in m.status if node in st.name
               for kv in st.values)


def call(ros: InProcessRos, node: Node, service: str, *, up: float) -> Trigger.Response:
    """Call the std_srvs/Trigger `service` from `node`: wait up to `up` s for the service,
    then 10 s for the answer."""
    client = node.create_client(Trigger, service)
    ros.wait_for(client.service_is_ready, up, f"service {service}")
    future = client.call_async(Trigger.Request())
    ros.wait_for(future.done, 10.0, f"the answer of {service}")
    return future.result()  # type: ignore[return-value]
