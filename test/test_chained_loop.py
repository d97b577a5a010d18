"""drive_io hosting the rig's whole 1 kHz chain (controllers:=[support_sensing, planner,
current_loop]): each sample pair (hw/joint_raw and hw/support_raw of one stamp) is
answered by the three cores run in order on that one instant, the planner's reference
being that of the same tick; every output reaches its topic after the write; a chain
that does not fit is refused with the missing value named and nothing powered; an
exception in any chained controller trips controller_fault in that sample; and the
chain's tick leaves nothing on the heap."""

from __future__ import annotations

import gc
import tracemalloc
from typing import Any

import numpy as np
import pytest
from exo4_control.current_loop import CurrentLoop
from exo4_control.planner import Planner
from exo4_description.errors import ConfigError
from exo4_description.ros.qos import LATCHED_QOS, LOOP_QOS
from exo4_description.ros.stamps import set_stamp_ns, to_nanoseconds
from exo4_description.ros.testing import InProcessRos, MessageLog
from exo4_drivers.drive_io_node import DriveIo
from exo4_drivers.encoders import counts_from_q_m
from exo4_drivers.force_sensing import SupportForceSensor, volts_from_force
from exo4_drivers.supervisor import DriveState
from exo4_drivers.topic_backend import TopicBackend
from exo4_drivers.torque_sensing import TorqueCalibration, volts_from_tau
from exo4_drivers.trips import CONTROLLER_FAULT, SENSOR_STALE
from geometry_msgs.msg import PointStamped, WrenchStamped
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from testkit.rig import RIG
from trajectory_msgs.msg import JointTrajectory

from exo4_description import ExoModel, topics

pytestmark = [pytest.mark.ros, pytest.mark.timeout(180)]

CHAIN = ["support_sensing", "planner", "current_loop"]
Q0 = np.radians([60.0, 300.0, 40.0, 80.0])
TAU = np.array([1.5, -6.0, 3.0, 0.25])
T0 = 1_000_000_000
MS = 1_000_000


def _joint(k: int) -> JointState:
    q = Q0 + 0.002 * np.sin(0.05 * k + np.arange(4))
    m = JointState()
    m.name = list(RIG.joints.name)
    set_stamp_ns(m.header.stamp, T0 + k * MS)
    m.position = counts_from_q_m(q - RIG.q_0, RIG.joints.counts_per_rad).tolist()
    m.effort = volts_from_tau(TAU + 0.1 * np.cos(0.07 * k),
                              TorqueCalibration.from_rig(RIG)).tolist()
    return m


def _forces(k: int) -> tuple[np.ndarray, np.ndarray]:
    return (np.array([1.0, -0.5, 0.3]) * np.sin(0.03 * k),
            np.array([2.0, 1.0, -1.5]) * np.cos(0.04 * k))


def _support(k: int, node: Any) -> JointState:
    f_ua, f_la = _forces(k)
    p = node.params
    m = JointState()
    m.name = list(topics.SUPPORT_CHANNELS)
    set_stamp_ns(m.header.stamp, T0 + k * MS)
    m.effort = (volts_from_force(f_ua, p.upper_arm.calibration).tolist()
                + volts_from_force(f_la, p.lower_arm.calibration).tolist())
    return m


def _chained_drive_io(ros: InProcessRos, *, extra: tuple[Parameter, ...] = (),
                      **kwargs: Any) -> tuple[DriveIo, dict[str, Any]]:
    dio = ros.add(DriveIo(context=ros.context, namespace=ros.namespace, **kwargs,
                          parameter_overrides=[
                              Parameter("controllers", value=CHAIN),
                              # A wall-clock limit: a loaded machine that preempts a
                              # tick for 4 ms would trip it; not what these test.
                              Parameter("overrun_periods", value=1000), *extra]))
    return dio, {n.get_name(): n for n in dio.hosted_nodes}


