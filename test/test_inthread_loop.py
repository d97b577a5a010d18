"""drive_io running the current loop in its own thread (controllers:=[current_loop], loaded
through the exo4.controllers entry point): each raw sample is answered by the law of
exo4_control's CurrentLoop on the very joint state drive_io publishes, the hosted node keeps
its run-time parameters, a planner that stops publishing makes drive_io trip
reference_stale a counted number of samples after its last reference, and the drive_io
executable runs the layout as a process."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from exo4_control.current_loop import CurrentLoop
from exo4_control.params import CurrentLoopParams
from exo4_description.controller import available_controllers
from exo4_description.ros.qos import LATCHED_QOS, LOOP_QOS
from exo4_description.ros.stamps import set_stamp_ns, to_nanoseconds
from exo4_description.ros.testing import InProcessRos, MessageLog, NodeProcess, WaitTimeoutError
from exo4_drivers.drive_io_node import DriveIo
from exo4_drivers.encoders import counts_from_q_m
from exo4_drivers.supervisor import DriveState
from exo4_drivers.torque_sensing import TorqueCalibration, volts_from_tau
from exo4_drivers.trips import REFERENCE_STALE
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from testkit.rig import RIG
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from exo4_description import ExoModel, topics

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]

Q0 = np.radians([60.0, 300.0, 40.0, 80.0])
TAU = np.array([1.5, -6.0, 3.0, 0.25])
T0 = 1_000_000_000


def _raw(k: int) -> JointState:
    q = Q0 + 0.002 * np.sin(0.05 * k + np.arange(4))
    m = JointState()
    m.name = list(RIG.joints.name)
    set_stamp_ns(m.header.stamp, T0 + k * 1_000_000)
    m.position = counts_from_q_m(q - RIG.q_0, RIG.joints.counts_per_rad).tolist()
    cal = TorqueCalibration.from_rig(RIG)
    m.effort = volts_from_tau(TAU + 0.1 * np.cos(0.07 * k), cal).tolist()
    return m


def test_the_current_loop_is_registered_as_a_controller() -> None:
    """exo4_control advertises its law under the entry-point group drive_io loads from."""
    assert "current_loop" in available_controllers()


def _hosted_drive_io(ros: InProcessRos) -> tuple[DriveIo, Any]:
    """drive_io with controllers:=[current_loop] in `ros`, and its hosted current_loop node."""
    dio = ros.add(DriveIo(context=ros.context, namespace=ros.namespace,
                          parameter_overrides=[
                              Parameter("controllers", value=["current_loop"]),
                              # A wall-clock limit: a loaded machine that preempts a
                              # call for 4 ms would trip it; not what these test.
                              Parameter("overrun_periods", value=1000)]))
    (cl_node,) = dio.hosted_nodes
    return dio, cl_node


def test_each_sample_is_answered_by_the_current_loop_in_drive_ios_thread(
        ros: InProcessRos, probe: Node) -> None:
    """hw/drive_command k = CurrentLoop.step on joint_states k (bit for bit; q_r held at
    the start pose, no planner), stamped k, for as many samples as the held start pose
    may stand in for a planner reference (54 with rig.yaml's reference_max_age 3 and
    reference_stale_ticks 50), through a mode change on the hosted current_loop node at
    sample 30; current_command carries the same command."""
    dio, cl_node = _hosted_drive_io(ros)
    raw = probe.create_publisher(JointState, topics.JOINT_RAW, LOOP_QOS)
    js = MessageLog(probe, JointState, topics.JOINT_STATES)
    dc = MessageLog(probe, JointState, topics.DRIVE_COMMAND)
    cc = MessageLog(probe, JointState, topics.CURRENT_COMMAND)
    # Matched on both sides: a writer that has not matched the probe's reader yet
    # would drop the first samples' messages (reliable QoS only covers matched ones).
    writers = (dio._js_pub, dio._backend._cmd_pub, cl_node._pub)  # type: ignore[attr-defined]
    ros.wait_for(lambda: raw.get_subscription_count() > 0
                 and all(w.get_subscription_count() > 0 for w in writers)
                 and all(log.subscription.get_publisher_count() > 0
                         for log in (js, dc, cc)),
                 30.0, "discovery of drive_io and its hosted current_loop")
    core = CurrentLoop(RIG.drives, CurrentLoopParams.from_rig(RIG), t_s=RIG.t_s,
                       kernel=False)
    model = ExoModel(RIG)
    q_hold = None
    p_cl = cl_node.params
    n_samples = p_cl.reference_max_age + p_cl.reference_stale_ticks + 1
    assert n_samples > 30
    for k in range(n_samples):
        if k == 30:
            result = cl_node.set_parameters([Parameter("mode", value="none")])
            assert result[0].successful, result[0].reason
            core.set_mode("none")
        n = len(dc)
        raw.publish(_raw(k))
        ros.wait_for(lambda n=n: len(dc) > n and len(js) > n and len(cc) > n, 30.0,
                     f"the answer to sample {k}")
        state = js.last
        assert to_nanoseconds(dc.last.header.stamp) == T0 + k * 1_000_000
        assert to_nanoseconds(state.header.stamp) == T0 + k * 1_000_000
        q = np.asarray(state.position)
        if q_hold is None:
            q_hold = q.copy()
            core.reset(q, model.gravity_torque(q))
        expected = core.step(np.asarray(state.effort), np.asarray(state.velocity),
                             q_hold, q)
        np.testing.assert_array_equal(np.asarray(dc.last.effort), expected,
                                      err_msg=f"sample {k}")
        np.testing.assert_array_equal(np.asarray(cc.last.effort), expected)
    assert cl_node.core.mode == "none"
    assert dio._host is not None and dio._host.ticks == n_samples
    assert dio.supervisor.enabled


def test_a_planner_that_stops_trips_reference_stale_in_drive_io_counted_in_samples(
        ros: InProcessRos, probe: Node) -> None:
    """A probe plays the planner (the reference of sample k-1 reaches the hosted
    current_loop before sample k) up to its reference of sample 19, then stops.  drive_io
    answers every sample with the law's command up to sample 19 + reference_max_age +
    reference_stale_ticks (72 with rig.yaml's 3 and 50) and the next one, 73, with zero;
    the drives are disabled and the latched trip is reference_stale at sample 73."""
    dio, cl_node = _hosted_drive_io(ros)
    raw = probe.create_publisher(JointState, topics.JOINT_RAW, LOOP_QOS)
    ref = probe.create_publisher(JointTrajectory, topics.JOINT_REFERENCE, LOOP_QOS)
    dc = MessageLog(probe, JointState, topics.DRIVE_COMMAND)
    enable = MessageLog(probe, Bool, topics.DRIVE_ENABLE, qos=LATCHED_QOS)
    ros.wait_for(lambda: raw.get_subscription_count() > 0
                 and ref.get_subscription_count() > 0
                 and dio._backend._cmd_pub.get_subscription_count() > 0  # type: ignore[attr-defined]
                 and dc.subscription.get_publisher_count() > 0, 30.0,
                 "discovery of drive_io and its hosted current_loop")
    last_ref = 19
    p_cl = cl_node.params
    trip_at = last_ref + p_cl.reference_max_age + p_cl.reference_stale_ticks + 1
    q_r = Q0 + 0.001
    for k in range(trip_at + 1):
        if 0 < k <= last_ref + 1:
            stamp = T0 + (k - 1) * 1_000_000
            m = JointTrajectory()
            set_stamp_ns(m.header.stamp, stamp)
            m.joint_names = list(RIG.joints.name)
            m.points = [JointTrajectoryPoint(positions=q_r.tolist())]
            ref.publish(m)
            ros.wait_for(lambda s=stamp: cl_node._latest_ref_ns == s, 30.0,  # noqa: SLF001
                         f"the reference of sample {k - 1} at the hosted current_loop")
        n = len(dc)
        raw.publish(_raw(k))
        ros.wait_for(lambda n=n: len(dc) > n, 30.0, f"the answer to sample {k}")
        assert to_nanoseconds(dc.last.header.stamp) == T0 + k * 1_000_000
        if k < trip_at:
            assert dio.supervisor.enabled, f"stopped at sample {k}: {dio.supervisor.trip}"
            assert np.any(np.asarray(dc.last.effort) != 0.0), f"sample {k}"
    assert np.all(np.asarray(dc.last.effort) == 0.0), "the stale sample answered with 0"
    sup = dio.supervisor
    assert sup.state is DriveState.TRIPPED and sup.trip is not None
    assert (sup.trip.name, sup.trip.sample) == (REFERENCE_STALE, trip_at)
    assert sup.trip.value == trip_at - last_ref
    ros.wait_for(lambda: len(enable) > 0 and not enable.last.data, 30.0,
                 "hw/drive_enable False")
    assert cl_node.ref_age[1] == last_ref + 1


@pytest.mark.slow
def test_drive_io_executable_hosts_the_current_loop(
        ros: InProcessRos, probe: Node, tmp_path: Path) -> None:
    """The drive_io process with controllers:=[current_loop] answers raw samples with
    non-zero commands and serves the hosted current_loop's parameters."""
    from rcl_interfaces.srv import GetParameters
    raw = probe.create_publisher(JointState, topics.JOINT_RAW, LOOP_QOS)
    dc = MessageLog(probe, JointState, topics.DRIVE_COMMAND)
    with NodeProcess("drive_io", domain_id=ros.domain_id, log_dir=tmp_path,
                     params={"controllers": ["current_loop"], "overrun_periods": 1000}):
        ros.wait_for(lambda: raw.get_subscription_count() > 0
                     and dc.subscription.get_publisher_count() > 0, 60.0,
                     "the drive_io process")
        for k in range(20):
            n = len(dc)
            raw.publish(_raw(k))
            ros.wait_for(lambda n=n: len(dc) > n, 10.0, f"the answer to sample {k}")
        assert np.any(np.asarray(dc.last.effort) != 0.0)
        client = probe.create_client(GetParameters, "current_loop/get_parameters")
        ros.wait_for(client.service_is_ready, 60.0, "current_loop/get_parameters")
        # service_is_ready says the server reads requests, not that its answer can
        # reach this client yet (under load an answer was lost); the call is
        # idempotent, so a lost answer is asked for again.
        for attempt in range(6):
            future = client.call_async(GetParameters.Request(names=["mode"]))
            try:
                ros.wait_for(future.done, 10.0, "the hosted current_loop's parameters")
                break
            except WaitTimeoutError:
                client.remove_pending_request(future)
                if attempt == 5:
                    raise
        assert future.result().values[0].string_value == "dob_dltc"


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))
