"""Parameter snapshots of a trial: every node's parameters in a namespace, read through
the standard list_parameters / get_parameters services, bounded in time (the trial
recorder writes them to `trial/parameters`)."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.client import Client
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.task import Future

__all__ = ["ParameterSnapshot", "nodes_in_namespace"]


def _jsonable(value: Any) -> Any:
    """A parameter value as plain JSON (arrays as lists, bytes as ints)."""
    if isinstance(value, bytes | bytearray):
        return list(value)
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, list | tuple) or hasattr(value, "tolist"):
        seq = value.tolist() if hasattr(value, "tolist") else value
        return [_jsonable(v) for v in seq]
    return value


def nodes_in_namespace(node: Node, namespace: str) -> list[str]:
    """Fully qualified names of the visible nodes in `namespace` and below (sorted)."""
    found = set()
    inner = namespace.rstrip("/") + "/"
    for name, ns in node.get_node_names_and_namespaces():
        if name.startswith("_") or not (ns == namespace or ns.startswith(inner)):
            continue
        found.add((ns.rstrip("/") + "/" + name) if ns != "/" else "/" + name)
    return sorted(found)


class ParameterSnapshot:
    """The parameters of the given nodes, fetched asynchronously with a deadline.

    `poll()` (from a timer, or from the stop loop) calls each node's list_parameters and
    get_parameters services once they are discovered; `done` once every node answered or
    the deadline passed.  The recorder's own parameters are read directly.

    The first request goes SETTLE_S (at most a quarter of the timeout) after the service
    is ready; one without an answer is sent again after RETRY_S, doubling at each retry
    (both calls only read).  Why: an early answer stalls drive_io's 1 kHz thread
    (docs/design/parameter_snapshot.md).
    """

    SETTLE_S = 0.3
    RETRY_S = 0.25

    def __init__(self, node: Node, nodes: Sequence[str], *, when: str,
                 timeout: float) -> None:
        self._node = node
        self.when = when
        self.stamp_ns = node.get_clock().now().nanoseconds
        self._deadline = time.monotonic() + timeout
        self._settle = min(self.SETTLE_S, timeout / 4)   # a short timeout still gets its try
        self._clients: dict[str, tuple[Client, Client]] = {}
        self._pending: dict[str, Future] = {}
        self._sent: dict[str, float] = {}       # node -> when its pending request went out
        self._wait: dict[str, float] = {}       # node -> s to wait for that answer
        self._ready: dict[str, float] = {}      # node -> when its services were first ready
        self._state: dict[str, str] = {}        # node -> waiting | listing | getting | ok
        self._names: dict[str, list[str]] = {}
        self.nodes: dict[str, dict[str, Any]] = {}
        own = node.get_fully_qualified_name()
        for full in nodes:
            if full == own:
                own_params: Mapping[str, Any] = node.get_parameters_by_prefix("")
                self.nodes[full] = {key: _jsonable(param.value)
                                    for key, param in sorted(own_params.items())}
                continue
            if full in self._clients:
                continue
            self._clients[full] = (
                node.create_client(ListParameters, f"{full}/list_parameters"),
                node.create_client(GetParameters, f"{full}/get_parameters"))
            self._state[full] = "waiting"

    @property
    def done(self) -> bool:
        """Every node answered, or the deadline passed."""
        return all(s == "ok" for s in self._state.values()) or \
            time.monotonic() >= self._deadline

    def poll(self) -> None:
        """Advance each node's query (non-blocking)."""
        if time.monotonic() >= self._deadline:
            return
        now = time.monotonic()
        for full, (lister, getter) in self._clients.items():
            state = self._state[full]
            if state in ("listing", "getting") and not self._pending[full].done() and \
                    now - self._sent[full] > self._wait[full]:
                client = lister if state == "listing" else getter
                client.remove_pending_request(self._pending[full])
                request = ListParameters.Request(depth=0) if state == "listing" else \
                    GetParameters.Request(names=self._names[full])
                self._pending[full] = client.call_async(request)
                self._sent[full] = now
                self._wait[full] *= 2.0
                continue
            if state == "waiting" and full not in self._ready and lister.service_is_ready():
                self._ready[full] = now
            if state == "waiting" and now - self._ready.get(full, now) >= self._settle:
                self._pending[full] = lister.call_async(ListParameters.Request(depth=0))
                self._sent[full] = now
                self._wait[full] = self.RETRY_S
                self._state[full] = "listing"
            elif state == "listing" and self._pending[full].done():
                result = self._pending[full].result()
                names = list(result.result.names) if result is not None else []
                self._names[full] = names
                if not names:
                    self.nodes[full] = {}
                    self._state[full] = "ok"
                elif getter.service_is_ready():
                    self._pending[full] = getter.call_async(GetParameters.Request(names=names))
                    self._sent[full] = now
                    self._wait[full] = self.RETRY_S
                    self._state[full] = "getting"
            elif state == "getting" and self._pending[full].done():
                reply = self._pending[full].result()
                values = list(reply.values) if reply is not None else []
                self.nodes[full] = {
                    n: _jsonable(parameter_value_to_python(v))
                    for n, v in zip(self._names[full], values, strict=False)
                    if v.type != ParameterType.PARAMETER_NOT_SET}
                self._state[full] = "ok"

    @property
    def unreachable(self) -> list[str]:
        """The nodes that have not (yet) answered."""
        return sorted(k for k, st in self._state.items() if st != "ok")

    def result(self) -> dict[str, Any]:
        """The snapshot as JSON-ready data."""
        return {"when": self.when, "stamp_ns": self.stamp_ns,
                "nodes": {k: self.nodes[k] for k in sorted(self.nodes)},
                "unreachable": self.unreachable}

    def destroy(self) -> None:
        """Drop the service clients."""
        for lister, getter in self._clients.values():
            self._node.destroy_client(lister)
            self._node.destroy_client(getter)
        self._clients.clear()
