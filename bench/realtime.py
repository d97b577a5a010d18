"""Real-time setup of one control process: SCHED_FIFO, CPU affinity, memory locking, GC policy.

Each measure is applied only when it is asked for and permitted, and reports what it
did, so a process on a desktop without privileges still runs (with a clear message)::

    from realtime import RealtimeRequest, apply_realtime
    report = apply_realtime(RealtimeRequest(fifo_priority=80, cpus=(1,), lock_memory=True,
                                            gc_policy="freeze"))
    print(report.describe())

What each one buys on a Python 1 kHz loop (see bench/README.md for the measurements):

- SCHED_FIFO (`os.sched_setscheduler`): the loop thread preempts every normal process as
  soon as its timer or socket wakes it.  Needs CAP_SYS_NICE or an RLIMIT_RTPRIO >= the
  priority (on the rig: `/etc/security/limits.d/exo4.conf` with `@realtime - rtprio 90`).
  The kernel's RT throttling (sched_rt_runtime_us, 95 % by default) still leaves 5 % of
  each second to normal processes, so a runaway loop cannot lock the machine; keep it on.
  Applies to the calling thread only; threads created later inherit it (DDS threads
  created by rclpy.init afterwards inherit it too - apply it before rclpy.init).
- CPU affinity (`os.sched_setaffinity`): keeps the loop off the core that serves
  interrupts or other load.  Always permitted for the process's own allowed CPUs.
- Memory locking (`mlockall(MCL_CURRENT | MCL_FUTURE)` via ctypes): no page fault from
  swapped or not-yet-touched pages in the loop.  Needs CAP_IPC_LOCK or a large enough
  RLIMIT_MEMLOCK (a Python process with numpy, pinocchio and rclpy maps ~0.5-1 GB of
  virtual memory; with MCL_FUTURE every later allocation is locked too, so expect a
  memlock limit of "unlimited" on the rig).  Not inherited across exec.
- GC policy: CPython's cyclic collector runs when allocations outnumber deallocations by
  gc threshold 0 (700): gen-0 passes are cheap (tens of us), but a full (gen-2) pass scans
  every tracked object - after importing numpy, pinocchio and rclpy that is 10^5 objects
  and milliseconds.  "freeze" collects once and moves everything alive to the permanent
  generation (`gc.freeze()`, so later full passes skip it) and raises the gen-0 threshold;
  "off" additionally disables the automatic collector (the loop code must then not make
  reference cycles, or call `gc.collect()` itself outside the hot path); "default" leaves
  CPython's policy alone.  Call it after the imports and construction of long-lived
  objects, just before the loop starts.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import resource
from dataclasses import dataclass, field

__all__ = ["GC_POLICIES", "RealtimeRequest", "RealtimeReport", "apply_realtime",
           "set_fifo", "set_affinity", "lock_memory", "apply_gc_policy", "fifo_permitted"]

GC_POLICIES = ("default", "freeze", "off")
_MCL_CURRENT = 1
_MCL_FUTURE = 2
_FREEZE_GEN0_THRESHOLD = 50_000   # allocations between gen-0 passes after "freeze"


@dataclass(frozen=True)
class RealtimeRequest:
    """What to apply; None / False / "default" leaves that aspect alone."""

    fifo_priority: int | None = None     # 1..99, SCHED_FIFO
    cpus: tuple[int, ...] | None = None  # CPU ids for sched_setaffinity
    lock_memory: bool = False            # mlockall(MCL_CURRENT | MCL_FUTURE)
    gc_policy: str = "default"           # one of GC_POLICIES

    def __post_init__(self) -> None:
        if self.fifo_priority is not None and not 1 <= self.fifo_priority <= 99:
            raise ValueError(f"fifo_priority: expected 1..99, got {self.fifo_priority}")
        if self.cpus is not None and (not self.cpus or any(c < 0 for c in self.cpus)):
            raise ValueError(f"cpus: expected a non-empty list of CPU ids >= 0, got {self.cpus}")
        if self.gc_policy not in GC_POLICIES:
            raise ValueError(f"gc_policy: expected one of {GC_POLICIES}, got {self.gc_policy!r}")


@dataclass(frozen=True)
class RealtimeReport:
    """What was applied (name -> True/False) and a message per measure."""

    applied: dict[str, bool] = field(default_factory=dict)
    messages: dict[str, str] = field(default_factory=dict)

    def describe(self) -> str:
        return "; ".join(f"{name}: {self.messages[name]}" for name in self.messages) \
            or "nothing requested"

    def as_dict(self) -> dict[str, object]:
        return {"applied": dict(self.applied), "messages": dict(self.messages)}


def fifo_permitted(priority: int) -> tuple[bool, str]:
    """Whether this process may switch to SCHED_FIFO at `priority`, without switching."""
    if not hasattr(os, "sched_setscheduler"):
        return False, "os.sched_setscheduler is not available on this platform"
    soft, _hard = resource.getrlimit(resource.RLIMIT_RTPRIO)
    if os.geteuid() == 0 or soft == resource.RLIM_INFINITY or soft >= priority:
        return True, f"permitted (euid {os.geteuid()}, RLIMIT_RTPRIO {soft})"
    # CAP_SYS_NICE without root: only trying tells; do it on a throw-away basis.
    try:
        old_policy = os.sched_getscheduler(0)
        old_param = os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        os.sched_setscheduler(0, old_policy, old_param)
    except PermissionError:
        return False, (f"not permitted: RLIMIT_RTPRIO is {soft} < {priority} and no "
                       f"CAP_SYS_NICE (set rtprio in /etc/security/limits.d, or run "
                       f"under chrt -f {priority} as root)")
    return True, "permitted (CAP_SYS_NICE)"


def set_fifo(priority: int) -> tuple[bool, str]:
    """SCHED_FIFO at `priority` for the calling thread; (applied, message)."""
    ok, why = fifo_permitted(priority)
    if not ok:
        return False, why
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError as exc:
        return False, f"not permitted: {exc}"
    throttle = _read_int("/proc/sys/kernel/sched_rt_runtime_us")
    if throttle is None:
        note = ""
    elif throttle < 0:
        note = ", RT throttling off (-1): a runaway loop can lock a core"
    else:
        note = f", RT throttling: {throttle / 1e4:.0f} % of each second"
    return True, f"SCHED_FIFO priority {priority}{note}"


def set_affinity(cpus: tuple[int, ...]) -> tuple[bool, str]:
    """Pin the process to `cpus`; (applied, message)."""
    allowed = os.sched_getaffinity(0)
    wanted = set(cpus)
    if not wanted <= allowed:
        return False, f"CPUs {sorted(wanted - allowed)} are not in the allowed set " \
                      f"{sorted(allowed)}"
    try:
        os.sched_setaffinity(0, wanted)
    except OSError as exc:
        return False, f"sched_setaffinity failed: {exc}"
    return True, f"pinned to CPUs {sorted(wanted)}"


def lock_memory() -> tuple[bool, str]:
    """mlockall(MCL_CURRENT | MCL_FUTURE); (applied, message)."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name, use_errno=True)
    except OSError as exc:
        return False, f"libc not found: {exc}"
    if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
        errno = ctypes.get_errno()
        soft, _hard = resource.getrlimit(resource.RLIMIT_MEMLOCK)
        return False, (f"mlockall failed: {os.strerror(errno)} (RLIMIT_MEMLOCK "
                       f"{'unlimited' if soft == resource.RLIM_INFINITY else soft} bytes; "
                       f"needs CAP_IPC_LOCK or memlock unlimited in limits.conf)")
    return True, "memory locked (current and future pages)"


