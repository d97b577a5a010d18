"""Layer 2: the planner node in its own Context.

A probe plays drive_io (joint_states) and support_sensing (the two forces).  Each check
compares what the node publishes with a `Planner` core driven by hand: lockstep waits
for the joint state and both forces of one stamp (any order), free-running takes the
latest forces; start and ~/reset initialise from the measured state; gain changes are
blended in; bad values are refused and the old ones stay.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from exo4_control.current_loop_node import parameter_specs as loop_specs
from exo4_control.impedance import min_joint_bandwidth
from exo4_control.params import PlannerParams
from exo4_control.planner import Planner
from exo4_control.planner_node import PlannerNode, parameter_specs
from exo4_description.model import ExoModel
from exo4_description.ros.qos import LOOP_QOS
from exo4_description.ros.stamps import set_stamp_ns, to_nanoseconds
from exo4_description.ros.testing import InProcessRos, MessageLog
from geometry_msgs.msg import PointStamped, WrenchStamped
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from testkit.rig import RIG
from trajectory_msgs.msg import JointTrajectory

from exo4_description import topics

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]

MODEL = ExoModel(RIG)
MS = 1_000_000
CONTROL_YAML = Path(__file__).resolve().parents[1] / "config" / "control.yaml"
RNG = np.random.default_rng(11)
Q0 = MODEL.mid_range()
STATES = [(Q0 + RNG.normal(0, 0.01, 4), RNG.normal(0, 0.05, 4)) for _ in range(8)]
F_UA = [RNG.normal(0, 2.0, 3) for _ in range(8)]
F_LA = [RNG.normal(0, 4.0, 3) for _ in range(8)]


class Harness:
    def __init__(self, ros: InProcessRos, **params: Any) -> None:
        self.ros = ros
        # A long input_timeout unless a test wants a short one: on a loaded machine a
        # force published right after its joint state must not be taken as missing.
        params = {"input_timeout": 30.0, **params}
        self.node: PlannerNode = ros.add(PlannerNode(  # type: ignore[assignment]
            context=ros.context, namespace=ros.namespace,
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()]))
        p = self.probe = ros.node("probe")
        self.js = p.create_publisher(JointState, topics.JOINT_STATES, LOOP_QOS)
        self.ua = p.create_publisher(WrenchStamped, topics.UPPER_ARM_FORCE, LOOP_QOS)
        self.la = p.create_publisher(WrenchStamped, topics.LOWER_ARM_FORCE, LOOP_QOS)
        self.ref = MessageLog(p, JointTrajectory, topics.JOINT_REFERENCE)
        self.est = MessageLog(p, PointStamped, topics.HUMAN_POSITION_ESTIMATE)
        ros.wait_for(lambda: all(x.get_subscription_count() > 0 for x in
                                 (self.js, self.ua, self.la))
                     and self.ref.subscription.get_publisher_count() > 0
                     and self.est.subscription.get_publisher_count() > 0,
                     10.0, "discovery between the probe and the planner")

    def state(self, k: int, stamp: int | None = None) -> None:
        q, dq = STATES[k]
        m = JointState()
        m.name = list(RIG.joints.name)
        set_stamp_ns(m.header.stamp, (k if stamp is None else stamp) * MS)
        m.position, m.velocity, m.effort = q.tolist(), dq.tolist(), [0.0] * 4
        self.js.publish(m)

    def force(self, which: str, k: int, stamp: int | None = None) -> None:
        f = (F_UA if which == "ua" else F_LA)[k]
        m = WrenchStamped()
        m.header.frame_id = "upper_arm_support" if which == "ua" else "lower_arm_support"
        set_stamp_ns(m.header.stamp, (k if stamp is None else stamp) * MS)
        m.wrench.force.x, m.wrench.force.y, m.wrench.force.z = (float(v) for v in f)
        (self.ua if which == "ua" else self.la).publish(m)

    def wait_refs(self, n: int, what: str) -> None:
        # Only ends a hung test: lockstep answers come in order, however slow the machine.
        self.ros.wait_for(lambda: len(self.ref) >= n and len(self.est) >= n, 60.0, what)

    def quiet(self) -> None:
        before = len(self.ref)
        self.ros.spin_some(50)
        assert len(self.ref) == before, "joint_reference published before its inputs were in"


def core(**overrides: Any) -> Planner:
    """The node's core (its soft start after a stop included)."""
    return Planner(ExoModel(RIG), PlannerParams.from_rig(RIG, **overrides), t_s=RIG.t_s,
                   restart_time=RIG.planner.restart_time,
                   soft_start_mass=RIG.planner.soft_start_mass,
                   soft_start_time=RIG.planner.soft_start_time)