class Probe:
    """The rig's side (raw samples in) and every observer topic (out)."""

    def __init__(self, ros: InProcessRos, dio: DriveIo, nodes: dict[str, Any]) -> None:
        p = ros.node("probe")
        self.ros, self.nodes = ros, nodes
        self.raw = p.create_publisher(JointState, topics.JOINT_RAW, LOOP_QOS)
        self.support = p.create_publisher(JointState, topics.SUPPORT_RAW, LOOP_QOS)
        self.dc = MessageLog(p, JointState, topics.DRIVE_COMMAND)
        self.logs = {
            topics.JOINT_STATES: MessageLog(p, JointState, topics.JOINT_STATES),
            topics.CURRENT_COMMAND: MessageLog(p, JointState, topics.CURRENT_COMMAND),
            topics.JOINT_REFERENCE: MessageLog(p, JointTrajectory, topics.JOINT_REFERENCE),
            topics.HUMAN_POSITION_ESTIMATE: MessageLog(p, PointStamped,
                                                       topics.HUMAN_POSITION_ESTIMATE),
            topics.UPPER_ARM_FORCE: MessageLog(p, WrenchStamped, topics.UPPER_ARM_FORCE),
            topics.LOWER_ARM_FORCE: MessageLog(p, WrenchStamped, topics.LOWER_ARM_FORCE)}
        self.enable = MessageLog(p, Bool, topics.DRIVE_ENABLE, qos=LATCHED_QOS)
        logs = (self.dc, *self.logs.values())
        # Matched on both sides: a writer that has not matched the probe's reader yet
        # drops what it sends (reliable QoS only covers matched readers).
        writers = [dio._js_pub, dio._backend._cmd_pub, nodes["current_loop"]._pub,  # noqa: SLF001
                   nodes["planner"]._traj_pub, nodes["planner"]._est_pub,         # noqa: SLF001
                   *(ch.pub for ch in nodes["support_sensing"]._channels)]        # noqa: SLF001
        ros.wait_for(lambda: self.raw.get_subscription_count() > 0
                     and self.support.get_subscription_count() > 0
                     and all(w.get_subscription_count() > 0 for w in writers)
                     and all(log.subscription.get_publisher_count() > 0 for log in logs),
                     30.0, "discovery of drive_io and its hosted chain")

    def sample(self, k: int, *, support_first: bool = True, support: bool = True) -> None:
        """Publish sample k (both halves, in the given order) and wait for its answer."""
        n = len(self.dc)
        joint = (self.raw, _joint(k))
        if not support:
            self.raw.publish(joint[1])
            return
        pair = [(self.support, _support(k, self.nodes["support_sensing"])), joint]
        for pub, msg in pair if support_first else pair[::-1]:
            pub.publish(msg)
        if support:
            self.ros.wait_for(lambda: len(self.dc) > n, 30.0, f"the answer to sample {k}")
            assert to_nanoseconds(self.dc.last.header.stamp) == T0 + k * MS


def test_each_sample_pair_is_answered_by_the_three_cores_in_one_tick() -> None:
    """hw/drive_command k = CurrentLoop(q_r of the planner's tick k) after
    Planner(forces of support sample k) after the support sensors on sample k, bit for
    bit against the cores run here, whichever half of the pair comes first; every
    observer topic carries the tick's value stamped k; none of the chained controllers
    subscribes to the topics the chain feeds it."""
    with InProcessRos() as ros:
        dio, nodes = _chained_drive_io(ros)
        probe = Probe(ros, dio, nodes)
        assert dio.chain is not None and dio.chain.chained == (False, True, True)
        ss, pl, cl = nodes["support_sensing"], nodes["planner"], nodes["current_loop"]
        for node, topic in ((ss, topics.SUPPORT_RAW), (ss, topics.JOINT_STATES),
                            (pl, topics.JOINT_STATES), (pl, topics.LOWER_ARM_FORCE),
                            (cl, topics.JOINT_REFERENCE), (cl, topics.JOINT_STATES)):
            assert not [s for s in node.subscriptions if s.topic_name.endswith("/" + topic)], \
                f"{node.get_name()} subscribes to {topic}"
        sensors = (SupportForceSensor(ss.params.upper_arm),
                   SupportForceSensor(ss.params.lower_arm))
        planner = Planner(ExoModel(RIG), pl.params.core, t_s=RIG.t_s,
                          restart_time=RIG.planner.restart_time,
                          soft_start_mass=RIG.planner.soft_start_mass,
                          soft_start_time=RIG.planner.soft_start_time)
        loop = CurrentLoop(RIG.drives, cl.params.core, t_s=RIG.t_s,
                           soft_start_time=RIG.planner.soft_start_time)
        model = ExoModel(RIG)
        js = probe.logs[topics.JOINT_STATES]
        for k in range(40):
            probe.sample(k, support_first=k % 2 == 0)
            ros.wait_for(lambda k=k: all(len(log) > k for log in probe.logs.values()), 30.0,
                         f"the observers' copies of tick {k}")
            for topic, log in probe.logs.items():
                assert to_nanoseconds(log.last.header.stamp) == T0 + k * MS, topic
            state = js.last
            q, dq = np.asarray(state.position), np.asarray(state.velocity)
            v = np.asarray(_support(k, ss).effort)
            dt = None if k == 0 else RIG.t_s
            f_ua, f_la = sensors[0].update(v[:3], dt), sensors[1].update(v[3:], dt)
            if k == 0:
                planner.reset(q, dq)
                loop.reset(q, model.gravity_torque(q))
            ref = planner.step(q, dq, f_ua, f_la)
            i_r = loop.step(np.asarray(state.effort), dq, ref.q_r, q)
            np.testing.assert_array_equal(np.asarray(probe.dc.last.effort), i_r,
                                          err_msg=f"sample {k}")
            lf = probe.logs[topics.LOWER_ARM_FORCE].last.wrench.force
            np.testing.assert_array_equal([lf.x, lf.y, lf.z], f_la)
            point = probe.logs[topics.JOINT_REFERENCE].last.points[0]
            np.testing.assert_array_equal(point.positions, ref.q_r)
            np.testing.assert_array_equal(probe.logs[topics.CURRENT_COMMAND].last.effort, i_r)
        assert dio.supervisor.enabled and dio.chain.ticks == 40
        assert np.any(np.asarray(probe.dc.last.effort) != 0.0)


