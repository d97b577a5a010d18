"""Bounded waits for a condition, failing with what did not come (CONVENTIONS.md: never a
bare sleep).  No rclpy import: the process spawner (`process`) uses it too."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rclpy.executors import Executor

__all__ = ["WaitTimeoutError", "wait_for"]


class WaitTimeoutError(AssertionError):
    """A condition a test waited for did not come true in time."""


def wait_for(predicate: Callable[[], bool], timeout: float, what: str, *,
             executor: Executor | None = None, poll: float = 0.01) -> None:
    """Return once `predicate()` is true; raise WaitTimeoutError naming `what` after `timeout` s.

    With an executor, each poll is one `spin_once(timeout_sec=poll)` (callbacks run while
    waiting); without one, the thread sleeps `poll` between checks.  The loop is bounded
    in time and in count (timeout / poll * 10 + 10 iterations).
    """
    deadline = time.monotonic() + timeout
    for _ in range(int(timeout / poll) * 10 + 10):
        if predicate():
            return
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            break
        if executor is not None:
            executor.spin_once(timeout_sec=min(poll, remaining))
        else:
            time.sleep(min(poll, remaining))
    if predicate():
        return
    raise WaitTimeoutError(f"timed out after {timeout:g} s waiting for {what}")
