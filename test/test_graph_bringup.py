"""Layer 3: `exo4-bringup` as a user runs it (a child process of the test).

- `exo4-bringup demo` with a short trial (DEMO_TURNS of a revolution) runs both lockstep
  KUKA trials (1245 and 312 N/m), records both bags, runs exo4-analyze and leaves the
  Table 2 JSON, the plots and demo.json in a new folder; a second run into the same
  folder is refused without starting anything.
- Ctrl-C (SIGINT) during a run stops every node process (exit status 130), and no node
  process is left behind.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from exo4_description.ros.testing import wait_for
from rosbags.rosbag2 import Reader

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.timeout(300)]

BRINGUP = str(Path(sys.executable).with_name("exo4-bringup"))
DEMO_TURNS = 0.02     # of a revolution: 0.5 s rest + 1 s ramp + 0.13 s of circle per trial


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_demo_records_both_bags_and_writes_the_table_and_plots(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    proc = subprocess.run([BRINGUP, "demo", "--turns", str(DEMO_TURNS), "--out", str(out)],
                          capture_output=True, text=True, timeout=280,
                          stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "kuka_k1245" in proc.stdout and "kuka_k312" in proc.stdout  # the summary table
    assert "real-time factor" in proc.stderr                           # progress lines
    summary = json.loads((out / "demo.json").read_text())
    runs = {r["label"]: r for r in summary["runs"]}
    assert set(runs) == {"kuka_k1245", "kuka_k312"}
    expected_samples = round((0.5 + 1.0 + DEMO_TURNS * 2 * 3.141592653589793) / 0.001) + 1
    for label, run in runs.items():
        assert run["timeouts"] == 0 and run["real_time_factor"] > 0
        assert run["samples"] == expected_samples
        assert set(run["exit_codes"].values()) == {0}, run["exit_codes"]
        with Reader(out / "bags" / label) as reader:
            counts = {c.topic: c.msgcount for c in reader.connections}
        # Every sample is answered (the planner holds where support_sensing withheld a
        # force sample its checks refused, so there may be fewer forces).
        for topic in ("hw/joint_raw", "joint_states", "joint_reference", "current_command",
                      "hw/drive_command"):
            assert counts[f"/exo4/{topic}"] == expected_samples, (topic, counts)
        assert 0 < counts["/exo4/lower_arm_support/force"] <= expected_samples
    table = json.loads((out / "analysis" / "table2.json").read_text())
    text = json.dumps(table)
    assert "kuka_k1245" in text and "kuka_k312" in text
    for png in ("fig15_xz.png", "fig16_force_current.png"):
        assert (out / "analysis" / png).stat().st_size > 1000
    again = subprocess.run([BRINGUP, "demo", "--turns", str(DEMO_TURNS), "--out", str(out)],
                           capture_output=True, text=True, timeout=60,
                           stdin=subprocess.DEVNULL)
    assert again.returncode == 1 and "exists already" in again.stderr, again.stderr


def test_ctrl_c_stops_every_node_process(tmp_path: Path) -> None:
    out = tmp_path / "run"
    log = open(tmp_path / "bringup.log", "wb")
    proc = subprocess.Popen([BRINGUP, "run", "--duration", "60", "--out", str(out)],
                            stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        plant_log = out / "logs" / "plant.log"
        wait_for(lambda: plant_log.exists() and "started:" in plant_log.read_text(), 120.0,
                 "the plant's first sample (bringup up)")
        pids = json.loads((out / "logs" / "graph.json").read_text())["pids"]
        assert set(pids) == {"plant", "drive_io", "support_sensing", "planner", "current_loop"}
        assert all(alive(pid) for pid in pids.values())
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
        log.close()
    output = (tmp_path / "bringup.log").read_text()
    assert code == 130, output
    assert "interrupted; the graph was stopped" in output
    wait_for(lambda: not any(alive(pid) for pid in pids.values()), 10,
             "every node process to exit after bringup's Ctrl-C (processes left behind)")
    for name in pids:
        text = (out / "logs" / f"{name}.log").read_text()
        assert "Traceback" not in text, (name, text[-2000:])
