"""A node that will not stop shows where it is: its Python stacks, on request or by itself.

Every node's main registers `faulthandler` on SIGUSR1; `teardown_watchdog` bounds a
node's teardown, printing every stack and exiting 1 if it hangs.  The Fast DDS deadlock
it guards against: docs/design/stacks.md.
"""

from __future__ import annotations

import contextlib
import faulthandler
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from typing import TextIO

__all__ = ["STACKS_SIGNAL", "TEARDOWN_TIMEOUT", "enable_stack_dump", "teardown_watchdog",
           "kill_with_stacks"]

STACKS_SIGNAL = signal.SIGUSR1
# s.  Under the spawners' 10 s wait after SIGINT, so a deadlocked node ends itself first;
# a teardown takes well under a second, a few on a loaded machine.
TEARDOWN_TIMEOUT = 5.0
_DUMP_WAIT = 1.0   # s, for the handler to write (it runs at once; this is margin)


def _stream() -> TextIO | None:
    """stderr if it has a file descriptor (faulthandler needs one), else the process's
    own stderr (a test's captured stream has none); None without either."""
    for stream in (sys.stderr, sys.__stderr__):
        try:
            if stream is not None:
                stream.fileno()
                return stream
        except (AttributeError, OSError, ValueError):
            continue
    return None


def enable_stack_dump() -> None:
    """Print every thread's Python stack to stderr on STACKS_SIGNAL (the node goes on)."""
    if (stream := _stream()) is not None:
        faulthandler.register(STACKS_SIGNAL, file=stream, all_threads=True)


@contextlib.contextmanager
def teardown_watchdog(timeout: float = TEARDOWN_TIMEOUT) -> Iterator[None]:
    """If the block is still running after `timeout` s: every stack to stderr, exit 1."""
    stream = _stream()
    if stream is None:
        yield
        return
    faulthandler.dump_traceback_later(timeout, exit=True, file=stream)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()


def kill_with_stacks(proc: subprocess.Popen[bytes], timeout: float = 10.0) -> int:
    """Ask `proc` for its stacks, then SIGKILL it; its exit status."""
    if proc.poll() is None:
        proc.send_signal(STACKS_SIGNAL)
        time.sleep(_DUMP_WAIT)
        proc.kill()
    return proc.wait(timeout=timeout)
