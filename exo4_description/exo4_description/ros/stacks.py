"""A node that will not stop shows where it is: its Python stacks, asked for before SIGKILL.

Every node's `run()` registers `faulthandler` on SIGUSR1 (all threads, to stderr, which
is the node's log).  `kill -USR1 <pid>` then prints them without stopping the node, and
the process spawners (`NodeProcess`, bringup's `ChildProcess`) ask for them once SIGINT
and SIGTERM have not ended a node, just before they SIGKILL it.  faulthandler writes from
the signal handler itself, so the stacks come even when the main thread is stuck in C.
"""

from __future__ import annotations

import faulthandler
import signal
import subprocess
import sys
import time

__all__ = ["STACKS_SIGNAL", "enable_stack_dump", "kill_with_stacks"]

STACKS_SIGNAL = signal.SIGUSR1
_DUMP_WAIT = 1.0   # s, for the handler to write (it runs at once; this is margin)


def enable_stack_dump() -> None:
    """Print every thread's Python stack to stderr on STACKS_SIGNAL (the node goes on)."""
    faulthandler.register(STACKS_SIGNAL, file=sys.stderr, all_threads=True)


def kill_with_stacks(proc: subprocess.Popen[bytes], timeout: float = 10.0) -> int:
    """Ask `proc` for its stacks, then SIGKILL it; its exit status."""
    if proc.poll() is None:
        proc.send_signal(STACKS_SIGNAL)
        time.sleep(_DUMP_WAIT)
        proc.kill()
    return proc.wait(timeout=timeout)
