"""fault_injector: forwards the plant's raw samples to the drivers, corrupting them on
request (fault/command, std_msgs/String JSON), and plays e-stop events.

With hold_on_stop, the samples that come after a stop (hw/drive_enable False) are held
back, newest only, until the drives are enabled again (or a "release" command forwards
the newest one, or, for a raw topic whose message of it has not arrived yet, the next
one): the lockstep plant then advances only one period per lockstep timeout
while the test clears the stop, as if the arm were held.  A "hold" command with
"after_stop": N holds from the N-th sample after the next stop on instead, so that a
stop lasts exactly N plant periods.

An e-stop is published and acknowledged by drive_io's reader before the sample it
precedes is forwarded: the e-stop topic is not part of the lockstep, so without the
acknowledgement the sample at which drive_io sees it would depend on the machine's load.
"""

from __future__ import annotations

import json
import math
import sys
from typing import Any

from exo4_description.ros.diagnostics import DiagnosticsPublisher, Health, Level
from exo4_description.ros.qos import LATCHED_QOS, LOOP_QOS
from exo4_description.ros.spin import run
from exo4_description.ros.stamps import to_nanoseconds
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, String

__all__ = ["FaultInjector", "main"]

T_S_NS = 1_000_000
ACK_TIMEOUT = Duration(seconds=10)   # ends a hung acknowledgement only
# fault/command and fault/status, between the test and the injector: nothing may be
# dropped (with keep-last 10 a starved test process can lose an "applied" report
# behind the per-sample "held" ones).
STATUS_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                        history=HistoryPolicy.KEEP_LAST, depth=10000,
                        durability=DurabilityPolicy.VOLATILE)
ESTOP_KINDS = ("estop_on", "estop_off")


