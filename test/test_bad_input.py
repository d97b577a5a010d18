"""Every command on a bad input: one clear line on stderr, a non-zero exit, no traceback
(issue 16).  The installed console scripts run as processes, as a user runs them; the
nodes exit before they join a ROS graph (a refused override stops the start-up)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.slow]

BIN = Path(sys.executable).parent
CANOPEN_YAML = Path(__file__).resolve().parents[1] / "exo4_drivers" / "config" / "canopen.yaml"


def _cases(tmp: Path) -> list[tuple[list[str], str]]:
    """(command, words the error line must contain)."""
    text = tmp / "notes.txt"
    text.write_text("not a bag\n")
    empty = tmp / "empty_dir"
    empty.mkdir()
    junk = tmp / "junk_bag"
    junk.mkdir()
    (junk / "metadata.yaml").write_text("rosbag2_bagfile_information: 3\n")
    missing = str(tmp / "missing")
    return [
        (["exo4-analyze", str(text)], "not a readable rosbag2 bag"),
        (["exo4-analyze", missing], "no such bag"),
        (["exo4-analyze", str(empty)], "no metadata.yaml"),
        (["exo4-analyze", str(junk)], "not a readable rosbag2 bag"),
        (["exo4-experiment", "fig7", "--step-deg", "abc"], "invalid float value"),
        (["exo4-experiment", "nosuch"], "invalid choice"),
        (["exo4-experiment", "fig7", "--out", "/proc/exo4_no_such_dir/x"],
         "cannot create the results folder"),
        (["exo4-bringup", "demo", "--design", "bogus"], "invalid choice"),
        (["exo4-bringup", "--nosuch"], "unrecognized arguments"),
        (["generate_urdf", "--config", missing + ".yaml"], "cannot read rig configuration"),
        (["generate_urdf", "--config", str(text)], "rig configuration"),
        (["generate_urdf", "--output", missing + "/x.urdf"], "cannot write"),
        (["trial_recorder", "--reindex", str(text)], "expected a bag directory"),
        (["trial_recorder", "--ros-args", "-p", "storage:=zip"], "expected one of"),
        (["drive_io", "--ros-args", "-p", "watchdog_periods:=0"], "out of range"),
        (["support_sensing", "--ros-args", "-p", "lower_arm.force_limit:=-5.0"],
         "out of range"),
        (["planner", "--ros-args", "-p", "m_vd:=heavy"], "double_array"),
        (["current_loop", "--ros-args", "-p", "mode:=bogus"], "expected one of"),
        (["plant", "--ros-args", "-p", "trial:=nosuch"], "expected one of"),
        (["can_devices", "--canopen-config", missing + ".yaml"], "does not exist"),
        (["can_devices", "--canopen-config", str(CANOPEN_YAML)],
         "every bus must be on interface exo4_udp"),
        (["can_devices", "--canopen-config", str(CANOPEN_YAML), "--t-s", "abc"],
         "invalid float value"),
        (["can_devices", "--canopen-config", str(CANOPEN_YAML), "--t-s", "0.0105"],
         "expected a multiple of rig.yaml control.t_s"),
    ]


def test_every_command_refuses_bad_input_with_one_clear_line(tmp_path: Path) -> None:
    """Each case: exit status != 0, no traceback, and the last stderr line names the
    command and what was wrong."""
    failures = []
    for cmd, words in _cases(tmp_path):
        exe = BIN / cmd[0]
        assert exe.exists(), f"{cmd[0]} is not installed next to {sys.executable}"
        done = subprocess.run([str(exe), *cmd[1:]], capture_output=True, text=True,
                              timeout=300, cwd=tmp_path)
        err = done.stderr.strip().splitlines()
        last = err[-1] if err else ""
        if done.returncode == 0 or "Traceback" in done.stderr or words not in last \
                or not last.startswith(cmd[0].split("-")[0]):
            failures.append(f"{' '.join(cmd)}: exit {done.returncode}, stderr:\n"
                            f"{done.stderr[-800:]}")
    assert not failures, "\n\n".join(failures)