def check(msg: JointTrajectory, est: PointStamped, out: Any, k: int) -> None:
    assert to_nanoseconds(msg.header.stamp) == k * MS == to_nanoseconds(est.header.stamp)
    assert list(msg.joint_names) == list(RIG.joints.name) and len(msg.points) == 1
    point = msg.points[0]
    np.testing.assert_array_equal(point.positions, out.q_r)
    np.testing.assert_array_equal(point.velocities, out.dq_r)
    np.testing.assert_array_equal(point.accelerations, out.ddq_r)
    assert est.header.frame_id == "base"
    np.testing.assert_array_equal([est.point.x, est.point.y, est.point.z], out.x_hat_h_la)


def test_lockstep_answers_when_the_state_and_both_forces_of_a_stamp_are_in() -> None:
    """Inputs in any order; only complete stamps are computed; the output equals the core
    reset from the first measured state and stepped with the same inputs."""
    with InProcessRos() as ros:
        h = Harness(ros, sync="lockstep")
        h.force("la", 0)
        h.force("ua", 0)
        h.quiet()
        h.state(0)
        h.wait_refs(1, "the reference of t_0")
        h.state(1)
        h.force("la", 1)
        h.force("ua", 2, stamp=1)   # stamped t_1 (with other values): it completes t_1
        h.wait_refs(2, "the reference of t_1")
        # Tick 2: a force stamped for another tick does not complete it.
        h.state(2)
        h.force("ua", 2)
        h.force("la", 2, stamp=3)
        h.quiet()
        h.force("la", 2)
        h.wait_refs(3, "the reference of t_2")
    ref = core()
    ref.reset(*STATES[0])
    expected = [ref.step(*STATES[0], F_UA[0], F_LA[0]), ref.step(*STATES[1], F_UA[2], F_LA[1]),
                ref.step(*STATES[2], F_UA[2], F_LA[2])]
    for k in range(3):
        check(h.ref.messages[k], h.est.messages[k], expected[k], k)


