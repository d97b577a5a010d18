"""The controller host of drive_io: the control law called in the drive loop's thread.

With drive_io's `controller` parameter set (e.g. "current_loop"), drive_io loads that
law by name (exo4_description.controller, entry-point group exo4.controllers) and runs,
on every raw sample, in one callback: backend read, sample checks, the law
(`ControllerHost.tick`), the command checks and the backend write; only then are
joint_states and the law's command published for the observers.  No DDS hop lies in
the loop; the separate-process layout (`controller` empty) stays for the lockstep
simulation.

Failures inside the shared thread (docs/safety.md, "The loop in one thread"):

- an exception in the law trips `controller_fault` in the same tick (the drives are
  disabled before the callback returns; the traceback is logged once);
- a law that raises `ControllerStop` (exo4_description.controller) trips the trip it
  names, in the same tick (the hosted current loop's `reference_stale`);
- a law call longer than one period means the drives held the previous command for
  that many periods; held periods are counted, and more than `overrun_periods` in a
  row (one long call or consecutive late ones) trip `controller_overrun`;
- a law that never returns, or the process dying, leaves the drives to their own
  timeouts (the CANopen backend's SYNC/RPDO timeout, or the analog drives' hardware
  watchdog) and the rated hardware stop: nothing in this process can act then.

GC (`freeze_gc`): after start-up the heap (numpy, pinocchio, rclpy: tens of thousands
of objects) is frozen out of the collector and automatic collection is disabled, so
that no collection pass lands inside a tick; the backstop timer collects the young
generations about once a second, between ticks (`collect_young`).
"""

from __future__ import annotations

import gc
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
from exo4_description.controller import ControllerStop, JointController, load_controller_factory
from exo4_description.params import check_fields, from_values, param
from exo4_description.ros.params import ParamValue, number
from numpy.typing import NDArray

from exo4_description.config import RigConfig

from .errors import DriversConfigError
from .supervisor import Supervisor
from .trips import CONTROLLER_FAULT, CONTROLLER_OVERRUN, Trip

__all__ = ["HostSettings", "HostParams", "ControllerHost", "freeze_gc", "frozen_after_start",
           "collect_young"]

Vec = NDArray[np.float64]
_GC_EVERY = 50            # backstop calls (50 Hz) between two young-generation collections



@dataclass(frozen=True)
class HostSettings:
    """drive_io's parameters of the in-thread controller, each declared once."""

    controller: str = param(str, unit="-", default="", description=(
        "control law run in drive_io's own thread on every sample, by its "
        "exo4.controllers entry-point name (current_loop: the rig's layout); empty = none, "
        "commands come on current_command from a separate node (the lockstep simulation)"))
    overrun_periods: int = param(int, unit="control periods", default=3, bounds=(0, 1000),
                                 description="in-thread controller: more than this many "
                                 "periods in a row with the previous command held (law calls "
                                 "longer than t_s, wall clock) trip controller_overrun")

    def __post_init__(self) -> None:
        check_fields(self, DriversConfigError, "drive_io")


@dataclass(frozen=True)
class HostParams:
    """controller name ('' = none), t_s (s), overrun_periods (held periods allowed)."""

    controller: str
    t_s: float
    overrun_periods: int

    @classmethod
    def from_values(cls, values: Mapping[str, ParamValue]) -> HostParams:
        s = from_values(HostSettings, values)
        return cls(controller=s.controller, t_s=number(values, "t_s"),
                   overrun_periods=s.overrun_periods)


