"""Tests of exo4-analyze (exo4_sim.analysis) on small synthetic bags written with rosbags."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Writer
from rosbags.typesys import Stores, get_typestore

from exo4_sim import analysis, metrics

TS = get_typestore(Stores.ROS2_JAZZY)
FS = 500.0                  # Hz; small bags keep the tests fast
DURATION = 2 * math.pi      # s, one lap of the 1 rad/s circle
CENTER = np.array([0.35, -0.25, -0.10])
RADIUS = 0.10
T0_NS = 1_700_000_000 * 10 ** 9   # ns, a wall-clock epoch for the stamps


def _t() -> np.ndarray:
    return np.arange(int(DURATION * FS)) / FS


def _f_mag(t: np.ndarray, *, scale: float, jitter: float) -> np.ndarray:
    return scale * (4.0 + 1.5 * np.sin(t)) + jitter * np.sin(2 * np.pi * 40.0 * t)


def _header(ns: int, frame: str):
    sec, nanosec = divmod(int(ns), 10 ** 9)
    stamp = TS.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
    return TS.types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)


def write_bag(path: Path, *, scale: float = 1.0, jitter: float = 0.2, saturated: int = 0,
              radial_offset: float = 0.0, metadata: dict | None = None,
              namespace: str = "/exo4", stamps: bool = True, topics: tuple[str, ...] = (
                  "force", "current", "x_hat", "x_true", "meta"),
              extra_namespace: str | None = None,
              written: tuple[str, ...] | None = None) -> Path:
    """A trial bag: |f| = scale (4 + 1.5 sin t) + jitter sin(2 pi 40 t) N (a rotating
    direction), i_r with `saturated` samples at 10 V on one joint, x_hat on a circle of
    radius RADIUS + radial_offset and the true x_h exactly on the RADIUS circle.
    `topics`: the topics in the bag; `written`: those with messages (default all)."""
    written = topics if written is None else written
    t = _t()
    ts_ns = T0_NS + np.round(t * 1e9).astype(np.int64)
    mag = _f_mag(t, scale=scale, jitter=jitter)
    direction = np.stack([np.cos(0.7 * t), np.sin(0.7 * t), np.full_like(t, 0.5)], 1)
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    f = mag[:, None] * direction
    rng = np.random.default_rng(5)
    i_r = rng.uniform(-6, 6, size=(t.size, 4))
    i_r[:saturated, 2] = 10.0
    phi = t
    ring = np.stack([np.cos(phi), np.zeros_like(phi), np.sin(phi)], 1)
    x_true = CENTER + RADIUS * ring
    x_hat = CENTER + (RADIUS + radial_offset) * ring
    meta = {"stiffness": 1245.0, "impedance": 0.5, "trial_type": "kuka_circle"}
    meta.update(metadata or {})
    WS, W, V3 = (TS.types[k] for k in ("geometry_msgs/msg/WrenchStamped",
                                       "geometry_msgs/msg/Wrench", "geometry_msgs/msg/Vector3"))
    JS = TS.types["sensor_msgs/msg/JointState"]
    PS, P = TS.types["geometry_msgs/msg/PointStamped"], TS.types["geometry_msgs/msg/Point"]
    with Writer(path, version=9) as w:
        for ns in [namespace] + ([extra_namespace] if extra_namespace else []):
            every = {
                "force": (f"{ns}/lower_arm_support/force", "geometry_msgs/msg/WrenchStamped"),
                "current": (f"{ns}/current_command", "sensor_msgs/msg/JointState"),
                "x_hat": (f"{ns}/human_position_estimate", "geometry_msgs/msg/PointStamped"),
                "x_true": (f"{ns}/trial/human_position", "geometry_msgs/msg/PointStamped"),
                "meta": (f"{ns}/trial/metadata", "std_msgs/msg/String"),
            }
            conns = {k: w.add_connection(*every[k], typestore=TS) for k in topics}
            if "meta" in written:
                w.write(conns["meta"], int(ts_ns[0]) - 1, TS.serialize_cdr(
                    TS.types["std_msgs/msg/String"](data=json.dumps(meta)),
                    "std_msgs/msg/String"))
            for k in range(t.size):
                sec = int(ts_ns[k]) if stamps else 0
                if "force" in written:
                    msg = WS(header=_header(sec, "lower_arm_support"),
                             wrench=W(force=V3(x=f[k, 0], y=f[k, 1], z=f[k, 2]),
                                      torque=V3(x=0.0, y=0.0, z=0.0)))
                    w.write(conns["force"], int(ts_ns[k]),
                            TS.serialize_cdr(msg, "geometry_msgs/msg/WrenchStamped"))
                if "current" in written:
                    msg = JS(header=_header(sec, ""), name=["q1", "q2", "q3", "q4"],
                             position=np.zeros(0), velocity=np.zeros(0), effort=i_r[k])
                    w.write(conns["current"], int(ts_ns[k]),
                            TS.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
                for key, x in (("x_hat", x_hat), ("x_true", x_true)):
                    if key in written:
                        msg = PS(header=_header(sec, "base"),
                                 point=P(x=x[k, 0], y=x[k, 1], z=x[k, 2]))
                        w.write(conns[key], int(ts_ns[k]),
                                TS.serialize_cdr(msg, "geometry_msgs/msg/PointStamped"))
    return path


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> dict[str, Path]:
    """A reference bag and one with twice the force and twice the jitter."""
    root = tmp_path_factory.mktemp("bags")
    return {
        "ref": write_bag(root / "ref", scale=1.0, jitter=0.2,
                         metadata={"reference_circle": {"center": CENTER.tolist(),
                                                        "radius": RADIUS, "plane": "xz"}}),
        "double": write_bag(root / "double", scale=2.0, jitter=0.4, saturated=100,
                            radial_offset=0.002, metadata={"stiffness": 312.0}),
    }


def test_read_trial_gets_every_topic_with_header_times(bags):
    """Force (N, 3), current (N, 4), both positions and the metadata; t from 0 s."""
    trial = analysis.read_trial(bags["ref"])
    n = int(DURATION * FS)
    assert trial.force.values.shape == (n, 3) and trial.current.values.shape == (n, 4)
    assert trial.x_hat is not None and trial.x_true is not None
    assert trial.time_source == "header" and trial.namespace == "/exo4"
    assert trial.force.t[0] == 0.0
    assert trial.force.t[-1] == pytest.approx((n - 1) / FS, abs=1e-6)
    assert trial.metadata["stiffness"] == 1245.0


def test_trial_metrics_match_the_synthetic_signals(bags):
    """|f| RMS, saturation share and circle errors equal what the bag was built with."""
    res = analysis.analyze_trial(analysis.read_trial(bags["double"]))
    m = res.numbers
    t = _t()
    mag = _f_mag(t, scale=2.0, jitter=0.4)
    assert m["f_rms_n"] == pytest.approx(np.sqrt(np.mean(mag ** 2)), rel=1e-3)
    assert m["force_rate_hz"] == pytest.approx(FS, rel=1e-6)
    assert m["saturation_fraction"] == pytest.approx(100 / t.size, abs=1e-9)
    assert m["saturation_time_s"] == pytest.approx(100 / t.size * (t[-1] - t[0]), rel=1e-6)
    assert m["i_r_max_abs_v"][2] == 10.0
    # No circle in this bag's metadata: fitted to the true x_h (exact circle).
    assert m["circle"]["source"] == "fit to true x_h_la"
    assert m["circle"]["radius_m"] == pytest.approx(RADIUS, abs=1e-9)
    assert m["circle_error_rms_m"] == pytest.approx(0.002, abs=1e-6)
    assert m["estimate_error_rms_m"] == pytest.approx(0.002, abs=1e-6)
    assert m["f_jitter_rms_n"] == pytest.approx(0.4 / math.sqrt(2), rel=0.05)


def test_doubling_force_and_jitter_reads_plus_6_db(bags):
    """Against the reference: |f|_dB = 20 log10 2 exactly, jitter_dB within 0.1 dB."""
    ref = analysis.analyze_trial(analysis.read_trial(bags["ref"]))
    dbl = analysis.analyze_trial(analysis.read_trial(bags["double"]))
    d = analysis.compare(dbl, ref)
    assert d["f_db"] == pytest.approx(20 * math.log10(2), abs=1e-6)
    assert d["jitter_db"] == pytest.approx(20 * math.log10(2), abs=0.1)
    same = analysis.compare(ref, ref)
    assert same["f_db"] == 0.0 and same["jitter_db"] == 0.0
    assert ref.numbers["circle"]["source"] == "metadata"
    assert ref.numbers["circle_error_rms_m"] == pytest.approx(0.0, abs=1e-12)


def test_cli_writes_table_json_and_figures_into_a_new_folder(bags, tmp_path, capsys):
    """exo4-analyze BAGS --reference REF --out DIR: exit 0, the table, JSON and two PNGs."""
    out = tmp_path / "analysis"
    code = analysis.main([str(bags["ref"]), str(bags["double"]), "--reference",
                          str(bags["ref"]), "--out", str(out)])
    printed = capsys.readouterr().out
    assert code == 0
    assert "6.02" in printed and "* ref" in printed and "312" in printed
    result = json.loads((out / "table2.json").read_text())
    assert [r["label"] for r in result["trials"]] == ["ref", "double"]
    assert result["trials"][0]["is_reference"] and not result["trials"][1]["is_reference"]
    assert result["trials"][1]["metrics"]["f_db"] == pytest.approx(6.0206, abs=1e-3)
    assert result["reference"]["label"] == "ref"
    for png in ("fig15_xz.png", "fig16_force_current.png"):
        data = (out / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert (out / "table2.txt").read_text().startswith("trial")


def test_cli_never_overwrites_an_output_folder(bags, tmp_path, capsys):
    """An existing --out is refused (exit 1, nothing written); the default is numbered."""
    out = tmp_path / "taken"
    out.mkdir()
    assert analysis.main([str(bags["ref"]), "--out", str(out), "--no-plots"]) == 1
    assert "refusing to overwrite" in capsys.readouterr().err
    assert list(out.iterdir()) == []
    bag = write_bag(tmp_path / "solo")
    assert analysis.main([str(bag), "--no-plots"]) == 0
    assert analysis.main([str(bag), "--no-plots"]) == 0
    assert (tmp_path / "solo_analysis" / "table2.json").exists()
    assert (tmp_path / "solo_analysis_1" / "table2.json").exists()


def test_clear_errors_for_missing_bags_topics_and_killed_recordings(tmp_path, capsys):
    """A missing bag, a bag without current_command, an empty topic and a bag without
    metadata.yaml each give exit status 1 and a message that names the problem."""
    assert analysis.main([str(tmp_path / "nope"), "--no-plots"]) == 1
    assert "no such bag" in capsys.readouterr().err
    no_current = write_bag(tmp_path / "no_current", topics=("force", "meta"))
    assert analysis.main([str(no_current), "--no-plots"]) == 1
    err = capsys.readouterr().err
    assert "no topic 'current_command'" in err and "/exo4/lower_arm_support/force" in err
    killed = tmp_path / "killed"
    killed.mkdir()
    (killed / "killed.db3").write_bytes(b"")
    assert analysis.main([str(killed), "--no-plots"]) == 1
    assert "trial_recorder --reindex" in capsys.readouterr().err
    with pytest.raises(analysis.AnalysisError, match="has no messages"):
        analysis.read_trial(write_bag(tmp_path / "silent", written=("meta",)))


def test_unset_header_stamps_fall_back_to_bag_times(tmp_path):
    """With zero header stamps the receive times are used, and the numbers are the same."""
    res = analysis.analyze_trial(analysis.read_trial(write_bag(tmp_path / "b", stamps=False)))
    assert res.trial.time_source == "bag"
    mag = _f_mag(_t(), scale=1.0, jitter=0.2)
    assert res.numbers["f_rms_n"] == pytest.approx(np.sqrt(np.mean(mag ** 2)), rel=1e-3)


def test_two_namespaces_need_a_choice(tmp_path):
    """A bag with two robots is ambiguous without --namespace, fine with it."""
    bag = write_bag(tmp_path / "two", extra_namespace="/exo4b")
    with pytest.raises(analysis.AnalysisError, match="--namespace"):
        analysis.read_trial(bag)
    assert analysis.read_trial(bag, namespace="/exo4b").namespace == "/exo4b"


def test_skip_drops_the_start(bags):
    """--skip S removes the first S seconds from every signal."""
    full = analysis.analyze_trial(analysis.read_trial(bags["double"]))
    part = analysis.analyze_trial(analysis.read_trial(bags["double"]),
                                  analysis.AnalysisOptions(skip=1.0))
    assert part.numbers["duration_s"] == pytest.approx(full.numbers["duration_s"] - 1.0,
                                                       abs=2 / FS)
    # The 100 saturated samples are in the first 0.2 s: skipped.
    assert part.numbers["saturation_fraction"] == 0.0
    with pytest.raises(analysis.AnalysisError, match="skip"):
        analysis.AnalysisOptions(skip=-1.0)


def test_metrics_module_agrees_with_the_analysis(bags):
    """The analysis' jitter RMS is metrics.jitter of the uniform |f| (no other filter)."""
    res = analysis.analyze_trial(analysis.read_trial(bags["ref"]))
    assert res.numbers["f_jitter_rms_n"] == pytest.approx(
        metrics.rms(metrics.jitter(res.f_mag, fs=res.fs_force)))
