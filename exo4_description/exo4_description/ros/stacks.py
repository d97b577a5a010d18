"""A node that will not stop shows where it is: its Python stacks, on request or by itself.

Every node's main registers `faulthandler` on SIGUSR1 (all threads, to stderr, which is
the node's log).  `kill -USR1 <pid>` then prints them without stopping the node, and the
process spawner (`process.Process`) asks for them once SIGINT and SIGTERM have not ended
a node, just before it SIGKILLs it.  faulthandler writes from the
signal handler itself, so the stacks come even when the main thread is stuck in C.

`teardown_watchdog` bounds a node's teardown (destroy_node, rclpy shutdown).  Seen with
Fast DDS 2.14: deleting the participant while a discovery callback for a remote writer
is in flight deadlocks the main thread, with the GIL held, in
`DomainParticipant::set_listener` (docs/bringup.md).  Neither SIGINT nor SIGTERM can end
that, nor can a Python thread; faulthandler's own watchdog thread can: it prints every
stack and exits with status 1.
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
