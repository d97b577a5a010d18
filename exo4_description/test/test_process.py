"""`exo4_description.ros.process.Process` without ROS: a child never outlives its spawner.

- A spawner killed by SIGKILL: each of its children gets SIGTERM (its handler runs) and
  ends.
- A child started from a thread that has ended lives on (the parent-death signal follows
  the forking thread: `Process` forks from the main thread or one long-lived thread).
- The guard refuses to start the command when its spawner is already gone.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import textwrap
from pathlib import Path

import pytest
from exo4_description.ros import process
from exo4_description.ros.process import ORPHAN_STATUS, Process, pid_alive
from exo4_description.ros.waiting import wait_for

pytestmark = pytest.mark.timeout(120)

UP = 30.0     # s, only ends a hung start (imports on a loaded machine)

# A child that says when it is up and what ended it.
CHILD = textwrap.dedent("""
    import signal, sys, threading
    def on_term(signum, frame):
        print("child: got SIGTERM", flush=True)
        sys.exit(0)
    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGUSR2, lambda s, f: print("child: pong", flush=True))
    print("child: up", flush=True)
    threading.Event().wait()
""")

# argv: out folder, n children, whether to start them from a thread that then ends.
SPAWNER = textwrap.dedent("""
    import json, sys, threading
    from pathlib import Path
    from exo4_description.ros.process import Process
    out, n, threaded = Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3] == "thread"
    children = [Process([sys.executable, str(out / "child.py")], label=f"child{i}",
                        log_path=out / f"child{i}.log") for i in range(n)]
    def start():
        for c in children:
            c.start()
            c.wait_for_output("child: up", 30.0)
    if threaded:
        t = threading.Thread(target=start)
        t.start()
        t.join()
    else:
        start()
    print("pids: " + json.dumps([c.pid for c in children]), flush=True)
    threading.Event().wait()
""")


def start_spawner(tmp_path: Path, n: int, how: str) -> tuple[Process, list[int]]:
    (tmp_path / "child.py").write_text(CHILD)
    (tmp_path / "spawner.py").write_text(SPAWNER)
    spawner = Process([sys.executable, str(tmp_path / "spawner.py"), str(tmp_path), str(n),
                       how], label="spawner", log_path=tmp_path / "spawner.log",
                      env={**os.environ, "PYTHONUNBUFFERED": "1"}).start()
    wait_for(lambda: "pids: " in spawner.output() or not spawner.running, UP,
             "the spawner's list of child pids")
    assert "pids: " in spawner.output(), spawner.output()
    pids = json.loads(spawner.output().split("pids: ", 1)[1].splitlines()[0])
    assert len(pids) == n and all(pid_alive(p) for p in pids), spawner.output()
    return spawner, pids


def test_children_of_a_sigkilled_spawner_get_sigterm_and_end(tmp_path: Path) -> None:
    """SIGKILL on the spawner: every child runs its SIGTERM handler and ends."""
    spawner, pids = start_spawner(tmp_path, 2, "main")
    try:
        spawner.send_signal(signal.SIGKILL)
        assert spawner.wait(10.0) == -signal.SIGKILL
        wait_for(lambda: not any(pid_alive(p) for p in pids), 30.0,
                 f"the children {pids} to end after their spawner's SIGKILL")
    finally:
        for pid in pids:
            if pid_alive(pid):
                os.kill(pid, signal.SIGKILL)
    for i in range(2):
        assert "child: got SIGTERM" in (tmp_path / f"child{i}.log").read_text()


def test_a_child_started_from_an_ended_thread_lives_on(tmp_path: Path) -> None:
    """The thread that called start() has ended: the child still runs (it answers a ping
    and has had no SIGTERM), and it ends with its spawner."""
    spawner, pids = start_spawner(tmp_path, 1, "thread")
    log = tmp_path / "child0.log"
    try:
        os.kill(pids[0], signal.SIGUSR2)
        wait_for(lambda: "child: pong" in log.read_text() or not pid_alive(pids[0]), UP,
                 "the child's answer to a ping")
        assert "child: got SIGTERM" not in log.read_text() and pid_alive(pids[0])
        spawner.send_signal(signal.SIGKILL)
        wait_for(lambda: not pid_alive(pids[0]), 30.0, "the child to end with its spawner")
    finally:
        spawner.stop()
        if pid_alive(pids[0]):
            os.kill(pids[0], signal.SIGKILL)
    assert "child: got SIGTERM" in log.read_text()


def test_the_guard_does_not_start_a_command_whose_spawner_is_gone(tmp_path: Path) -> None:
    """The guard sees another parent than the spawner it was given: it exits with
    ORPHAN_STATUS and the command never runs."""
    marker = tmp_path / "ran"
    guard = Process([sys.executable, "-I", "-S", "-c", process._GUARD,
                     str(int(signal.SIGTERM)), str(os.getpid() + 1_000_000),
                     sys.executable, sys.executable, "-c", f"open({str(marker)!r}, 'w')"],
                    log_path=tmp_path / "guard.log").start()
    assert guard.wait(UP) == ORPHAN_STATUS, guard.output()
    assert "the spawner is gone" in guard.output()
    assert not marker.exists()
