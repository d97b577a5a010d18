"""In-process tests of the trial_recorder node (own Context and ROS domain per test)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from exo4_description.errors import ConfigError
from exo4_description.ros.qos import LOOP_QOS
from exo4_description.ros.testing import InProcessRos
from exo4_drivers.recorder_node import TrialRecorder, trial_metadata
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from exo4_drivers import bagio

pytestmark = pytest.mark.ros

TS = bagio.jazzy_typestore()


def _recorder(ros: InProcessRos, out: Path, **params) -> TrialRecorder:
    params.setdefault("output", str(out))
    params.setdefault("snapshot_delay", 0.0)
    params.setdefault("snapshot_timeout", 3.0)
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    node = TrialRecorder(context=ros.context, namespace=ros.namespace,
                         parameter_overrides=overrides)
    ros.add(node)
    return node


def _read(bag: Path) -> tuple[dict[str, list], dict[str, int], dict[str, str]]:
    msgs: dict[str, list] = {}
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        for conn, _t, raw in reader.messages():
            msgs.setdefault(conn.topic, []).append(TS.deserialize_cdr(raw, conn.msgtype))
        custom = dict(reader.storage.metadata.custom or {})
    return msgs, counts, custom


def test_records_messages_metadata_and_parameter_snapshots(tmp_path):
    """Published samples are in the bag in order, with the trial metadata, a start and a stop
    parameter snapshot that hold another node's parameters, and custom_data."""
    with InProcessRos() as ros:
        probe = ros.node("probe_planner")
        probe.declare_parameter("k_s_la", [312.0, 312.0, 312.0])
        probe.declare_parameter("mode", "dob_dltc")
        rec = _recorder(ros, tmp_path / "bag", stiffness=312.0, impedance=0.5,
                        compensator="dob_dltc", trial_type="kuka_circle", seed=11,
                        trial_metadata='{"operator": "test"}')
        js_pub = probe.create_publisher(JointState, "joint_states", LOOP_QOS)
        f_pub = probe.create_publisher(WrenchStamped, "lower_arm_support/force", LOOP_QOS)
        ros.wait_for(lambda: js_pub.get_subscription_count() > 0
                     and f_pub.get_subscription_count() > 0, 10.0, "recorder subscriptions")
        n = 300
        for k in range(n):
            js = JointState(name=["q1", "q2", "q3", "q4"], position=[float(k), 0.0, 0.0, 0.0])
            f = WrenchStamped()
            f.wrench.force.x = float(k)
            js_pub.publish(js)
            f_pub.publish(f)
            ros.spin_some(1, timeout_sec=0.0)
        ros.wait_for(lambda: rec.counts()["joint_states"] == n
                     and rec.counts()["lower_arm_support/force"] == n, 10.0,
                     f"{n} messages on each topic at the recorder (has {rec.counts()})")
        ros.wait_for(lambda: rec._snapshots_written >= 1, 10.0, "the start snapshot")
        path = rec.finish(ros.executor)
    msgs, counts, custom = _read(path)
    assert counts["/exo4/joint_states"] == n and counts["/exo4/lower_arm_support/force"] == n
    assert [m.position[0] for m in msgs["/exo4/joint_states"]] == [float(k) for k in range(n)]
    assert msgs["/exo4/lower_arm_support/force"][-1].wrench.force.x == n - 1
    # Every requested topic is in the bag, published or not, with its real type.
    with Reader(path) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
    assert types["/exo4/hw/joint_raw"] == "sensor_msgs/msg/JointState"
    assert types["/exo4/joint_reference"] == "trajectory_msgs/msg/JointTrajectory"
    assert types["/diagnostics"] == "diagnostic_msgs/msg/DiagnosticArray"
    assert counts["/exo4/hw/joint_raw"] == 0
    meta = json.loads(msgs["/exo4/trial/metadata"][0].data)
    assert meta["stiffness"] == 312.0 and meta["impedance"] == 0.5 and meta["seed"] == 11
    assert meta["compensator"] == "dob_dltc" and meta["trial_type"] == "kuka_circle"
    assert meta["operator"] == "test" and "exo4_drivers" in meta["software_version"]
    assert meta["recorder"]["namespace"] == "/exo4"
    snaps = [json.loads(m.data) for m in msgs["/exo4/trial/parameters"]]
    assert [s["when"] for s in snaps] == ["start", "stop"]
    for snap in snaps:
        assert snap["nodes"]["/exo4/probe_planner"]["k_s_la"] == [312.0, 312.0, 312.0]
        assert snap["nodes"]["/exo4/probe_planner"]["mode"] == "dob_dltc"
        assert snap["nodes"]["/exo4/trial_recorder"]["stiffness"] == 312.0
        assert snap["unreachable"] == []
    assert json.loads(custom[bagio.CUSTOM_TRIAL]) == meta
    merged = json.loads(custom[bagio.CUSTOM_PARAMETERS])
    assert merged["nodes"]["/exo4/probe_planner"]["mode"] == "dob_dltc"
    assert [s["when"] for s in merged["snapshots"]] == ["start", "stop"]