def test_observer_every_thins_the_controllers_topics_and_nothing_else() -> None:
    """observer_every 3: the controllers' outputs go out for samples 0, 3, 6, ... with
    those ticks' stamps; joint_states and hw/drive_command answer every sample."""
    with InProcessRos() as ros:
        dio, nodes = _chained_drive_io(ros, extra=(Parameter("observer_every", value=3),))
        probe = Probe(ros, dio, nodes)
        for k in range(10):
            probe.sample(k)
        every = probe.logs[topics.JOINT_STATES]
        ros.wait_for(lambda: len(every) == 10, 30.0, "joint_states of the 10 samples")
        thinned = {t: log for t, log in probe.logs.items() if t != topics.JOINT_STATES}
        ros.wait_for(lambda: all(len(log) >= 4 for log in thinned.values()), 30.0,
                     "the thinned observers")
        ros.spin_some(20)             # anything extra would have come by now
        want = [T0 + k * MS for k in (0, 3, 6, 9)]
        for topic, log in thinned.items():
            assert [to_nanoseconds(m.header.stamp) for m in log.messages] == want, topic
        assert len(probe.dc) == 10 and dio.chain is not None and dio.chain.ticks == 10


def test_a_support_sample_that_never_comes_is_held_then_trips_sensor_stale() -> None:
    """Joint samples without their support half are answered one sample late (when the
    next joint sample shows the pair will not complete) on the held forces, and more
    than support_sensing's stale_periods of them trip sensor_stale."""
    with InProcessRos() as ros:
        dio, nodes = _chained_drive_io(ros)
        probe = Probe(ros, dio, nodes)
        for k in range(5):
            probe.sample(k)
        stale = nodes["support_sensing"].params.stale_periods
        first_missing = 5
        probe.sample(first_missing, support=False)
        for k in range(first_missing + 1, first_missing + stale + 2):
            n = len(probe.dc)
            probe.sample(k, support=False)
            ros.wait_for(lambda n=n: len(probe.dc) > n, 30.0, f"the answer to {k - 1}")
            assert to_nanoseconds(probe.dc.last.header.stamp) == T0 + (k - 1) * MS
        sup = dio.supervisor
        assert sup.state is DriveState.TRIPPED and sup.trip is not None
        assert sup.trip.name == SENSOR_STALE
        assert sup.trip.value == stale + 1
        assert dio._backend.unpaired == stale + 1  # type: ignore[attr-defined]


def test_a_refused_joint_sample_still_has_its_supports_watched() -> None:
    """A joint sample with a non-finite torque volt is refused (drive_io trips
    non_finite_sensor, nothing is published on joint_states): support_sensing still
    runs on the support half of that instant and publishes its forces, while the planner
    and the current loop, which need the joint values, do not run."""
    with InProcessRos() as ros:
        dio, nodes = _chained_drive_io(ros)
        probe = Probe(ros, dio, nodes)
        for k in range(3):
            probe.sample(k)
        bad = _joint(3)
        bad.effort = [float("nan"), *bad.effort[1:]]
        n = len(probe.dc)
        probe.support.publish(_support(3, nodes["support_sensing"]))
        probe.raw.publish(bad)
        ros.wait_for(lambda: len(probe.dc) > n, 30.0, "the answer to the refused sample")
        force = probe.logs[topics.LOWER_ARM_FORCE]
        ros.wait_for(lambda: len(force) >= 4, 30.0, "the forces of the refused sample")
        assert to_nanoseconds(force.last.header.stamp) == T0 + 3 * MS
        assert np.all(np.asarray(probe.dc.last.effort) == 0.0)
        assert dio.supervisor.trip is not None
        assert dio.supervisor.trip.name == "non_finite_sensor"
        ros.spin_some(20)
        for topic in (topics.JOINT_STATES, topics.JOINT_REFERENCE, topics.CURRENT_COMMAND):
            assert to_nanoseconds(probe.logs[topic].last.header.stamp) == T0 + 2 * MS, topic


