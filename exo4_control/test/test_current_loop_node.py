"""Layer 2: the current_loop node in its own Context.

A probe plays drive_io (joint_states, hw/drive_enable) and the planner (joint_reference).
Each check compares the published i_r with a `CurrentLoop` core driven by hand with the
inputs the node should have used: lockstep uses the reference of the previous tick and
waits for it, free-running the latest; before any reference and after a re-enable it
holds the measured q; parameter changes take effect, bad ones are refused.  Hosted (the
call drive_io makes), a reference too old for too long raises ControllerStop.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from exo4_control.current_loop import CurrentLoop
from exo4_control.current_loop_node import CurrentLoopNode, lockstep_from, parameter_specs
from exo4_control.params import CurrentLoopParams
from exo4_description.controller import REFERENCE_STALE, ControllerStop
from exo4_description.model import ExoModel
from exo4_description.ros.qos import LATCHED_QOS, LOOP_QOS
from exo4_description.ros.stamps import set_stamp_ns, to_nanoseconds
from exo4_description.ros.testing import InProcessRos, MessageLog
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from testkit.rig import RIG
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from exo4_description import topics

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]

MS = 1_000_000
MODEL = ExoModel(RIG)
Q0 = MODEL.mid_range()
RNG = np.random.default_rng(7)
# A few ticks of plausible measurements: q near mid-range, dq, tau_L.
STATES = [(Q0 + RNG.normal(0, 0.01, 4), RNG.normal(0, 0.1, 4), RNG.normal(0, 3.0, 4))
          for _ in range(8)]
REFS = [Q0 + RNG.normal(0, 0.02, 4) for _ in range(8)]


class Loop:
    """The node and a probe around it."""

    def __init__(self, ros: InProcessRos, **params: Any) -> None:
        self.ros = ros
        self.node: CurrentLoopNode = ros.add(CurrentLoopNode(  # type: ignore[assignment]
            context=ros.context, namespace=ros.namespace,
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()]))
        p = ros.node("probe")
        self.js = p.create_publisher(JointState, topics.JOINT_STATES, LOOP_QOS)
        self.ref = p.create_publisher(JointTrajectory, topics.JOINT_REFERENCE, LOOP_QOS)
        self.enable = p.create_publisher(Bool, topics.DRIVE_ENABLE, LATCHED_QOS)
        self.cmd = MessageLog(p, JointState, topics.CURRENT_COMMAND)
        ros.wait_for(lambda: self.js.get_subscription_count() > 0
                     and self.ref.get_subscription_count() > 0
                     and self.cmd.subscription.get_publisher_count() > 0,
                     10.0, "discovery between the probe and current_loop")

    def state(self, k: int) -> None:
        q, dq, tau = STATES[k]
        m = JointState()
        m.name = list(RIG.joints.name)
        set_stamp_ns(m.header.stamp, k * MS)
        m.position, m.velocity, m.effort = q.tolist(), dq.tolist(), tau.tolist()
        self.js.publish(m)

    def reference(self, k: int) -> None:
        m = JointTrajectory()
        set_stamp_ns(m.header.stamp, k * MS)
        m.joint_names = list(RIG.joints.name)
        m.points = [JointTrajectoryPoint(positions=REFS[k].tolist(), velocities=[0.0] * 4,
                                         accelerations=[0.0] * 4)]
        self.ref.publish(m)

    def wait_commands(self, n: int, what: str) -> None:
        self.ros.wait_for(lambda: len(self.cmd) >= n, 5.0, what)

    def quiet(self, n: int) -> None:
        """Spin a while; no new command may come (bounded: 50 spins)."""
        before = len(self.cmd)
        self.ros.spin_some(50)
        assert len(self.cmd) == before, "current_command published too early"


def core() -> CurrentLoop:
    """The node's core (its soft start after a stop included)."""
    return CurrentLoop(RIG.drives, CurrentLoopParams.from_rig(RIG), t_s=RIG.t_s,
                       soft_start_time=RIG.planner.soft_start_time)


def i_r(loop: CurrentLoop, k: int, q_r: np.ndarray) -> np.ndarray:
    q, dq, tau = STATES[k]
    return loop.step(tau, dq, q_r, q)