def apply_gc_policy(policy: str) -> tuple[bool, str]:
    """Apply one of GC_POLICIES now; (applied, message)."""
    if policy == "default":
        return False, f"CPython default thresholds {gc.get_threshold()}"
    if policy not in GC_POLICIES:
        raise ValueError(f"gc policy: expected one of {GC_POLICIES}, got {policy!r}")
    gc.collect()
    gc.freeze()
    frozen = gc.get_freeze_count()
    _t0, t1, t2 = gc.get_threshold()
    gc.set_threshold(_FREEZE_GEN0_THRESHOLD, t1, t2)
    if policy == "off":
        gc.disable()
        return True, f"froze {frozen} objects, automatic collection disabled"
    return True, f"froze {frozen} objects, gen-0 threshold {_FREEZE_GEN0_THRESHOLD}"


def apply_realtime(request: RealtimeRequest) -> RealtimeReport:
    """Apply everything `request` asks for, in the order affinity, FIFO, memory, GC."""
    applied: dict[str, bool] = {}
    messages: dict[str, str] = {}
    if request.cpus is not None:
        applied["affinity"], messages["affinity"] = set_affinity(request.cpus)
    if request.fifo_priority is not None:
        applied["fifo"], messages["fifo"] = set_fifo(request.fifo_priority)
    if request.lock_memory:
        applied["mlockall"], messages["mlockall"] = lock_memory()
    if request.gc_policy != "default":
        applied["gc"], messages["gc"] = apply_gc_policy(request.gc_policy)
    return RealtimeReport(applied, messages)


def _read_int(path: str) -> int | None:
    try:
        with open(path) as f:
            return int(f.read().strip())
    except (OSError, ValueError):
        return None
