"""`Process`: the one spawner of exo4's child processes (bringup's nodes, the test helpers'
`NodeProcess`, the benchmarks), with its log file, stopped SIGINT, SIGTERM, stacks, SIGKILL.

A child never outlives its spawner, even one killed by SIGKILL: each child starts through
a few lines of Python that set Linux's parent-death signal (prctl PR_SET_PDEATHSIG,
SIGTERM, which every node handles as a clean stop: drive_io switches its drives off),
exit if the spawner is already gone, then exec the command (same pid).  The signal
follows the *thread* that forked, so a spawn from any thread but the main one is done by
one long-lived spawner thread (docs/howto/bringup.md).
"""

from __future__ import annotations

import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from types import TracebackType
from typing import BinaryIO

from ..errors import Exo4Error
from .stacks import kill_with_stacks
from .waiting import WaitTimeoutError, wait_for

__all__ = ["ORPHAN_STATUS", "Process", "pid_alive"]

ORPHAN_STATUS = 70   # the guard's exit status when the spawner died before it ran
_PR_SET_PDEATHSIG = 1
# argv: death signal, spawner pid, executable, command...  -I -S: no site, no PYTHON* variables (the
# command gets the environment unchanged).
_GUARD = f"""\
import ctypes, os, sys
if ctypes.CDLL(None, use_errno=True).prctl({_PR_SET_PDEATHSIG}, int(sys.argv[1]), 0, 0, 0):
    sys.exit("exo4 spawner guard: prctl(PR_SET_PDEATHSIG) failed: "
             + os.strerror(ctypes.get_errno()))
if os.getppid() != int(sys.argv[2]):
    print("exo4 spawner guard: the spawner is gone; not starting", file=sys.stderr)
    sys.exit({ORPHAN_STATUS})
os.execv(sys.argv[3], sys.argv[4:])
"""
_CLK_TCK = os.sysconf("SC_CLK_TCK")
_spawner_thread: ThreadPoolExecutor | None = None
_spawner_lock = threading.Lock()


def _popen(cmd: list[str], *, log: BinaryIO, env: Mapping[str, str],
           pass_fds: tuple[int, ...]) -> subprocess.Popen[bytes]:
    """Popen in its own session, from the main thread, or else from the one long-lived
    spawner thread (the parent-death signal follows the forking thread)."""
    global _spawner_thread

    def spawn() -> subprocess.Popen[bytes]:
        return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, env=env, start_new_session=True,
                                pass_fds=pass_fds)
    if threading.current_thread() is threading.main_thread():
        return spawn()
    with _spawner_lock:
        if _spawner_thread is None:
            _spawner_thread = ThreadPoolExecutor(1, thread_name_prefix="exo4-spawner")
    return _spawner_thread.submit(spawn).result()


