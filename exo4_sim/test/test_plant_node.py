"""Layer 2: the plant node (the virtual rig) in its own Context.

A probe plays drive_io and the planner: it answers each raw sample with hw/drive_command
and joint_reference stamped like it.  Checked: the start waits for the graph and says
what is missing; lockstep advances only when every barrier topic has answered the sample;
the published raw signals are exactly those of an `exo4_sim.Plant` stepped directly with
the same commands; the lockstep timeout advances with zero i_r; trial/done at the end;
k_s changes blend in and bad values are refused; sim.yaml agrees with the node.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from exo4_description.model import ExoModel
from exo4_description.ros.qos import LATCHED_QOS, LOOP_QOS
from exo4_description.ros.stamps import set_stamp_ns, to_nanoseconds
from exo4_description.ros.testing import InProcessRos, MessageLog
from exo4_sim.errors import SimError
from exo4_sim.plant_node import TRIAL_DONE, TRIALS, PlantNode, make_trial, parameter_specs
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from testkit.rig import RIG
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from exo4_description import topics
from exo4_sim import Plant, PlantPerturbation

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]

SIM_YAML = Path(__file__).resolve().parents[1] / "config" / "sim.yaml"
MS = 1_000_000


class Rig:
    """The plant node plus a probe that plays drive_io (enable, drive_command) and the
    planner (joint_reference)."""

    def __init__(self, ros: InProcessRos, **params: Any) -> None:
        # A long lockstep timeout unless a test wants one: a loaded machine must not
        # advance the plant while a test is checking that it waits.
        overrides = {"autostart": False, "noise": True, "seed": 3, "lockstep_timeout": 60.0,
                     **params}
        self.ros = ros
        self.node: PlantNode = ros.add(PlantNode(  # type: ignore[assignment]
            context=ros.context, namespace=ros.namespace,
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()]))
        p = self.probe = ros.node("probe")
        self.raw = MessageLog(p, JointState, topics.JOINT_RAW)
        self.support = MessageLog(p, JointState, topics.SUPPORT_RAW)
        self.human = MessageLog(p, PointStamped, topics.TRUE_HUMAN_POSITION)
        self.done = MessageLog(p, Bool, TRIAL_DONE, qos=LATCHED_QOS)
        self.cmd = p.create_publisher(JointState, topics.DRIVE_COMMAND, LOOP_QOS)
        self.loop_cmd = p.create_publisher(JointState, topics.CURRENT_COMMAND, LOOP_QOS)
        self.ref = p.create_publisher(JointTrajectory, topics.JOINT_REFERENCE, LOOP_QOS)
        self.enable = p.create_publisher(Bool, topics.DRIVE_ENABLE, LATCHED_QOS)

    def connect(self) -> None:
        self.enable.publish(Bool(data=True))
        self.ros.wait_for(lambda: self.node.start()[0], 10.0,
                          "the plant to see its graph connected")
        self.ros.wait_for(lambda: len(self.raw) >= 1, 5.0, "sample 0 on hw/joint_raw")

    def answer_command(self, stamp_ns: int, i_r: Any) -> None:
        m = JointState()
        set_stamp_ns(m.header.stamp, stamp_ns)
        m.effort = [float(v) for v in i_r]
        self.cmd.publish(m)

    def answer_current_command(self, stamp_ns: int) -> None:
        m = JointState()
        set_stamp_ns(m.header.stamp, stamp_ns)
        m.effort = [0.0] * 4
        self.loop_cmd.publish(m)

    def answer_reference(self, stamp_ns: int) -> None:
        m = JointTrajectory()
        set_stamp_ns(m.header.stamp, stamp_ns)
        m.points = [JointTrajectoryPoint(positions=[0.0] * 4)]
        self.ref.publish(m)

    def answer(self, i_r: Any) -> None:
        """Answer the newest sample on both barrier topics and wait for the next one."""
        n = len(self.raw)
        ns = to_nanoseconds(self.raw.last.header.stamp)
        self.answer_command(ns, i_r)
        self.answer_current_command(ns)
        self.answer_reference(ns)
        self.ros.wait_for(lambda: len(self.raw) > n or bool(self.done.messages
                                                            and self.done.last.data),
                          5.0, f"the sample after {ns} ns")


def twin(seed: int = 3, **kwargs: Any) -> Plant:
    """The plant the node should be running (same trial, seed, mismatch)."""
    trial = make_trial("kuka", model=ExoModel(RIG))
    plant = Plant(RIG, trial=trial, k_s_la=RIG.lower_arm.k_s, k_s_ua=RIG.upper_arm.k_s,
                  perturbation=PlantPerturbation.default(), seed=seed, noise=True, **kwargs)
    return plant


def test_start_waits_for_the_graph_and_names_what_is_missing(
        ros: InProcessRos, probe: Node) -> None:
    """~/start is refused, listing the missing endpoints, until every one is there."""
    node: PlantNode = ros.add(PlantNode(  # type: ignore[assignment]
        context=ros.context, namespace=ros.namespace,
        parameter_overrides=[Parameter("autostart", value=False)]))
    ok, reason = node.start()
    assert not ok
    for part in ("subscriber of hw/joint_raw", "subscriber of hw/support_raw",
                 "publisher of hw/drive_command", "publisher of joint_reference",
                 "publisher of current_command",
                 "hw/drive_enable message"):
        assert part in reason, reason
    MessageLog(probe, JointState, topics.JOINT_RAW)
    MessageLog(probe, JointState, topics.SUPPORT_RAW)
    probe.create_publisher(JointState, topics.DRIVE_COMMAND, LOOP_QOS)
    ros.wait_for(lambda: "publisher of hw/drive_command" not in node.start()[1], 10.0,
                 "the plant to see the probe's drive_command publisher")
    ok, reason = node.start()
    assert not ok and "publisher of joint_reference" in reason
    assert "subscriber of hw/joint_raw" not in reason
    assert node.samples_published == 0


def test_lockstep_waits_for_every_barrier_and_matches_the_numpy_plant() -> None:
    """Sample k+1 comes only after drive_command AND joint_reference of sample k; the raw
    signals are bit-identical to Plant.step with the same i_r."""
    ref = twin()
    expected = [ref.reset()]
    rng = np.random.default_rng(0)
    commands = rng.uniform(-2.0, 2.0, (6, 4))
    for i_r in commands:
        expected.append(ref.step(i_r))
    with InProcessRos() as ros:
        rig = Rig(ros)
        rig.connect()
        # Only the commands of sample 0: the plant must not advance.
        rig.answer_command(0, commands[0])
        rig.answer_current_command(0)
        ros.spin_some(50)
        assert len(rig.raw) == 1 and rig.node.steps == 0, "advanced without joint_reference"
        # A reference for another stamp does not complete the barrier either.
        rig.answer_reference(5 * MS)
        ros.spin_some(50)
        assert len(rig.raw) == 1, "advanced on a joint_reference of the wrong stamp"
        rig.answer_reference(0)
        ros.wait_for(lambda: len(rig.raw) == 2, 5.0, "sample 1")
        # Sample 1: drive_command and joint_reference but no current_command yet.
        rig.answer_command(MS, commands[1])
        rig.answer_reference(MS)
        ros.spin_some(50)
        assert len(rig.raw) == 2, "advanced without current_command"
        rig.answer_current_command(MS)
        ros.wait_for(lambda: len(rig.raw) == 3, 5.0, "sample 2")
        for i_r in commands[2:]:
            rig.answer(i_r)
        assert len(rig.raw) == len(expected)
        for k, (msg, exp) in enumerate(zip(rig.raw.messages, expected, strict=True)):
            assert to_nanoseconds(msg.header.stamp) == k * MS
            assert list(msg.name) == list(RIG.joints.name)
            np.testing.assert_array_equal(msg.position, exp.encoder_counts.astype(float))
            np.testing.assert_array_equal(msg.effort, exp.torque_v)
            sup = rig.support.messages[k]
            assert list(sup.name) == list(topics.SUPPORT_CHANNELS)
            np.testing.assert_array_equal(sup.effort, exp.support_v)
            hp = rig.human.messages[k].point
            np.testing.assert_array_equal([hp.x, hp.y, hp.z], exp.truth.x_h_la)
        assert rig.node.timeouts == 0


def test_lockstep_timeout_advances_with_zero_current() -> None:
    """Nobody answers: after lockstep_timeout the plant steps with i_r = 0 and counts it."""
    ref = twin()
    expected = [ref.reset(), ref.step(np.zeros(4)), ref.step(np.zeros(4))]
    with InProcessRos() as ros:
        rig = Rig(ros, lockstep_timeout=0.05)
        rig.connect()
        ros.wait_for(lambda: len(rig.raw) >= 3, 5.0, "two samples after timeouts")
        assert rig.node.timeouts >= 2
        for msg, exp in zip(rig.raw.messages[:3], expected, strict=True):
            np.testing.assert_array_equal(msg.position, exp.encoder_counts.astype(float))
            np.testing.assert_array_equal(msg.effort, exp.torque_v)


def test_barrier_shrinks_at_run_time_and_never_grows() -> None:
    """Dropping joint_reference from barrier_topics (its node died) completes a sample
    that waited only for it, and later samples no longer wait for it; a topic the plant
    did not subscribe at start-up is refused with the reason, the old barrier kept."""
    with InProcessRos() as ros:
        rig = Rig(ros, barrier_topics=[topics.DRIVE_COMMAND, topics.JOINT_REFERENCE])
        rig.connect()
        node = rig.node
        bad = node.set_parameters([Parameter(
            "barrier_topics", value=[topics.DRIVE_COMMAND, topics.CURRENT_COMMAND])])[0]
        assert not bad.successful and "only shrink" in bad.reason, bad.reason
        assert node.params.barrier_topics == (topics.DRIVE_COMMAND, topics.JOINT_REFERENCE)
        rig.answer_command(0, np.zeros(4))
        ros.spin_some(50)
        assert len(rig.raw) == 1, "advanced without joint_reference"
        ok = node.set_parameters([Parameter("barrier_topics", value=[topics.DRIVE_COMMAND])])
        assert ok[0].successful, ok[0].reason
        ros.wait_for(lambda: len(rig.raw) == 2, 5.0, "sample 1 once the barrier shrank")
        rig.answer_command(MS, np.zeros(4))
        ros.wait_for(lambda: len(rig.raw) == 3, 5.0, "sample 2 on the drive command alone")
        assert node.timeouts == 0


def test_trial_done_after_the_duration() -> None:
    """duration 5 ms: samples 0..5 are published, then trial/done True and no more."""
    with InProcessRos() as ros:
        rig = Rig(ros, duration=0.005)
        rig.connect()
        # Generous waits: they only end a hung test (a fresh-clone run beside another
        # suite and two busy processes waited more than 5 s for trial/done True).
        ros.wait_for(lambda: bool(rig.done.messages), 60.0, "the latched trial/done False")
        assert rig.done.last.data is False
        for _ in range(6):
            rig.answer(np.zeros(4))
        ros.wait_for(lambda: bool(rig.done.last.data), 60.0, "trial/done True")
        assert len(rig.raw) == 6 and rig.node.samples_published == 6
        assert rig.node.steps == 5
        assert rig.node.plant.t == pytest.approx(0.005)


def test_stiffness_changes_blend_in_and_bad_values_are_refused() -> None:
    """k_s_la moves linearly to the new value over stiffness_blend_time (plant time);
    negative, NaN, wrong-length and wrong-type values are refused, the old value kept."""
    with InProcessRos() as ros:
        rig = Rig(ros, stiffness_blend_time=0.004)
        rig.connect()
        node = rig.node
        k0 = float(RIG.lower_arm.k_s[0])
        for bad in ([-5.0, 100.0, 100.0], [float("nan")] * 3, [300.0, 300.0],
                    "soft"):
            result = node.set_parameters([Parameter("k_s_la", value=bad)])[0]
            assert not result.successful, bad
            # rclpy itself refuses the wrong type ("expected DOUBLE_ARRAY"); ours name it.
            assert ("k_s_la" in result.reason if not isinstance(bad, str)
                    else "DOUBLE_ARRAY" in result.reason), result.reason
        assert list(node.get_parameter("k_s_la").value) == [k0] * 3
        assert node.params.k_s_la.tolist() == [k0] * 3
        assert node.set_parameters([Parameter("k_s_la", value=[312.0] * 3)])[0].successful
        seen = []
        for _ in range(6):
            rig.answer(np.zeros(4))
            seen.append(float(node.plant.spring_la.k_s[0]))
        # Linear in plant time from k0 at t = 0 to 312 at t = 4 ms, then held.
        expected = [k0 + (312.0 - k0) * min(i / 4, 1.0) for i in range(6)]
        np.testing.assert_allclose(seen, expected, rtol=1e-12)
        # The read-only ones stay.
        assert not node.set_parameters([Parameter("seed", value=9)])[0].successful


def test_bad_start_up_parameters_are_refused() -> None:
    """A negative stiffness given at start-up stops the node from being built."""
    from exo4_description.errors import ConfigError
    with InProcessRos() as ros, pytest.raises(ConfigError, match="k_s_la"):
        PlantNode(context=ros.context, parameter_overrides=[
            Parameter("k_s_la", value=[-1.0, 1.0, 1.0])])


def test_make_trial_knows_every_trial_name() -> None:
    model = ExoModel(RIG)
    names = {make_trial(t, model=model).name for t in TRIALS}
    assert names == {"kuka_circle", "step_q1", "step_q2", "step_q3", "step_q4", "step_all",
                     "idle"}
    assert make_trial("kuka", model=model, kuka_turns=3.0).duration == pytest.approx(
        0.5 + 1.0 + 3 * 2 * np.pi)
    with pytest.raises(SimError):
        make_trial("step_q5", model=model)


def test_sim_yaml_holds_only_declared_parameters_at_their_defaults() -> None:
    """Every key of config/sim.yaml is a plant parameter and equals its default."""
    tree = yaml.safe_load(SIM_YAML.read_text(encoding="utf-8"))
    assert set(tree) == {"/**/plant"}
    values = tree["/**/plant"]["ros__parameters"]
    specs = {s.name: s for s in parameter_specs(RIG)}
    assert set(values) <= set(specs), set(values) - set(specs)
    for name, value in values.items():
        default = specs[name].default
        assert (tuple(value) if isinstance(value, list) else value) == default, name