@pytest.mark.slow
def test_lockstep_holds_when_support_sensing_withholds_the_forces() -> None:
    """After support_sensing's sensor-fault message a joint state without forces is
    answered at once holding the last reference (dq_r = 0); once forces come again ticks
    use them; a tick whose forces never come is held after input_timeout."""
    from exo4_description.ros.qos import STOP_EVENT_QOS
    from std_msgs.msg import String
    with InProcessRos() as ros:
        h = Harness(ros, sync="lockstep", input_timeout=5.0)
        stop = h.probe.create_publisher(String, topics.PROTECTIVE_STOP, STOP_EVENT_QOS)
        ros.wait_for(lambda: stop.get_subscription_count() > 0, 5.0, "protective_stop match")
        h.state(0)
        h.force("ua", 0)
        h.force("la", 0)
        h.wait_refs(1, "the reference of t_0")
        # A drive_io-only stop message does not matter; support_sensing's does.
        stop.publish(String(data="watchdog: 6 periods (drive_io)"))
        h.state(1)
        h.quiet()
        stop.publish(String(data="sensor_out_of_range: 10 V joint/axis 5 (support_sensing "
                                 "la_z: at or beyond the +/-10 V input range)"))
        h.wait_refs(2, "the held reference of t_1")
        h.state(2)
        h.wait_refs(3, "the held reference of t_2 (fault on: at once)")
        h.force("ua", 3)                 # forces first: the fault is over, t_3 uses them
        h.force("la", 3)
        ros.wait_for(lambda: not h.node._force_fault, 5.0,   # noqa: SLF001
                     "the fault to clear on the next force")
        h.state(3)
        h.wait_refs(4, "the reference of t_3 with forces again")
        h.state(4)                       # no forces, no fault: held after input_timeout
        ros.wait_for(lambda: len(h.ref) >= 5, 20.0, "the reference of t_4 after input_timeout")
        assert h.node.held_ticks == 3
    ref = core()
    ref.reset(*STATES[0])
    nan3 = np.full(3, np.nan)
    expected = [ref.step(*STATES[0], F_UA[0], F_LA[0]), ref.step(*STATES[1], nan3, nan3),
                ref.step(*STATES[2], nan3, nan3), ref.step(*STATES[3], F_UA[3], F_LA[3]),
                ref.step(*STATES[4], nan3, nan3)]
    for k in range(5):
        assert to_nanoseconds(h.ref.messages[k].header.stamp) == k * MS
        np.testing.assert_array_equal(h.ref.messages[k].points[0].positions, expected[k].q_r)
        np.testing.assert_array_equal(h.ref.messages[k].points[0].velocities,
                                      expected[k].dq_r)
    assert list(h.ref.messages[1].points[0].velocities) == [0.0] * 4


def test_free_running_uses_the_latest_forces() -> None:
    """Nothing before both forces were seen; then each joint state with the newest ones."""
    with InProcessRos() as ros:
        h = Harness(ros, sync="free_running")
        h.state(0)
        h.quiet()
        h.force("ua", 0)
        h.force("la", 0)
        ros.spin_some(20)
        h.state(1)
        h.wait_refs(1, "the reference of t_1")
        h.force("la", 5)
        ros.spin_some(20)
        h.state(2)
        h.wait_refs(2, "the reference of t_2")
    ref = core()
    ref.reset(*STATES[1])
    expected = [ref.step(*STATES[1], F_UA[0], F_LA[0]), ref.step(*STATES[2], F_UA[0], F_LA[5])]
    for i, k in enumerate((1, 2)):
        check(h.ref.messages[i], h.est.messages[i], expected[i], k)


def test_reset_service_restarts_from_the_measured_state() -> None:
    """~/reset: the next tick starts again from its own measured q, dq."""
    with InProcessRos() as ros:
        h = Harness(ros, sync="lockstep")
        for k in range(2):
            h.state(k)
            h.force("ua", k)
            h.force("la", k)
            h.wait_refs(k + 1, f"the reference of t_{k}")
        client = h.probe.create_client(Trigger, "planner/reset")
        ros.wait_for(client.service_is_ready, 5.0, "planner/reset")
        future = client.call_async(Trigger.Request())
        ros.wait_for(future.done, 5.0, "the answer of planner/reset")
        assert future.result().success
        h.state(2)
        h.force("ua", 2)
        h.force("la", 2)
        h.wait_refs(3, "the reference after the reset")
    ref = core()
    ref.reset(*STATES[2], soft=True)     # a reset after the node's first: a soft start
    check(h.ref.messages[2], h.est.messages[2], ref.step(*STATES[2], F_UA[2], F_LA[2]), 2)
    assert h.node.resets == 2


