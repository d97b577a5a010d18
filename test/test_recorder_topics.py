"""Topic-level tests of the trial_recorder process: what crosses DDS ends up in the bag.

The recorder runs as its console script on a private ROS domain; this test publishes a
known number of samples on five loop topics at ~1 kHz with the loop's own QoS, waits
until the recorder's diagnostics report them, stops it (SIGTERM, or SIGKILL plus
`--reindex`) and reads the bag back with rosbags, and once with the MCAP project's own
reader (`mcap` + `mcap-ros2-support`), which shares no code with rosbags.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from exo4_description.ros.qos import DIAGNOSTICS_QOS, WRITER_QOS
from exo4_description.ros.testing import InProcessRos, MessageLog, NodeProcess, ros_domain
from geometry_msgs.msg import PointStamped, WrenchStamped
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

pytestmark = [pytest.mark.ros, pytest.mark.slow]

TS = get_typestore(Stores.ROS2_JAZZY)
N = 1000          # samples per topic (1 s at 1 kHz)
TOPICS = ("joint_states", "lower_arm_support/force", "human_position_estimate",
          "current_command", "joint_reference")


def _script() -> str:
    found = Path(sys.executable).with_name("trial_recorder")
    return str(found) if found.exists() else (shutil.which("trial_recorder") or "")


def _recorder_values(log: MessageLog[DiagnosticArray]) -> dict[str, str]:
    """The key/values of the recorder's newest health status on /diagnostics."""
    for msg in reversed(log.messages):
        for status in msg.status:
            if status.name == "trial_recorder: health":
                return {kv.key: kv.value for kv in status.values}
    return {}


def _counts_are(log: MessageLog[DiagnosticArray], prefix: str, n: int) -> bool:
    values = _recorder_values(log)
    return all(values.get(f"{prefix} {t}") == str(n) for t in TOPICS)


class _Publisher:
    """Publishes sample k = 0..N-1 on the five topics from a 1 ms timer (k in the data)."""

    def __init__(self, ros: InProcessRos) -> None:
        # WRITER_QOS as the graph's 1 kHz publishers: a deep writer history, so that a
        # recorder slowed down by a loaded machine is resent what it missed.
        node = ros.node("probe_planner")
        node.declare_parameter("k_s_la", [312.0, 312.0, 312.0])
        self.node = node
        self.pubs = {
            "joint_states": node.create_publisher(JointState, "joint_states", WRITER_QOS),
            "lower_arm_support/force": node.create_publisher(
                WrenchStamped, "lower_arm_support/force", WRITER_QOS),
            "human_position_estimate": node.create_publisher(
                PointStamped, "human_position_estimate", WRITER_QOS),
            "current_command": node.create_publisher(JointState, "current_command", WRITER_QOS),
            "joint_reference": node.create_publisher(JointTrajectory, "joint_reference",
                                                     WRITER_QOS),
        }
        self.k = 0
        self.timer = None

    def matched(self) -> bool:
        return all(p.get_subscription_count() > 0 for p in self.pubs.values())

    def start(self) -> None:
        self.timer = self.node.create_timer(0.001, self._tick)

    def _tick(self) -> None:
        if self.k >= N:
            return
        k, t = self.k, self.node.get_clock().now().to_msg()
        js = JointState(name=["q1", "q2", "q3", "q4"], position=[float(k), 0.0, 0.0, 0.0])
        js.header.stamp = t
        f = WrenchStamped()
        f.header.stamp, f.wrench.force.x = t, float(k)
        x = PointStamped()
        x.header.stamp, x.point.z = t, float(k)
        i_r = JointState(name=["q1", "q2", "q3", "q4"], effort=[float(k), 0.0, 0.0, 0.0])
        i_r.header.stamp = t
        ref = JointTrajectory(joint_names=["q1", "q2", "q3", "q4"], points=[
            JointTrajectoryPoint(positions=[float(k), 0.0, 0.0, 0.0])])
        ref.header.stamp = t
        for topic, msg in zip(TOPICS, (js, f, x, i_r, ref), strict=True):
            self.pubs[topic].publish(msg)
        self.k += 1


def _read(bag: Path) -> tuple[dict[str, int], dict[str, list[Any]], dict[str, str]]:
    msgs: dict[str, list[Any]] = {}
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        for conn, _t, raw in reader.messages():
            if conn.topic != "/diagnostics":
                msgs.setdefault(conn.topic, []).append(TS.deserialize_cdr(raw, conn.msgtype))
        custom = dict(reader.storage.metadata.custom or {})
    return counts, msgs, custom


