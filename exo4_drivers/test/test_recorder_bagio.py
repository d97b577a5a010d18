"""Unit tests of the trial recorder's bag layer (exo4_drivers.bagio): no ROS needed."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from bag_messages import JS, PS, TS, joint_state, point
from rosbags.rosbag2 import Reader

from exo4_drivers import bagio


def _read(bag: Path) -> tuple[dict[str, list], dict[str, str]]:
    """All messages per topic (deserialized) and the custom_data of a bag, via rosbags."""
    out: dict[str, list] = {}
    with Reader(bag) as reader:
        for conn, _t, raw in reader.messages():
            out.setdefault(conn.topic, []).append(TS.deserialize_cdr(raw, conn.msgtype))
        # rosbags 0.11 keeps custom_data on the directory reader's metadata.
        custom = reader.storage.metadata.custom
    return out, dict(custom or {})


@pytest.mark.parametrize("storage", bagio.STORAGE_IDS)
def test_round_trip_counts_types_contents_and_custom_data(tmp_path, storage):
    """Messages, types, QoS, metadata and the parameter snapshot read back with rosbags."""
    path = tmp_path / "trial"
    with bagio.TrialBagWriter(path, storage=storage) as bag:
        hj = bag.add_topic("/exo4/joint_states", JS, offered_qos=(bagio.qos(depth=1000),))
        hp = bag.add_topic("/exo4/human_position_estimate", PS)
        hm = bag.add_topic("/exo4/trial/metadata", bagio.STRING_TYPE)
        hpar = bag.add_topic("/exo4/trial/parameters", bagio.STRING_TYPE)
        bag.write_json(hm, 1, {"stiffness": 312.0, "seed": 7})
        for k in range(300):
            bag.write(hj, 1_000 + k, joint_state(k))
        for k in range(120):
            bag.write(hp, 2_000 + k, point(k))
        bag.write_json(hpar, 5_000, {"when": "start", "nodes": {"/exo4/planner": {"a": 1}}})
        bag.write_json(hpar, 6_000, {"when": "stop", "nodes": {"/exo4/planner": {"a": 2}}})
        assert bag.counts() == {"/exo4/joint_states": 300, "/exo4/human_position_estimate": 120,
                                "/exo4/trial/metadata": 1, "/exo4/trial/parameters": 2}
    assert (path / "metadata.yaml").exists()
    msgs, custom = _read(path)
    assert len(msgs["/exo4/joint_states"]) == 300
    assert len(msgs["/exo4/human_position_estimate"]) == 120
    np.testing.assert_allclose(msgs["/exo4/joint_states"][42].position, np.arange(4.0) + 42)
    assert msgs["/exo4/human_position_estimate"][7].point.z == -7.0
    assert json.loads(msgs["/exo4/trial/metadata"][0].data) == {"stiffness": 312.0, "seed": 7}
    assert json.loads(msgs["/exo4/trial/parameters"][-1].data)["when"] == "stop"
    with Reader(path) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types["/exo4/joint_states"] == JS
        assert types["/exo4/trial/metadata"] == bagio.STRING_TYPE
        qos = next(c for c in reader.connections if c.topic == "/exo4/joint_states"
                   ).ext.offered_qos_profiles
        assert qos[0].depth == 1000
    assert json.loads(custom[bagio.CUSTOM_TRIAL])["stiffness"] == 312.0
    merged = json.loads(custom[bagio.CUSTOM_PARAMETERS])
    assert [s["when"] for s in merged["snapshots"]] == ["start", "stop"]
    assert merged["nodes"] == {"/exo4/planner": {"a": 2}}   # the newest value wins
    meta = (path / "metadata.yaml").read_text()
    assert "version: 9" in meta and f"storage_identifier: {storage}" in meta
    # A closed bag is one self-contained file (no WAL left behind) and metadata.yaml.
    suffix = {"mcap": "mcap", "sqlite3": "db3"}[storage]
    assert sorted(p.name for p in path.iterdir()) == ["metadata.yaml", f"trial.{suffix}"]


def test_never_overwrites_an_existing_path(tmp_path):
    """An existing directory (even empty) is refused; numbered names are fresh."""
    path = tmp_path / "trial"
    path.mkdir()
    with pytest.raises(bagio.BagError, match="refusing to overwrite"):
        bagio.TrialBagWriter(path)
    with pytest.raises(bagio.BagError, match="refusing to overwrite"):
        bagio.fresh_bag_path(path)
    first = bagio.fresh_bag_path(path, numbered=True)
    assert first == tmp_path / "trial_1"
    first.mkdir()
    assert bagio.fresh_bag_path(path, numbered=True) == tmp_path / "trial_2"
    assert bagio.fresh_bag_path(tmp_path / "new") == tmp_path / "new"
    assert list(path.iterdir()) == []


def test_commits_every_max_messages_and_every_period(tmp_path):
    """The flush policy: a commit after max_messages writes, and after `period` s."""
    policy = bagio.FlushPolicy(period=0.5, max_messages=100)
    with bagio.TrialBagWriter(tmp_path / "b", flush=policy) as bag:
        h = bag.add_topic("/exo4/joint_states", JS)
        data = joint_state(1)
        for k in range(99):
            bag.write(h, k, data)
        assert bag.committed_counts()["/exo4/joint_states"] == 0 and bag.pending == 99
        bag.write(h, 99, data)
        assert bag.committed_counts()["/exo4/joint_states"] == 100 and bag.pending == 0
        bag.write(h, 100, data)
        assert not bag.flush_if_due(10.0)      # starts the clock
        assert not bag.flush_if_due(10.4)
        assert bag.pending == 1
        assert bag.flush_if_due(10.5)
        assert bag.pending == 0 and bag.committed_counts()["/exo4/joint_states"] == 101


def test_rejects_bad_topics_and_policies(tmp_path):
    """Relative names, duplicates, unknown types, bad handles and bad policies are BagErrors."""
    with pytest.raises(bagio.BagError, match="period"):
        bagio.FlushPolicy(period=0.0)
    with pytest.raises(bagio.BagError, match="max_messages"):
        bagio.FlushPolicy(max_messages=0)
    with bagio.TrialBagWriter(tmp_path / "b") as bag:
        with pytest.raises(bagio.BagError, match="absolute"):
            bag.add_topic("joint_states", JS)
        bag.add_topic("/exo4/joint_states", JS)
        with pytest.raises(bagio.BagError, match="registered already"):
            bag.add_topic("/exo4/joint_states", JS)
        with pytest.raises(bagio.BagError, match="type store"):
            bag.add_topic("/exo4/x", "exo4_msgs/msg/Nope")
        with pytest.raises(bagio.BagError, match="handle"):
            bag.write(5, 0, b"")
        with pytest.raises(bagio.BagError, match="not a std_msgs"):
            bag.write_text(0, 0, "x")
    with pytest.raises(bagio.BagError, match="not open"):
        bag.write(0, 0, b"")


_KILLED_WRITER = textwrap.dedent("""
    import threading
    from bag_messages import joint_state
    from exo4_drivers import bagio
    bag = bagio.TrialBagWriter({bag!r}, flush=bagio.FlushPolicy(period=60.0,
                               max_messages=10**9), storage={storage!r})
    bag.open()
    hm = bag.add_topic("/exo4/trial/metadata", bagio.STRING_TYPE)
    h = bag.add_topic("/exo4/joint_states", "sensor_msgs/msg/JointState")
    bag.write_json(hm, 0, {{"trial_type": "kuka_circle", "seed": 3}})
    # sqlite3: large enough to spill pages into the -wal file; mcap: below a chunk (1 MiB).
    pad = b"x" * 4000 if {storage!r} == "sqlite3" else b""
    for k in range({committed}):
        bag.write(h, 1000 + k, joint_state(k))
    bag.flush()
    # Not flushed before the kill.
    for k in range({lost}):
        bag.write(h, 10**9 + k, joint_state(k) + pad)
    print("ready", flush=True)
    threading.Event().wait(60)  # the test kills this process here
