"""SIGINT and SIGTERM as a count that a spin loop checks, for processes without rclpy's handlers.

A process whose context has no rclpy signal handlers (bringup's monitor, the recorder)
cannot rely on the KeyboardInterrupt of Python's default SIGINT handler.  Measured with
rclpy 7.1.6: a process spinning an EventsExecutor while a 1 kHz DiagnosticArray stream
arrived lost 10 of 10 SIGINTs (the KeyboardInterrupt raised while the executor converts a
message is swallowed), and `exo4-bringup` ignored a Ctrl-C 3 times in 3 on a loaded
machine.  A handler that only counts is not lost: the loop reads the count after each
`spin_once` (docs/howto/bringup.md).  `spin.run()` uses it too, so that a node's context is
still up while the node is destroyed (rclpy's handlers shut it down first, and
drive_io's drives-off could not be published).
"""

from __future__ import annotations

import signal
from types import FrameType
from typing import Any, ClassVar

__all__ = ["StopSignals", "raise_if_stopped"]


class StopSignals:
    """While entered, SIGINT and SIGTERM only count (`count`); the old handlers come back
    on exit.  The innermost entered one is `StopSignals.active`."""

    active: ClassVar[StopSignals | None] = None

    def __init__(self) -> None:
        self.count = 0
        self._old: dict[int, Any] = {}
        self._outer: StopSignals | None = None

    def __enter__(self) -> StopSignals:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handle)
        self._outer, StopSignals.active = StopSignals.active, self
        return self

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.count += 1

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        StopSignals.active = self._outer


def raise_if_stopped() -> None:
    """KeyboardInterrupt once the active StopSignals has counted a signal (none: no-op)."""
    if StopSignals.active is not None and StopSignals.active.count:
        raise KeyboardInterrupt