def pid_alive(pid: int) -> bool:
    """Whether process `pid` runs (a zombie, left for its new parent to reap, has ended)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


class Process:
    """One child process, its output (stdout and stderr) in `log_path`.

    `env` is the child's whole environment (None: this process's); without `log_path`
    the output goes to a new temporary folder.  `pass_fds` are inherited (a ROS domain's
    lock, exo4_description.ros.domains).  The child runs in its own session, so a
    terminal's Ctrl-C reaches only the spawner, which stops it in order.  Use it as a
    context manager, or call `start()` and `stop()`.
    """

    def __init__(self, cmd: Sequence[str], *, label: str | None = None,
                 env: Mapping[str, str] | None = None, log_path: str | Path | None = None,
                 pass_fds: Sequence[int] = ()) -> None:
        if not cmd:
            raise Exo4Error("Process: an empty command")
        self.cmd = [str(c) for c in cmd]
        self.label = label if label is not None else Path(self.cmd[0]).name
        self.env = dict(os.environ if env is None else env)
        self.log_path = Path(log_path) if log_path is not None else Path(
            tempfile.mkdtemp(prefix="exo4-process-")) / f"{self.label}.log"
        self._pass_fds = tuple(pass_fds)
        self._proc: subprocess.Popen[bytes] | None = None
        self.ended_by: str | None = None   # "exit", "SIGINT", "SIGTERM" or "SIGKILL"

    # -- start --
    def start(self) -> Process:
        """Start it (Exo4Error when already started or the executable is not found)."""
        if self._proc is not None:
            raise Exo4Error(f"{self.label}: already started")
        exe = self.cmd[0] if os.sep in self.cmd[0] else shutil.which(
            self.cmd[0], path=self.env.get("PATH", os.defpath))
        if exe is None or not os.access(exe, os.X_OK):
            raise Exo4Error(f"{self.label}: no executable {self.cmd[0]!r}")
        guard = [sys.executable, "-I", "-S", "-c", _GUARD, str(int(signal.SIGTERM)),
                 str(os.getpid()), exe, *self.cmd]
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.log_path, "wb") as log:
            log.write(("$ " + shlex.join(self.cmd) + "\n").encode())
            log.flush()
            self._proc = _popen(guard, log=log, env=self.env, pass_fds=self._pass_fds)
        return self

    def __enter__(self) -> Process:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()

    # -- state --
    def _require(self) -> subprocess.Popen[bytes]:
        if self._proc is None:
            raise Exo4Error(f"{self.label}: not started")
        return self._proc

    @property
    def pid(self) -> int:
        return self._require().pid

    @property
    def returncode(self) -> int | None:
        """The exit status (negative: the signal), None while running or before start."""
        return None if self._proc is None else self._proc.poll()

    @property
    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def cpu_seconds(self) -> float | None:
        """utime + stime of all its threads so far (/proc/<pid>/stat); None once ended."""
        try:
            with open(f"/proc/{self.pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            return None
        return (int(fields[11]) + int(fields[12])) / _CLK_TCK

    def output(self) -> str:
        """Everything the process has written so far."""
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def tail(self, lines: int = 25) -> str:
        return "\n".join(self.output().splitlines()[-lines:])

    # -- waiting and signals --
    def wait(self, timeout: float) -> int | None:
        """The exit status, or None if it is still running after `timeout` s."""
        if self._proc is None:
            return None
        try:
            return self._proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def wait_for_output(self, text: str, timeout: float) -> None:
        """Wait until `text` is in the output; WaitTimeoutError with the output so far
        after `timeout` s or when the process ends without it."""
        try:
            wait_for(lambda: text in self.output() or not self.running, timeout,
                     f"{text!r} in the output of {self.label}", poll=0.02)
        except WaitTimeoutError as exc:
            raise WaitTimeoutError(f"{exc}\n--- output ---\n{self.output()}") from None
        if text not in self.output():
            raise WaitTimeoutError(f"{self.label} exited ({self.returncode}) before printing "
                                   f"{text!r}\n--- output ---\n{self.output()}")

    def send_signal(self, sig: int) -> None:
        """Send `sig` if it is running (a no-op once it has ended)."""
        if self.running:
            self._require().send_signal(sig)

    def stop(self, *, first: int = signal.SIGINT, first_timeout: float = 5.0,
             term_timeout: float = 3.0) -> int | None:
        """End it: `first`, then SIGTERM, then its stacks and SIGKILL (ros.stacks), each
        after a timeout; its exit status (None if never started).  `ended_by` says which."""
        if self._proc is None:
            return None
        proc = self._proc
        if proc.poll() is not None:
            self.ended_by = self.ended_by or "exit"
            return proc.returncode
        steps = [(first, first_timeout)]
        if first != signal.SIGTERM:
            steps.append((signal.SIGTERM, term_timeout))
        for sig, timeout in steps:
            proc.send_signal(sig)
            code = self.wait(timeout)
            if code is not None:
                self.ended_by = signal.Signals(sig).name
                return code
        self.ended_by = "SIGKILL"
        return kill_with_stacks(proc)   # its stacks first, in its log