def test_refuses_an_existing_output_or_picks_a_numbered_one(tmp_path):
    """An existing output is a ConfigError (nothing is touched); `numbered` uses out_1."""
    out = tmp_path / "bag"
    out.mkdir()
    (out / "keep.txt").write_text("precious")
    with InProcessRos() as ros:
        with pytest.raises(ConfigError, match="refusing to overwrite"):
            _recorder(ros, out)
        rec = _recorder(ros, out, numbered=True)
        assert rec.bag_path == tmp_path / "bag_1"
        rec.finish(ros.executor)
    assert (out / "keep.txt").read_text() == "precious"
    assert (tmp_path / "bag_1" / "metadata.yaml").exists()


def test_metadata_parameters_must_agree_with_the_json():
    """A parameter and trial_metadata giving one key two values is refused; JSON errors too."""
    values = {"stiffness": 312.0, "trial_metadata": '{"stiffness": 620.0}'}
    with pytest.raises(ConfigError, match="give it once"):
        trial_metadata(values)
    with pytest.raises(ConfigError, match="JSON"):
        trial_metadata({"trial_metadata": "{not json"})
    with pytest.raises(ConfigError, match="JSON object"):
        trial_metadata({"trial_metadata": "[1, 2]"})
    meta = trial_metadata({"stiffness": 0.0, "seed": 5, "software_version": "abc",
                           "trial_metadata": '{"stiffness": 620.0}'})
    assert meta == {"stiffness": 620.0, "seed": 5, "software_version": "abc"}


def test_a_topic_of_unknown_type_is_recorded_once_it_appears(
        ros: InProcessRos, probe: Node, tmp_path):
    """A topic outside the contract is subscribed when the graph shows its type."""
    rec = _recorder(ros, tmp_path / "bag", topics=["extra/value", "joint_states"],
                    discovery_period=0.05)
    pub = probe.create_publisher(Float64, "extra/value", LOOP_QOS)
    ros.wait_for(lambda: "extra/value" in rec.counts(), 10.0,
                 "the recorder to discover extra/value")
    ros.wait_for(lambda: pub.get_subscription_count() > 0, 10.0, "its subscription")
    for k in range(20):
        pub.publish(Float64(data=float(k)))
    ros.wait_for(lambda: rec.counts()["extra/value"] == 20, 10.0, "20 Float64 samples")
    path = rec.finish(ros.executor)
    msgs, counts, _ = _read(path)
    assert counts["/exo4/extra/value"] == 20
    np.testing.assert_allclose([m.data for m in msgs["/exo4/extra/value"]], np.arange(20.0))


def test_a_node_that_starts_late_gets_a_join_snapshot(tmp_path):
    """A node appearing after the start snapshot is snapshotted when it shows up."""
    with InProcessRos() as ros:
        rec = _recorder(ros, tmp_path / "bag", discovery_period=0.05)
        ros.wait_for(lambda: rec._snapshots_written >= 1, 10.0, "the start snapshot")
        late = ros.node("late_node")
        late.declare_parameter("gain", 2.5)
        ros.wait_for(lambda: "/exo4/late_node" in rec._snapshotted, 10.0,
                     "a join snapshot of late_node")
        path = rec.finish(ros.executor, hurry=lambda: True)   # no stop snapshot
    msgs, _, _ = _read(path)
    snaps = [json.loads(m.data) for m in msgs["/exo4/trial/parameters"]]
    assert snaps[0]["when"] == "start" and "/exo4/late_node" not in snaps[0]["nodes"]
    join = next(s for s in snaps if "/exo4/late_node" in s["nodes"])
    assert join["when"] == "join" and join["nodes"]["/exo4/late_node"]["gain"] == 2.5


def test_destroying_the_node_without_finish_still_closes_the_bag(tmp_path):
    """destroy_node (e.g. after an exception) commits and writes metadata.yaml."""
    with InProcessRos() as ros:
        rec = _recorder(ros, tmp_path / "bag", snapshot_delay=100.0)
        path = rec.bag_path
    assert (path / "metadata.yaml").exists()
    _, counts, custom = _read(path)
    assert counts["/exo4/trial/metadata"] == 1 and bagio.CUSTOM_TRIAL in custom
