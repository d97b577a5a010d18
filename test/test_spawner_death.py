"""Layer 3: node processes never outlive their spawner, even one killed by SIGKILL.

A spawner process (a small script using `NodeProcess`, as a test or bringup would)
starts drive_io, with its drives enabled, and support_sensing on a private ROS domain.
The spawner is SIGKILLed: every node gets the parent-death SIGTERM
(exo4_description.ros.process), stops as on a Ctrl-C, and drive_io switches its drives
off on the way (hw/drive_enable False at the probe, "drives disabled" in its log).
"""

from __future__ import annotations

import json
import os
import signal
import textwrap
from pathlib import Path

import pytest
from exo4_description.ros.process import pid_alive
from exo4_description.ros.qos import LATCHED_QOS
from exo4_description.ros.testing import InProcessRos, MessageLog, NodeProcess, ros_domain
from std_msgs.msg import Bool

from exo4_description import topics

pytestmark = [pytest.mark.ros, pytest.mark.timeout(240)]

UP = 120.0     # s, only ends a hung start-up (two nodes importing on a loaded machine)
GONE = 60.0    # s, only ends a hung test
NODES = ("drive_io", "support_sensing")

SPAWNER = textwrap.dedent("""
    import json, sys, threading
    from exo4_description.ros.testing import NodeProcess
    domain, out = int(sys.argv[1]), sys.argv[2]
    nodes = [NodeProcess("drive_io", domain_id=domain, log_dir=out,
                         params={"auto_enable": True}),
             NodeProcess("support_sensing", domain_id=domain, log_dir=out)]
    for node in nodes:
        node.start()
    for node in nodes:
        node.wait_for_output(f"{node.target} up:", 100.0)
    print("nodes: " + json.dumps({n.target: [n.pid, str(n.log_path)] for n in nodes}),
          flush=True)
    threading.Event().wait()
""")


def test_node_processes_stop_when_their_spawner_is_killed(tmp_path: Path) -> None:
    """SIGKILL on the spawner: drive_io and support_sensing end (checked by pid), drive_io
    disabled its drives first, and neither log has a traceback."""
    (tmp_path / "spawner_script.py").write_text(SPAWNER)
    nodes: dict[str, tuple[int, str]] = {}
    with ros_domain() as domain, InProcessRos(domain_id=domain) as ros:
        probe = ros.node("probe")
        enable = MessageLog(probe, Bool, topics.DRIVE_ENABLE, qos=LATCHED_QOS)
        spawner = NodeProcess("spawner_script", module=True, ros=False, domain_id=domain,
                              log_dir=tmp_path, args=[str(domain), str(tmp_path)],
                              env={"PYTHONPATH": str(tmp_path)})
        with spawner:
            try:
                spawner.wait_for_output("nodes: ", UP)
                line = spawner.output().split("nodes: ", 1)[1].splitlines()[0]
                nodes = {k: (v[0], v[1]) for k, v in json.loads(line).items()}
                assert set(nodes) == set(NODES), spawner.output()
                ros.wait_for(lambda: len(enable) > 0 and enable.last.data is True, UP,
                             "drive_io's drives enabled (hw/drive_enable True)")
                spawner.send_signal(signal.SIGKILL)
                assert spawner.wait(10.0) == -signal.SIGKILL, spawner.output()
                ros.wait_for(lambda: not any(pid_alive(pid) for pid, _ in nodes.values()), GONE,
                             f"every node process of the killed spawner to end "
                             f"({ {k: v[0] for k, v in nodes.items()} })")
                ros.wait_for(lambda: enable.last.data is False, 10.0,
                             "hw/drive_enable False from the stopping drive_io")
            finally:
                for pid, _ in nodes.values():
                    if pid_alive(pid):
                        os.kill(pid, signal.SIGKILL)
    logs = {name: Path(log).read_text(errors="replace") for name, (_, log) in nodes.items()}
    assert "drive_io: drives disabled (the node is stopping)" in logs["drive_io"], logs
    for name, text in logs.items():
        assert "Traceback" not in text, (name, text[-2000:])