def test_lockstep_uses_the_previous_ticks_reference_and_waits_for_it() -> None:
    """t_0 holds q_0; t_1 waits for the reference of t_0, then answers with it; a
    reference of another stamp is never used."""
    ref = core()
    ref.reset(STATES[0][0], MODEL.gravity_torque(STATES[0][0]))
    expected = [i_r(ref, 0, STATES[0][0]), i_r(ref, 1, REFS[0]), i_r(ref, 2, REFS[1]),
                i_r(ref, 3, REFS[2])]
    with InProcessRos() as ros:
        loop = Loop(ros, sync="lockstep")
        loop.state(0)
        loop.wait_commands(1, "the answer to t_0 (holding q_0)")
        loop.state(1)
        loop.quiet(1)                            # no reference of t_0 yet: buffered
        loop.reference(0)
        loop.wait_commands(2, "the answer to t_1 once the reference of t_0 came")
        loop.reference(1)
        loop.reference(5)                        # a stray stamp: must not be used for t_2
        ros.spin_some(20)
        loop.state(2)
        loop.wait_commands(3, "the answer to t_2")
        loop.reference(4)
        loop.state(3)
        loop.quiet(3)                            # needs t_2's reference, has only 4 and 5
        loop.reference(2)
        loop.wait_commands(4, "the answer to t_3")
        for k, (msg, exp) in enumerate(zip(loop.cmd.messages, expected, strict=True)):
            assert to_nanoseconds(msg.header.stamp) == k * MS
            assert list(msg.name) == list(RIG.joints.name)
            np.testing.assert_array_equal(msg.effort, exp)
        assert loop.node.buffered == 2 and loop.node.held_ticks == 1


def test_free_running_uses_the_latest_reference() -> None:
    """Before any reference it holds q_0; then each tick takes the newest reference."""
    ref = core()
    ref.reset(STATES[0][0], MODEL.gravity_torque(STATES[0][0]))
    expected = [i_r(ref, 0, STATES[0][0]), i_r(ref, 1, REFS[3]), i_r(ref, 2, REFS[6])]
    with InProcessRos() as ros:
        loop = Loop(ros, sync="free_running")
        loop.state(0)
        loop.wait_commands(1, "the answer to t_0")
        loop.reference(3)
        ros.spin_some(20)
        loop.state(1)
        loop.wait_commands(2, "the answer to t_1")
        loop.reference(6)
        ros.spin_some(20)
        loop.state(2)
        loop.wait_commands(3, "the answer to t_2")
        for msg, exp in zip(loop.cmd.messages, expected, strict=True):
            np.testing.assert_array_equal(msg.effort, exp)


def test_re_enable_re_initialises_from_the_measured_state() -> None:
    """drives disabled then enabled: the next tick resets the filters and holds its own q
    (no jump), exactly as a freshly (soft) reset core started from the model's g(q)
    (tau_hold); older references are not used."""
    ref = core()
    ref.reset(STATES[0][0], MODEL.gravity_torque(STATES[0][0]))
    first = i_r(ref, 0, STATES[0][0])
    fresh = core()
    # A reset after the node's first is a soft start (docs/design/safety.md).
    fresh.reset(STATES[2][0], MODEL.gravity_torque(STATES[2][0]), soft=True)
    after = i_r(fresh, 2, STATES[2][0])
    with InProcessRos() as ros:
        loop = Loop(ros, sync="lockstep")
        loop.enable.publish(Bool(data=True))
        loop.state(0)
        loop.wait_commands(1, "the answer to t_0")
        loop.reference(0)
        loop.enable.publish(Bool(data=False))
        ros.wait_for(lambda: loop.node._restart.enabled is False, 5.0,   # noqa: SLF001
                     "the disable to reach the node")
        loop.enable.publish(Bool(data=True))
        ros.wait_for(lambda: loop.node._reset_pending, 5.0,   # noqa: SLF001
                     "the re-enable to reach the node")
        loop.state(2)
        loop.wait_commands(2, "the answer after the re-enable")
        np.testing.assert_array_equal(loop.cmd.messages[0].effort, first)
        np.testing.assert_array_equal(loop.cmd.messages[1].effort, after)
        assert loop.node.resets == 2


