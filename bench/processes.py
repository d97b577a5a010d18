"""Child processes of a benchmark: start with a log file, read CPU time, stop in order.

Each process runs in its own session (our signals reach only it) on the benchmark's ROS
domain (exo4_description.ros.testing.child_env: ROS_DOMAIN_ID, localhost discovery).
`stop()` sends SIGINT, then SIGTERM, then SIGKILL, each with a timeout, and records which
one ended it.  `cpu_seconds()` reads utime + stime of every thread from /proc/<pid>/stat.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

from exo4_description.ros.domains import domain_lock_fds
from exo4_description.ros.testing import child_env

__all__ = ["BENCH_DIR", "PYTHON", "BenchProcess", "runner_command"]

BENCH_DIR = Path(__file__).resolve().parent
PYTHON = sys.executable
_CLK_TCK = os.sysconf("SC_CLK_TCK")


def runner_command(target: str, args: Sequence[str] = (), *, rt: Sequence[str] = (),
                   trace: Path | None = None, trace_topics: str | None = None,
                   report: Path | None = None, lifetime: float | None = None) -> list[str]:
    """`python bench/node_runner.py [rt] [--trace ..] [--report ..] target -- args`."""
    cmd = [PYTHON, str(BENCH_DIR / "node_runner.py"), *rt]
    if lifetime is not None:
        cmd += ["--lifetime", f"{lifetime:g}"]
    if trace is not None:
        cmd += ["--trace", str(trace)]
        if trace_topics:
            cmd += ["--trace-topics", trace_topics]
    if report is not None:
        cmd += ["--report", str(report)]
    return [*cmd, target, "--", *args]


class BenchProcess:
    """One child process with its output in `log_path`."""

    def __init__(self, label: str, cmd: Sequence[str], *, log_path: Path,
                 domain_id: int | None = None, env: Mapping[str, str] | None = None) -> None:
        self.label = label
        self.cmd = list(cmd)
        self.log_path = log_path
        self._pass_fds = () if domain_id is None else domain_lock_fds(domain_id)
        if domain_id is not None:
            self.env = child_env(domain_id, env)
        else:
            self.env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        self.env["PYTHONPATH"] = os.pathsep.join(
            p for p in (str(BENCH_DIR), self.env.get("PYTHONPATH", "")) if p)
        self._proc: subprocess.Popen[bytes] | None = None
        self.ended_by: str | None = None

    def start(self) -> BenchProcess:
        with open(self.log_path, "wb") as log:
            log.write(("$ " + " ".join(self.cmd) + "\n").encode())
            log.flush()
            self._proc = subprocess.Popen(self.cmd, stdout=log, stderr=subprocess.STDOUT,
                                          stdin=subprocess.DEVNULL, env=self.env,
                                          start_new_session=True,
                                          pass_fds=self._pass_fds)   # the domain's lock
        return self

    @property
    def pid(self) -> int:
        if self._proc is None:
            raise RuntimeError(f"{self.label}: not started")
        return self._proc.pid

    @property
    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    @property
    def returncode(self) -> int | None:
        return None if self._proc is None else self._proc.poll()

    def output(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def cpu_seconds(self) -> float | None:
        """utime + stime (all threads) so far, or None once it has exited."""
        try:
            with open(f"/proc/{self.pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            return None
        return (int(fields[11]) + int(fields[12])) / _CLK_TCK

    def wait(self, timeout: float) -> int | None:
        if self._proc is None:
            return None
        try:
            return self._proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, *, sigint_timeout: float = 5.0, sigterm_timeout: float = 3.0) -> str:
        """End it (SIGINT, SIGTERM, SIGKILL); how it ended."""
        if self._proc is None:
            return "never started"
        if self._proc.poll() is not None:
            self.ended_by = self.ended_by or "exit"
            return self.ended_by
        for sig, timeout in ((signal.SIGINT, sigint_timeout),
                             (signal.SIGTERM, sigterm_timeout), (signal.SIGKILL, 5.0)):
            self._proc.send_signal(sig)
            if self.wait(timeout) is not None:
                self.ended_by = signal.Signals(sig).name
                return self.ended_by
        self.ended_by = "unkillable"
        return self.ended_by

    def wait_for_output(self, text: str, timeout: float, *, poll: float = 0.05) -> bool:
        """True once `text` is in the log; False on timeout or exit."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.output():
                return True
            if not self.running:
                return text in self.output()
            time.sleep(poll)
        return False