@pytest.mark.parametrize("who", CHAIN)
def test_an_exception_in_each_chained_controller_trips_in_that_sample(who: str) -> None:
    """A core that raises inside the chain: that sample is answered with zero, the
    enable line drops and the latched trip is controller_fault naming the controller."""
    with InProcessRos() as ros:
        dio, nodes = _chained_drive_io(ros)
        probe = Probe(ros, dio, nodes)
        for k in range(3):
            probe.sample(k)
        assert np.any(np.asarray(probe.dc.last.effort) != 0.0)

        def boom(*args: Any, **kwargs: Any) -> Any:
            raise FloatingPointError(f"{who} blew up")
        node = nodes[who]
        if who == "support_sensing":
            node._channels[1].sensor.update = boom  # noqa: SLF001
        else:
            node.core.step = boom
        probe.sample(3)
        assert np.all(np.asarray(probe.dc.last.effort) == 0.0)
        sup = dio.supervisor
        assert sup.state is DriveState.TRIPPED and sup.trip is not None
        assert (sup.trip.name, sup.trip.sample) == (CONTROLLER_FAULT, 3)
        assert sup.trip.detail.startswith(f"{who}: FloatingPointError")
        ros.wait_for(lambda: len(probe.enable) > 0 and not probe.enable.last.data, 30.0,
                     "hw/drive_enable False")


class _NoSupports(TopicBackend):
    reads_supports = False


@pytest.mark.parametrize(("chain", "backend", "missing"), [
    (CHAIN, _NoSupports, "support_sensing reads 'v_s'"),
    (["support_sensing"], TopicBackend, "does not provide 'i_r'"),
    (["support_sensing", "planner"], TopicBackend, "planner reads 'limited' of the previous"),
])
def test_a_chain_that_does_not_fit_is_refused_and_nothing_is_powered(
        chain: list[str], backend: type[TopicBackend], missing: str) -> None:
    """drive_io refuses to start with a chain whose inputs are not provided (by the
    backend or an earlier controller), naming the value in one line; the drives'
    enable line only ever says False."""
    with InProcessRos() as ros:
        probe = ros.node("probe")
        enable = MessageLog(probe, Bool, topics.DRIVE_ENABLE, qos=LATCHED_QOS)
        host = ros.node("host")
        with pytest.raises(ConfigError, match=missing) as err:
            DriveIo(context=ros.context, namespace=ros.namespace,
                    backend=backend(host, joint_names=tuple(RIG.joints.name)),
                    parameter_overrides=[Parameter("controllers", value=chain)])
        assert "\n" not in str(err.value)
        ros.wait_for(lambda: len(enable) > 0, 30.0, "the enable line's state")
        assert not any(m.data for m in enable.messages)


@pytest.mark.slow
def test_the_chains_tick_leaves_nothing_on_the_heap() -> None:
    """After warm-up, the three chained controllers' ticks and publications keep no
    memory per tick in exo4's files: what two windows of 2000 and 6000 ticks leave
    allocated is the same few kB (a fixed set of last values, no growth).  The tick's
    temporaries are freed by reference counting; the GC is off, as in drive_io's loop."""
    with InProcessRos() as ros:
        dio, nodes = _chained_drive_io(ros)
        host = dio.chain
        assert host is not None
        v = host.values
        ss = nodes["support_sensing"]

        def run(k0: int, n: int) -> None:
            for k in range(k0, k0 + n):
                np.copyto(v["q"], Q0 + 0.002 * np.sin(0.05 * k + np.arange(4)))
                np.copyto(v["dq"], 0.1 * np.cos(0.05 * k + np.arange(4)))
                np.copyto(v["tau_L"], TAU)
                np.copyto(v["v_s"], np.asarray(_support(k, ss).effort))
                v["support_age"][0] = 0
                assert host.tick(k, T0 + k * MS)[1] is None
                host.publish(T0 + k * MS)

        run(0, 1000)
        kept = []
        gc.collect()
        gc.disable()
        try:
            for k0, n in ((1000, 2000), (3000, 6000)):
                tracemalloc.start()
                before = tracemalloc.take_snapshot()
                run(k0, n)
                after = tracemalloc.take_snapshot()
                tracemalloc.stop()
                own = [s for s in after.compare_to(before, "lineno")
                       if "/exo4_" in str(s.traceback) and "/test/" not in str(s.traceback)]
                kept.append((sum(s.size_diff for s in own), sum(s.count_diff for s in own),
                             own[:3]))
        finally:
            gc.enable()
        (small, n_small, _), (large, n_large, where) = kept
        assert large < 8192 and n_large < 100, f"{large} B in {n_large} objects: {where}"
        assert large <= small + 1024, f"grew from {small} B to {large} B: {where}"