def test_parameters_change_at_run_time_and_bad_values_are_refused() -> None:
    """mode and the filter design change at run time; out-of-range, NaN, wrong-type and
    unknown-choice values are refused with a reason and the old value stays."""
    with InProcessRos() as ros:
        loop = Loop(ros, sync="lockstep")
        node = loop.node
        for name, bad in (("omega_c", 5000.0), ("omega_c", float("nan")), ("omega_c", -1.0),
                          ("position_bandwidth", 1.0e4), ("mode", "pid"),
                          ("omega_c", "fast")):
            result = node.set_parameters([Parameter(name, value=bad)])[0]
            assert not result.successful, (name, bad)
            assert result.reason
        assert node.core.params.omega_c == RIG.current_loop.omega_c
        assert node.core.mode == RIG.current_loop.mode
        assert node.set_parameters([Parameter("mode", value="sltc")])[0].successful
        assert node.core.mode == "sltc"
        assert node.set_parameters([Parameter("omega_c", value=200.0)])[0].successful
        assert node.core.params.omega_c == 200.0 and node.core.mode == "sltc"
        assert not node.set_parameters([Parameter("t_s", value=0.002)])[0].successful
        # Still answering.
        loop.state(0)
        loop.wait_commands(1, "an answer after the parameter changes")
        assert np.all(np.isfinite(loop.cmd.last.effort))


def test_hosted_a_planner_that_stops_trips_reference_stale_counted_in_samples(
        ros: InProcessRos, probe: Node) -> None:
    """Hosted (drive_io's call), reference_stale_ticks 5, reference_max_age 3 (rig.yaml):
    ticks 0-9 use the planner's reference of the tick before (age 1); the planner stops
    after its reference stamped 9, so ticks 10-17 still answer (ages 1-8, five of them
    over 3) and tick 18 raises ControllerStop(reference_stale, 9 periods).  A restart
    clears the count; with no reference since, the held q counts from the restart's
    sample (30): tick 39 raises again."""
    max_age = RIG.tree["current_loop"]["reference_max_age"]
    assert max_age == 3, "the tick numbers below are for rig.yaml's reference_max_age"
    node: CurrentLoopNode = ros.add(CurrentLoopNode(  # type: ignore[assignment]
        hosted=True, context=ros.context, namespace=ros.namespace,
        parameter_overrides=[Parameter("reference_stale_ticks", value=5)]))
    ref = probe.create_publisher(JointTrajectory, topics.JOINT_REFERENCE, LOOP_QOS)
    ros.wait_for(lambda: ref.get_subscription_count() > 0, 10.0,
                 "discovery of the hosted current_loop's joint_reference")

    def reference(k: int) -> None:
        m = JointTrajectory()
        set_stamp_ns(m.header.stamp, k * MS)
        m.joint_names = list(RIG.joints.name)
        m.points = [JointTrajectoryPoint(positions=REFS[k % 8].tolist())]
        ref.publish(m)
        ros.wait_for(lambda: node._latest_ref_ns == k * MS, 5.0,   # noqa: SLF001
                     f"the reference stamped {k}")

    out = np.full(4, np.nan)

    def tick(k: int) -> np.ndarray:
        out.fill(np.nan)
        node.hosted_update(k * MS, *STATES[k % 8], out)
        return out

    for k in range(10):
        if k > 0:
            reference(k - 1)
        assert np.all(np.isfinite(tick(k)))
    reference(9)
    for k in range(10, 18):
        assert np.all(np.isfinite(tick(k))), f"tick {k}"
    with pytest.raises(ControllerStop) as stop:
        tick(18)
    assert (stop.value.trip, stop.value.value, stop.value.unit) == (
        REFERENCE_STALE, 9.0, "periods")
    assert "planner" in stop.value.detail
    assert node.ref_age[1] == 10, "ticks 1-10 used a reference one period old"
    node.request_reset()
    for k in range(30, 39):
        assert np.all(np.isfinite(tick(k))), f"tick {k} after the restart"
    with pytest.raises(ControllerStop, match="none since the") as stop:
        tick(39)
    assert stop.value.value == 9.0


def test_sync_auto_follows_use_sim_time() -> None:
    assert lockstep_from("auto", True) and not lockstep_from("auto", False)
    assert lockstep_from("lockstep", False) and not lockstep_from("free_running", True)


def test_defaults_come_from_rig_yaml() -> None:
    specs = {s.name: s.default for s in parameter_specs(RIG)}
    c = RIG.current_loop
    assert specs["mode"] == c.mode and specs["omega_c"] == c.omega_c
    assert specs["omega_oc_per_omega_n"] == c.omega_oc_per_omega_n
    assert specs["position_bandwidth"] == c.position_bandwidth
    assert specs["position_phase_margin_deg"] == c.position_phase_margin_deg
    assert specs["t_s"] == RIG.t_s
    tree = RIG.tree["current_loop"]
    assert specs["reference_max_age"] == tree["reference_max_age"]
    assert specs["reference_stale_ticks"] == tree["reference_stale_ticks"]