class ControllerHost:
    """Calls a `JointController` once per checked sample and guards it (module docstring)."""

    def __init__(self, controller: JointController, params: HostParams, *,
                 log_error: Callable[[str], None],
                 clock_ns: Callable[[], int] = time.perf_counter_ns) -> None:
        """clock_ns: the clock law calls are timed with (tests pass a scripted one)."""
        self.controller = controller
        self._clock = clock_ns
        self.params = params
        self._log_error = log_error
        self._period_ns = int(round(params.t_s * 1e9))
        self.ticks = 0
        self.faults = 0                # law calls that raised
        self.stops = 0                 # law calls that asked for a stop (ControllerStop)
        self.overruns = 0              # law calls longer than one period
        self.held_periods = 0          # periods the drives held the previous command
        self._held_run = 0             # held periods in the current run of overruns
        self.law_ns_max = 0
        self._last_fault = ""
        self._backstops = 0
        self.gc_pause_max = 0.0        # s, longest young-generation collection

    @classmethod
    def for_node(cls, node: Any, params: HostParams, rig: RigConfig,
                 controller: JointController | None) -> ControllerHost | None:
        """drive_io's host: `controller` if given, else the one `params` names, else None.
        A stray current_loop process cannot drive the arm: the hosting drive_io does not
        subscribe to current_command."""
        log = node.get_logger().error
        if controller is not None:
            return cls(controller, params, log_error=log)
        if not params.controller:
            return None
        return cls.load(params, context=node.context, namespace=node.get_namespace(),
                        rig=rig, log_error=log)

    @classmethod
    def load(cls, params: HostParams, *, context: object, namespace: str, rig: RigConfig,
             log_error: Callable[[str], None]) -> ControllerHost:
        """Load `params.controller` through its entry point and wrap it."""
        factory = load_controller_factory(params.controller)
        return cls(factory(context=context, namespace=namespace, rig=rig), params,
                   log_error=log_error)

    def tick(self, k: int, stamp_ns: int, q: Vec, dq: Vec, tau_L: Vec
             ) -> tuple[Vec | None, Trip | None]:
        """(i_r, None) to check and write, or (None, trip) to stop the drives now."""
        t0 = self._clock()
        try:
            i_r = self.controller.update(stamp_ns, q, dq, tau_L)
        except ControllerStop as stop:
            self.stops += 1
            return None, Trip(stop.trip, float(stop.value), stop.unit, sample=k,
                              detail=f"{self.controller.name}: {stop.detail}"[:200])
        except Exception as exc:  # noqa: BLE001 - any failure of the law is a trip
            self.faults += 1
            text = f"{type(exc).__name__}: {exc}"
            if text != self._last_fault:
                self._last_fault = text
                self._log_error(f"controller {self.controller.name} raised at sample {k}:\n"
                                f"{traceback.format_exc()}")
            return None, Trip(CONTROLLER_FAULT, float(self.faults), "calls", sample=k,
                              detail=f"{self.controller.name}: {text}"[:200])
        dt = self._clock() - t0
        self.ticks += 1
        if dt > self.law_ns_max:
            self.law_ns_max = dt
        if dt > self._period_ns:
            held = dt // self._period_ns
            self.overruns += 1
            self.held_periods += held
            self._held_run += held
            if self._held_run > self.params.overrun_periods:
                return None, Trip(CONTROLLER_OVERRUN, float(self._held_run), "periods",
                                  sample=k, detail=f"{self.controller.name} took "
                                  f"{dt / 1e6:.3g} ms; more than "
                                  f"{self.params.overrun_periods} periods held in a row")
        else:
            self._held_run = 0
        return i_r, None

    def update(self, sup: Supervisor, k: int, stamp_ns: int, q: Vec, dq: Vec, tau_L: Vec
               ) -> tuple[Vec | None, Trip | None]:
        """drive_io's call: the law's i_r while `sup` is enabled, else nothing; a fault or
        an overrun latched on `sup` comes back as the trip to stop on."""
        if not sup.enabled:
            return None, None
        i_r, fault = self.tick(k, stamp_ns, q, dq, tau_L)
        if fault is not None:
            return None, sup.trip if sup.trip_now(fault) else None
        return i_r, None

    def restart(self) -> None:
        """The drives were enabled: the law re-initialises at the next sample."""
        self._held_run = 0
        self.controller.restart()

    def publish(self, stamp_ns: int, i_r: Vec) -> None:
        self.controller.publish(stamp_ns, i_r)

    def between_ticks(self) -> None:
        """From the 50 Hz backstop timer: collect the young generations every second."""
        self._backstops += 1
        if self._backstops % _GC_EVERY == 0 and not gc.isenabled():
            self.gc_pause_max = max(self.gc_pause_max, collect_young())

    def health(self) -> dict[str, object]:
        return {"controller": self.controller.name, "controller_ticks": self.ticks,
                "controller_faults": self.faults, "controller_stops": self.stops,
                "controller_overruns": self.overruns,
                "controller_held_periods": self.held_periods,
                "controller_max_ms": self.law_ns_max / 1e6,
                "overrun_periods": self.params.overrun_periods,
                "gc_pause_max_ms": 1e3 * self.gc_pause_max}

    def close(self) -> None:
        self.controller.close()


def freeze_gc() -> int:
    """Collect, freeze the surviving heap and disable automatic GC; objects frozen."""
    gc.collect()
    gc.freeze()
    gc.disable()
    return gc.get_freeze_count()


N = TypeVar("N")


def frozen_after_start(node: N) -> N:
    """`node` once built; freeze the GC if it hosts a controller (the executable's main:
    start-up is over, so no collection pass lands in a tick)."""
    if getattr(node, "hosted_nodes", ()):
        freeze_gc()
    return node


def collect_young() -> float:
    """Collect generations 0 and 1 (between ticks); the pause in s."""
    t0 = time.perf_counter()
    gc.collect(1)
    return time.perf_counter() - t0


