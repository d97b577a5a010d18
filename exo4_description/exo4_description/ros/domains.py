"""Private ROS domains on one machine, for test and bringup graphs, localhost only.

`allocate_domain_id()` hands out an id in 1..100 that no other exo4 process on this
machine holds (an flock'ed file per id under the temp dir; the lock dies with the
process, so a crashed run frees its ids).  The search starts at a point derived from the
pid and a counter, so consecutive graphs do not reuse a domain whose participants may
still be going away.  `child_env(domain_id)` is the environment of a node process there.

A node process inherits the lock (`domain_lock_fds`, for Popen's pass_fds), and a release
only closes this process's descriptor: the domain stays taken while any process on it
lives.  A node left running after its test (a crashed harness, a killed bringup) thus
keeps its domain from the next test, whose probes would otherwise see it.
"""

from __future__ import annotations

import contextlib
import fcntl
import itertools
import os
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path

from ..errors import Exo4Error

__all__ = ["DOMAIN_RANGE", "allocate_domain_id", "release_domain_id", "ros_domain",
           "child_env", "domain_lock_fds"]

DOMAIN_RANGE = range(1, 101)
_LOCK_DIR = Path(tempfile.gettempdir()) / "exo4-ros-domains"
_held: dict[int, int] = {}          # domain id -> fd holding its flock
_counter = itertools.count()


def allocate_domain_id() -> int:
    """A ROS domain id in 1..100 held by this process until `release_domain_id`."""
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    n = len(DOMAIN_RANGE)
    start = (os.getpid() * 37 + next(_counter) * 11) % n
    for i in range(n):
        domain = DOMAIN_RANGE[(start + i) % n]
        if domain in _held:
            continue
        fd = os.open(_LOCK_DIR / f"{domain}.lock", os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        _held[domain] = fd
        return domain
    raise Exo4Error(f"no free ROS domain in {DOMAIN_RANGE.start}..{DOMAIN_RANGE.stop - 1}: "
                    f"every one is held by another exo4 test process")


def release_domain_id(domain_id: int) -> None:
    """Give a domain id back (a no-op for one this process does not hold); it is free once
    no node process that inherited the lock lives (module docstring)."""
    fd = _held.pop(domain_id, None)
    if fd is not None:
        os.close(fd)     # no LOCK_UN: that would free it under the children holding it


def domain_lock_fds(domain_id: int) -> tuple[int, ...]:
    """The descriptor of this process's lock on `domain_id`, for a child's pass_fds; ()
    when this process does not hold it (its own parent does, or nobody)."""
    fd = _held.get(domain_id)
    return () if fd is None else (fd,)


@contextlib.contextmanager
def ros_domain() -> Iterator[int]:
    """A private ROS domain id for the duration of the block."""
    domain = allocate_domain_id()
    try:
        yield domain
    finally:
        release_domain_id(domain)


def child_env(domain_id: int, extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment of a node process on `domain_id`, discovery limited to localhost."""
    env = dict(os.environ)
    for key in ("ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY", "ROS_DISCOVERY_SERVER",
                "FASTRTPS_DEFAULT_PROFILES_FILE"):
        env.pop(key, None)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "0")
    if extra:
        env.update(extra)
    return env