def test_gain_changes_blend_in_and_bad_values_are_refused() -> None:
    """m_vd and k_hat_s_la changes go to the core with blend_time; negative, NaN,
    wrong-length, wrong-type and at-Nyquist values are refused, the old ones kept."""
    with InProcessRos() as ros:
        h = Harness(ros, sync="lockstep", blend_time=0.002)
        node = h.node
        bad = (("m_vd", [-0.5, 0.5, 0.5]), ("m_vd", [float("nan")] * 3), ("m_vd", [1.0, 1.0]),
               ("k_hat_s_la", [0.0, 1245.0, 1245.0]), ("m_vd", "heavy"),
               ("human_acc_cutoff", 4000.0), ("b_xi", [-1.0, 0.0, 0.0, 0.0]))
        for name, value in bad:
            result = node.set_parameters([Parameter(name, value=value)])[0]
            assert not result.successful, (name, value)
            assert result.reason
        assert node.core.params.m_vd.tolist() == RIG.planner.m_vd.tolist()
        m0 = float(RIG.planner.m_vd[0])          # the defaults need ~116 rad/s
        assert node.min_joint_bandwidth == pytest.approx(min_joint_bandwidth(
            m0, RIG.planner.b_vd_per_m_vd * m0, float(RIG.planner.k_hat_s_la[0])))
        assert node.min_joint_bandwidth > 100.0
        ok = node.set_parameters([Parameter("m_vd", value=[1.0, 1.0, 1.0]),
                                  Parameter("k_hat_s_la", value=[312.0] * 3)])
        assert all(r.successful for r in ok)
        assert node.min_joint_bandwidth == pytest.approx(min_joint_bandwidth(1.0, 40.0, 312.0))
        assert node.core.params.m_vd.tolist() == [1.0] * 3
        assert node.core.params.b_vd.tolist() == [40.0] * 3       # b_vd = 40 m_vd
        assert node.core.params.k_hat_s_la.tolist() == [312.0] * 3
        # Blended in over 2 ticks: halfway after the first tick.
        h.state(0)
        h.force("ua", 0)
        h.force("la", 0)
        h.wait_refs(1, "the reference of t_0")
        assert node.core.effective_params.m_vd[0] == pytest.approx(0.75)
        # b_vd_per_m_vd = 0 takes the b_vd array.
        assert node.set_parameters([Parameter("b_vd_per_m_vd", value=0.0),
                                    Parameter("b_vd", value=[7.0, 8.0, 9.0])])[0].successful
        assert node.core.params.b_vd.tolist() == [7.0, 8.0, 9.0]


def test_defaults_come_from_rig_yaml() -> None:
    specs = {s.name: s.default for s in parameter_specs(RIG)}
    p = RIG.planner
    assert specs["m_vd"] == tuple(p.m_vd) and specs["k_vd"] == tuple(p.k_vd)
    assert specs["b_vd_per_m_vd"] == p.b_vd_per_m_vd and specs["k_f"] == tuple(p.k_f)
    assert specs["k_hat_s_la"] == tuple(p.k_hat_s_la) and specs["m_xi"] == tuple(p.m_xi)
    assert specs["b_xi"] == tuple(p.b_xi) and specs["f_hd_ua"] == tuple(p.f_hd_ua)
    assert specs["human_acc_cutoff"] == p.human_acc_cutoff
    assert specs["jacobian_damping"] == p.jacobian_damping


def test_control_yaml_holds_declared_parameters_that_agree_with_the_nodes() -> None:
    """Every key of config/control.yaml is a declared parameter of that node, and its value
    is the node's default (which comes from rig.yaml where rig.yaml has it)."""
    tree = yaml.safe_load(CONTROL_YAML.read_text(encoding="utf-8"))
    assert set(tree) == {"/**/planner", "/**/current_loop"}
    for key, specs in (("/**/planner", parameter_specs(RIG)),
                       ("/**/current_loop", loop_specs(RIG))):
        declared = {s.name: s.default for s in specs}
        values = tree[key]["ros__parameters"]
        assert set(values) <= set(declared), set(values) - set(declared)
        for name, value in values.items():
            assert (tuple(value) if isinstance(value, list) else value) == declared[name], name
    assert tree["/**/current_loop"]["ros__parameters"]["mode"] == RIG.current_loop.mode