""")


@pytest.mark.parametrize("storage", bagio.STORAGE_IDS)
def test_sigkill_keeps_every_committed_message_and_reindex_recovers_it(tmp_path, storage):
    """Kill -9 after a flush plus 2000 unflushed writes: the reindexed bag holds exactly
    the flushed messages and the trial metadata; a second reindex is refused."""
    bag_path = tmp_path / "killed"
    suffix = {"mcap": "mcap", "sqlite3": "db3"}[storage]
    script = _KILLED_WRITER.format(bag=str(bag_path), committed=1500, lost=2000,
                                   storage=storage)
    # `python -c` puts its working directory first on sys.path: bag_messages is beside us.
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                            text=True, cwd=Path(__file__).parent)
    try:
        line = proc.stdout.readline() if proc.stdout else ""
        assert line.strip() == "ready", f"writer child did not get ready (said {line!r})"
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(timeout=30) == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
    assert not (bag_path / "metadata.yaml").exists()
    if storage == "sqlite3":
        # The committed messages sit in the write-ahead log, which only a replay shows.
        assert (bag_path / "killed.db3-wal").stat().st_size > 0
    with pytest.raises(FileNotFoundError):
        Reader(bag_path)
    meta = bagio.reindex_bag(bag_path)
    assert meta == bag_path / "metadata.yaml"
    msgs, custom = _read(bag_path)
    js = msgs["/exo4/joint_states"]
    assert len(js) == 1500
    np.testing.assert_allclose(js[-1].position, np.arange(4.0) + 1499)
    assert json.loads(msgs["/exo4/trial/metadata"][0].data)["trial_type"] == "kuka_circle"
    with Reader(bag_path) as reader:
        assert reader.message_count == 1501
    assert json.loads(custom[bagio.CUSTOM_TRIAL])["seed"] == 3
    assert sorted(p.name for p in bag_path.iterdir()) == [f"killed.{suffix}", "metadata.yaml"]
    with pytest.raises(bagio.BagError, match="closed properly"):
        bagio.reindex_bag(bag_path)


def test_merge_parameter_snapshots_keeps_each_nodes_newest_parameters():
    """Nodes from several snapshots are merged, newest first; junk entries are skipped."""
    merged = bagio.merge_parameter_snapshots([
        {"when": "start", "stamp_ns": 1, "nodes": {"/a": {"x": 1}}, "unreachable": ["/c"]},
        None,
        {"when": "join", "stamp_ns": 2, "nodes": {"/b": {"y": 2}}, "unreachable": []},
        {"when": "stop", "stamp_ns": 3, "nodes": {"/a": {"x": 5}}, "unreachable": []},
    ])
    assert merged["nodes"] == {"/a": {"x": 5}, "/b": {"y": 2}}
    assert [s["when"] for s in merged["snapshots"]] == ["start", "join", "stop"]
    assert merged["snapshots"][0]["unreachable"] == ["/c"]


def test_reindex_rejects_what_is_no_bag(tmp_path):
    """A missing path, a directory without a bag file and a file that is no MCAP are
    BagErrors with the reason."""
    with pytest.raises(bagio.BagError, match="bag directory"):
        bagio.reindex_bag(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(bagio.BagError, match="exactly one .mcap or .db3"):
        bagio.reindex_bag(tmp_path / "empty")
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "junk.mcap").write_bytes(b"not an mcap file")
    with pytest.raises(bagio.BagError, match="not an MCAP file"):
        bagio.reindex_bag(tmp_path / "junk")