def _wait_alive(ros: InProcessRos, rec: NodeProcess, predicate: Any, what: str,
                diag: MessageLog[DiagnosticArray], timeout: float = 180.0) -> None:
    """Wait for `predicate` while the recorder runs; fail with its output and diagnostics."""
    try:
        ros.wait_for(lambda: predicate() or not rec.running, timeout, what)
    except AssertionError as exc:
        raise AssertionError(f"{exc}\nlast diagnostics: {_recorder_values(diag)}\n"
                             f"recorder output:\n{rec.output()}") from None
    assert rec.running, f"the recorder exited waiting for {what}:\n{rec.output()}"


def _record(tmp_path: Path, *, stop: signal.Signals) -> tuple[Path, NodeProcess]:
    """Run the recorder, publish N samples per topic, end it with `stop`."""
    bag = tmp_path / "trial"
    params = {"output": str(bag), "snapshot_delay": 0.5, "flush_period": 0.1,
              "stiffness": 312.0, "impedance": 0.5, "compensator": "dob_dltc",
              "trial_type": "kuka_circle", "seed": 42,
              "trial_metadata": json.dumps({"reference_circle": {"radius": 0.1}})}
    with ros_domain() as dom, InProcessRos(domain_id=dom) as ros:
        pub = _Publisher(ros)
        diag = MessageLog(pub.node, DiagnosticArray, "/diagnostics", qos=DIAGNOSTICS_QOS)
        with NodeProcess("trial_recorder", domain_id=dom, params=params,
                         log_dir=tmp_path) as rec:
            # Both sides of each match: a sample sent before the recorder's reader knows
            # the writer is dropped by DDS (and the writer keeps only LOOP_DEPTH to resend).
            _wait_alive(ros, rec, lambda: pub.matched() and all(
                _recorder_values(diag).get(f"publishers {t}") == "1" for t in TOPICS),
                "the five topics matched at both ends", diag)
            pub.start()
            ros.wait_for(lambda: pub.k >= N, 180.0, f"{N} samples published per topic")
            # Received, then committed, then the start snapshot (it includes probe_planner).
            _wait_alive(ros, rec, lambda: _counts_are(diag, "count", N),
                        f"recorder diagnostics 'count <topic>' = {N}", diag)
            _wait_alive(ros, rec, lambda: _counts_are(diag, "on disk", N),
                        f"recorder diagnostics 'on disk <topic>' = {N}", diag)
            _wait_alive(ros, rec, lambda: "/exo4/probe_planner" in _recorder_values(diag).get(
                "nodes in snapshots", ""), "a parameter snapshot of probe_planner", diag)
            rec.send_signal(stop)
            # Spin while it stops: its stop snapshot queries probe_planner's services.
            ros.wait_for(lambda: not rec.running, 180.0, f"the recorder to exit on {stop.name}")
    return bag, rec


