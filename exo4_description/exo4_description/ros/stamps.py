"""builtin_interfaces/Time <-> float seconds / integer nanoseconds.

The loop stamps are copied, not rebuilt: `copy_stamp(dst, src)` writes the two integer
fields into a pre-built message, so the 1 kHz path allocates no Time objects.  Integer
nanoseconds are exact and are what stamp matching uses; float seconds are for the cores
(float64 keeps ~0.2 us resolution for a 1e9 s epoch, exact to 1 ns for sim time < 1e6 s).
"""

from __future__ import annotations

import math
from typing import Protocol

from builtin_interfaces.msg import Time

from ..errors import InputError

__all__ = ["StampLike", "to_nanoseconds", "to_seconds", "from_seconds", "from_nanoseconds",
           "set_stamp_ns", "set_stamp_seconds", "copy_stamp"]

_NS = 1_000_000_000


class StampLike(Protocol):
    """Anything with builtin_interfaces/Time fields (a Time message)."""

    sec: int
    nanosec: int


def to_nanoseconds(stamp: StampLike) -> int:
    """Exact integer nanoseconds of a stamp."""
    return int(stamp.sec) * _NS + int(stamp.nanosec)


def to_seconds(stamp: StampLike) -> float:
    """Float seconds of a stamp."""
    return stamp.sec + stamp.nanosec * 1e-9


def set_stamp_ns(stamp: StampLike, ns: int) -> None:
    """Write integer nanoseconds into an existing stamp (in place, no allocation)."""
    if ns < 0:
        raise InputError(f"stamp: expected a time >= 0 ns, got {ns}")
    sec, nanosec = divmod(int(ns), _NS)
    stamp.sec = sec
    stamp.nanosec = nanosec


def set_stamp_seconds(stamp: StampLike, seconds: float) -> None:
    """Write float seconds (rounded to the nearest ns) into an existing stamp."""
    if not math.isfinite(seconds):
        raise InputError(f"stamp: expected finite seconds, got {seconds}")
    set_stamp_ns(stamp, int(round(seconds * 1e9)))


def from_nanoseconds(ns: int) -> Time:
    """A new Time message."""
    stamp = Time()
    set_stamp_ns(stamp, ns)
    return stamp


def from_seconds(seconds: float) -> Time:
    """A new Time message from float seconds (nearest ns)."""
    stamp = Time()
    set_stamp_seconds(stamp, seconds)
    return stamp


def copy_stamp(dst: StampLike, src: StampLike) -> None:
    """dst := src, field by field (dst is usually a pre-built message's header.stamp)."""
    dst.sec = src.sec
    dst.nanosec = src.nanosec