class FaultInjector(Node):
    """The injector node (module docstring)."""

    def __init__(self) -> None:
        super().__init__("fault_injector")
        self.hold_on_stop = bool(self.declare_parameter("hold_on_stop", False).value)
        self.hold_after_stop: int | None = None   # hold from this many samples after a stop
        self.k_stop: int | None = None            # newest sample at the last stop
        self.faults: list[dict[str, Any]] = []
        self.prev: dict[str, JointState | None] = {"joint": None, "support": None}
        self.held: dict[str, JointState] = {}
        self.pass_next: set[str] = set()   # targets whose next sample a release lets through
        self.holding = False
        self.held_dropped = 0
        self.k = -1
        self.applied = 0
        self.pubs = {
            "joint": self.create_publisher(JointState, "hw/joint_raw", LOOP_QOS),
            "support": self.create_publisher(JointState, "hw/support_raw", LOOP_QOS)}
        self.estop = self.create_publisher(Bool, "emergency_stop", LATCHED_QOS)
        self.status = self.create_publisher(String, "fault/status", STATUS_QOS)
        self.create_subscription(JointState, "plant/joint_raw",
                                 lambda m: self.forward("joint", m), LOOP_QOS)
        self.create_subscription(JointState, "plant/support_raw",
                                 lambda m: self.forward("support", m), LOOP_QOS)
        self.create_subscription(String, "fault/command", self.command, STATUS_QOS)
        self.create_subscription(Bool, "hw/drive_enable", self.on_enable, LATCHED_QOS)
        self.diag = DiagnosticsPublisher(self, lambda: Health(
            Level.OK, "forwarding", {"k": self.k, "faults": len(self.faults),
                                     "applied": self.applied, "holding": self.holding,
                                     "held_dropped": self.held_dropped}), period=0.5)

    def say(self, **obj: Any) -> None:
        self.status.publish(String(data=json.dumps(obj)))

    def command(self, msg: String) -> None:
        cmd = json.loads(msg.data)
        if cmd.get("kind") == "release":
            self.release()
            self.say(event="released", id=cmd.get("id"), k=self.k)
            return
        if cmd.get("kind") == "hold":
            self.hold_on_stop = bool(cmd["on"])
            after = cmd.get("after_stop")
            self.hold_after_stop = None if after is None else int(after)
            self.holding = self.holding and self.hold_on_stop
            if not self.holding:
                self.release()
            self.say(event="hold", id=cmd.get("id"), on=self.hold_on_stop,
                     after_stop=self.hold_after_stop, k=self.k)
            return
        for fault in cmd.get("faults", [cmd]):
            self.faults.append(fault)
            self.say(event="accepted", k=self.k, **fault)

    def on_enable(self, msg: Bool) -> None:
        if msg.data:
            # Faults queued "after_enable" start that many samples after the enable.
            for f in self.faults:
                if f.get("start") is None and "after_enable" in f:
                    f["start"] = self.k + 1 + f["after_enable"]
                    n = f.get("samples")
                    f["stop"] = None if n is None else f["start"] + n
                    self.say(event="scheduled", id=f["id"], k=self.k, start=f["start"])
            self.holding = False
            self.k_stop = None
            self.release()
            self.pass_next.clear()
        elif self.hold_on_stop:
            self.k_stop = self.k
            self.holding = self.hold_after_stop is None
            self.pass_next.clear()
            if not self.holding:
                self.say(event="stopped", k=self.k)

    def release(self) -> None:
        """Forward the newest held sample; a target not held yet (its message of that
        sample is still on its way) lets its next message through instead, so that a
        release never leaves half a sample behind for the plant's lockstep to time out."""
        held, self.held = self.held, {}
        for target in ("support", "joint"):
            if target in held:
                self.send(target, held[target])
            elif self.holding:
                self.pass_next.add(target)

    def forward(self, target: str, msg: JointState) -> None:
        k = to_nanoseconds(msg.header.stamp) // T_S_NS
        self.k = max(self.k, k)
        for f in self.faults:
            if f["kind"] in ESTOP_KINDS and f.get("start") is not None \
                    and k >= f["start"] and not f.get("done"):
                f["done"] = True
                self.estop.publish(Bool(data=f["kind"] == "estop_on"))
                acked = self.estop.wait_for_all_acked(ACK_TIMEOUT)
                self.say(event="applied", id=f["id"], k=k, acked=acked)
        if (not self.holding and self.hold_on_stop and self.hold_after_stop is not None
                and self.k_stop is not None and k > self.k_stop + self.hold_after_stop):
            self.holding = True
            self.pass_next.clear()
        if self.holding and target in self.pass_next:
            self.pass_next.discard(target)
        elif self.holding:
            if target in self.held:
                self.held_dropped += 1
            self.held[target] = msg
            if target == "joint":
                self.say(event="held", k=k)
            return
        self.send(target, msg)

    def send(self, target: str, msg: JointState) -> None:
        k = to_nanoseconds(msg.header.stamp) // T_S_NS
        drop = repeat = False
        for f in self.faults:
            kind, start, stop = f["kind"], f.get("start"), f.get("stop")
            if kind in ESTOP_KINDS or f["target"] != target or \
                    start is None or k < start or (stop is not None and k >= stop):
                continue
            ch = f.get("channel", 0)
            if kind == "nan":
                msg.effort[ch] = math.nan
            elif kind == "freeze":
                f.setdefault("value", msg.effort[ch])
                msg.effort[ch] = f["value"]
            elif kind == "repeat":
                repeat = True
            elif kind == "drop":
                drop = True
            if not f.get("first"):
                f["first"] = k
                self.applied += 1
                self.say(event="applied", id=f["id"], k=k)
        if not drop:
            self.pubs[target].publish(msg)
        previous = self.prev[target]
        if repeat and previous is not None:
            self.pubs[target].publish(previous)
        self.prev[target] = msg


def main(args: list[str] | None = None) -> int:
    """Entry point (run as a script by the graph tests)."""
    return run(FaultInjector, args, name="fault_injector", description="test injector")


if __name__ == "__main__":
    sys.exit(main())