def _check_contents(bag: Path, counts: dict[str, int], msgs: dict[str, list[Any]],
                    custom: dict[str, str], *, stopped: bool) -> None:
    for topic in TOPICS:
        assert counts[f"/exo4/{topic}"] == N, f"{topic}: {counts[f'/exo4/{topic}']} != {N}"
    assert [m.position[0] for m in msgs["/exo4/joint_states"]] == [float(k) for k in range(N)]
    assert msgs["/exo4/human_position_estimate"][-1].point.z == N - 1
    assert msgs["/exo4/current_command"][N // 2].effort[0] == N // 2
    # Every loop topic is in the bag with its type, even the silent ones.
    for topic in ("hw/joint_raw", "hw/support_raw", "hw/drive_command",
                  "upper_arm_support/force", "trial/human_position"):
        assert f"/exo4/{topic}" in counts, f"{topic} missing from the bag"
    meta = json.loads(msgs["/exo4/trial/metadata"][0].data)
    assert (meta["stiffness"], meta["impedance"], meta["seed"]) == (312.0, 0.5, 42)
    assert meta["compensator"] == "dob_dltc" and meta["trial_type"] == "kuka_circle"
    assert meta["reference_circle"] == {"radius": 0.1} and meta["software_version"]
    snaps = [json.loads(m.data) for m in msgs["/exo4/trial/parameters"]]
    # start, then a "join" snapshot if probe_planner was discovered late, then stop.
    assert snaps[0]["when"] == "start"
    assert [s["when"] == "stop" for s in snaps].count(True) == (1 if stopped else 0)
    assert (snaps[-1]["when"] == "stop") == stopped
    with_probe = [s for s in snaps if "/exo4/probe_planner" in s["nodes"]]
    assert with_probe, f"no snapshot holds probe_planner: {snaps}"
    for snap in with_probe:
        assert snap["nodes"]["/exo4/probe_planner"]["k_s_la"] == [312.0, 312.0, 312.0]
    assert json.loads(custom["exo4.trial"]) == meta
    merged = json.loads(custom["exo4.parameters"])
    assert merged["nodes"]["/exo4/probe_planner"]["k_s_la"] == [312.0, 312.0, 312.0]
    assert [s["when"] for s in merged["snapshots"]] == [s["when"] for s in snaps]


def test_sigterm_closes_the_bag_with_every_message_metadata_and_snapshots(tmp_path):
    """SIGTERM: exit 0, metadata.yaml written, N samples per topic in order, the trial
    metadata, a start and a stop parameter snapshot, custom_data."""
    bag, rec = _record(tmp_path, stop=signal.SIGTERM)
    assert rec.returncode == 0, rec.output()
    assert "closed" in rec.output()
    assert (bag / "metadata.yaml").exists()
    counts, msgs, custom = _read(bag)
    _check_contents(bag, counts, msgs, custom, stopped=True)


def test_sigkill_keeps_what_was_committed_and_reindex_recovers_it(tmp_path):
    """SIGKILL after the diagnostics showed every sample on disk: no metadata.yaml, and
    `trial_recorder --reindex` makes a bag that holds all N samples per topic."""
    bag, rec = _record(tmp_path, stop=signal.SIGKILL)
    assert rec.returncode == -signal.SIGKILL
    assert not (bag / "metadata.yaml").exists()
    done = subprocess.run([_script(), "--reindex", str(bag)], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    counts, msgs, custom = _read(bag)
    # Killed: there is no stop snapshot.
    _check_contents(bag, counts, msgs, custom, stopped=False)
    again = subprocess.run([_script(), "--reindex", str(bag)], capture_output=True,
                           text=True, timeout=60)
    assert again.returncode == 1 and "closed properly" in again.stderr


def test_refuses_to_overwrite_an_existing_output(tmp_path):
    """An existing output path: exit status 1, a clear message, the directory untouched."""
    out = tmp_path / "taken"
    out.mkdir()
    (out / "keep.txt").write_text("precious")
    with ros_domain() as dom:
        with NodeProcess("trial_recorder", domain_id=dom, params={"output": str(out)},
                         log_dir=tmp_path) as rec:
            code = rec.wait(timeout=60.0)
        assert code == 1, rec.output()
        assert "refusing to overwrite" in rec.output()
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    helped = subprocess.run([_script(), "--help"], capture_output=True, text=True, timeout=60)
    assert helped.returncode == 0 and "--reindex" in helped.stdout


def test_an_independent_mcap_reader_decodes_what_was_published(tmp_path):
    """The default bag is MCAP with rosbag2 Jazzy's ros2 profile, and the MCAP project's
    own Python reader (no rosbags) decodes every JointState, WrenchStamped and
    JointTrajectory the publisher sent, in order, from the definitions embedded in the
    file; each channel carries its offered QoS and RIHS01 type hash."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    bag, rec = _record(tmp_path, stop=signal.SIGTERM)
    assert rec.returncode == 0, rec.output()
    files = sorted(p.name for p in bag.iterdir())
    assert files == ["metadata.yaml", "trial.mcap"], files
    got: dict[str, list[Any]] = {}
    with (bag / "trial.mcap").open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert channel.message_encoding == "cdr" and schema.encoding == "ros2msg"
            assert schema.data, f"{channel.topic}: no message definition embedded"
            assert channel.metadata["offered_qos_profiles"], channel.topic
            assert channel.metadata["topic_type_hash"].startswith("RIHS01_"), channel.topic
        names = {"/exo4/joint_states", "/exo4/lower_arm_support/force",
                 "/exo4/joint_reference"}
        for _schema, channel, _message, decoded in reader.iter_decoded_messages(
                topics=sorted(names)):
            got.setdefault(channel.topic, []).append(decoded)
    sent = [float(k) for k in range(N)]
    assert [m.position[0] for m in got["/exo4/joint_states"]] == sent
    assert [m.wrench.force.x for m in got["/exo4/lower_arm_support/force"]] == sent
    assert [m.points[0].positions[0] for m in got["/exo4/joint_reference"]] == sent
    assert list(got["/exo4/joint_reference"][0].joint_names) == ["q1", "q2", "q3", "q4"]
