"""One node of the graph as a child process, with its log; stopped SIGINT, SIGTERM, SIGKILL
(after asking for its stacks, exo4_description.ros.stacks)."""

from __future__ import annotations

import shlex
import signal
import subprocess
from collections.abc import Mapping
from pathlib import Path

from exo4_description.ros.stacks import kill_with_stacks

from .spec import NodeSpec

__all__ = ["ChildProcess"]


class ChildProcess:
    """One node process with its log file; stopped with SIGINT, SIGTERM, SIGKILL."""

    def __init__(self, spec: NodeSpec, cmd: list[str], log_path: Path,
                 env: Mapping[str, str], pass_fds: tuple[int, ...] = ()) -> None:
        self.spec = spec
        self.cmd = cmd
        self.log_path = log_path
        self._env = dict(env)
        self._pass_fds = pass_fds       # the domain's lock (exo4_description.ros.domains)
        self.proc: subprocess.Popen[bytes] | None = None
        self.ended_by: str | None = None

    def start(self) -> None:
        with open(self.log_path, "wb") as log:
            log.write(("$ " + shlex.join(self.cmd) + "\n").encode())
            log.flush()
            # Own session: a terminal Ctrl-C reaches bringup only, which stops us in order.
            self.proc = subprocess.Popen(self.cmd, stdout=log, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL, env=self._env,
                                         start_new_session=True, pass_fds=self._pass_fds)

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    @property
    def returncode(self) -> int | None:
        return None if self.proc is None else self.proc.poll()

    def send(self, sig: int) -> None:
        if self.running:
            assert self.proc is not None
            self.proc.send_signal(sig)

    def wait(self, timeout: float) -> int | None:
        if self.proc is None:
            return None
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, *, first: int = signal.SIGINT, first_timeout: float = 10.0,
             term_timeout: float = 5.0) -> int | None:
        """End it: `first`, then SIGTERM, then SIGKILL."""
        if self.proc is None:
            return None
        if self.proc.poll() is not None:
            self.ended_by = self.ended_by or "exit"
            return self.proc.returncode
        steps = [(first, first_timeout)] + ([(signal.SIGTERM, term_timeout)]
                                            if first != signal.SIGTERM else [])
        for sig, timeout in steps:
            self.proc.send_signal(sig)
            code = self.wait(timeout)
            if code is not None:
                self.ended_by = signal.Signals(sig).name
                return code
        self.ended_by = "SIGKILL"
        return kill_with_stacks(self.proc)   # its stacks first, in its log (ros.stacks)

    def output(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def tail(self, lines: int = 25) -> str:
        return "\n".join(self.output().splitlines()[-lines:])
