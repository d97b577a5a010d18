"""The chain host of drive_io: the chained controllers called in the drive loop's thread.

Per checked sample, in one callback: backend read, sample checks, `ChainHost.tick` (each
controller's update in order), the command checks and the write; then each controller
publishes.  A chain whose inputs are not all provided is refused at configure.  Failure
handling in the shared thread: docs/design/loop_host.md and docs/design/safety.md.
"""

from __future__ import annotations

import gc
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
from exo4_description.controller import (
    SUPPORT_STATE,
    ChainableController,
    ControllerStop,
    chain_values,
    check_chain,
    load_controller_factory,
)
from exo4_description.params import ANY_LENGTH, check_fields, from_values, param
from exo4_description.ros.params import ParamValue, number
from numpy.typing import NDArray

from exo4_description.config import RigConfig

from .errors import DriversConfigError
from .supervisor import Supervisor
from .trips import CONTROLLER_FAULT, CONTROLLER_OVERRUN, Trip

__all__ = ["HostSettings", "HostParams", "ChainHost", "freeze_gc", "frozen_after_start",
           "collect_young"]

Vec = NDArray[np.float64]
_GC_EVERY = 50            # backstop calls (50 Hz) between two young-generation collections


@dataclass(frozen=True)
class HostSettings:
    """drive_io's parameters of the controller chain, each declared once."""

    controllers: tuple[str, ...] = param(str, ANY_LENGTH, unit="-", default=(), description=(
        "chained controllers run in this order in drive_io's own thread on every sample, "
        "by their exo4.controllers entry-point names (the rig: support_sensing, planner, "
        "current_loop); empty = none: commands come on current_command from separate "
        "nodes (the lockstep simulation)"))
    overrun_periods: int = param(int, unit="control periods", default=3, bounds=(0, 1000),
                                 description="more than this many periods in a row with "
                                 "the previous command held (chain ticks longer than t_s, "
                                 "wall clock) trip controller_overrun")

    observer_every: int = param(int, unit="samples", default=1, bounds=(1, 1000),
                                description="the chained controllers publish their "
                                "outputs (the support forces, joint_reference, "
                                "human_position_estimate, current_command) on the first "
                                "sample and every n-th after it; 1 = every sample, which "
                                "the KUKA trial bags need; joint_states and "
                                "hw/drive_command stay at every sample")

    def __post_init__(self) -> None:
        check_fields(self, DriversConfigError, "drive_io")


@dataclass(frozen=True)
class HostParams:
    """controllers (names, in order; () = none), t_s (s), overrun_periods, observer_every."""

    controllers: tuple[str, ...]
    t_s: float
    overrun_periods: int
    observer_every: int

    @classmethod
    def from_values(cls, values: Mapping[str, ParamValue]) -> HostParams:
        s = from_values(HostSettings, values)
        return cls(controllers=s.controllers, t_s=number(values, "t_s"),
                   overrun_periods=s.overrun_periods, observer_every=s.observer_every)


class ChainHost:
    """Runs a checked chain of `ChainableController`s once per sample (docs/design/loop_host.md)."""

    def __init__(self, controllers: Sequence[ChainableController], params: HostParams, *,
                 provided: Sequence[str], log_error: Callable[[str], None],
                 clock_ns: Callable[[], int] = time.perf_counter_ns,
                 deadlines: bool = True) -> None:
        """provided: the values drive_io fills before each tick (HOST_STATE, and
        SUPPORT_STATE when its backend reads the supports); clock_ns: the clock ticks are
        timed with (tests pass a scripted one); deadlines: False in lockstep, where the
        plant waits for the answer and a long tick holds nothing.  ConfigError if the
        chain does not fit."""
        self.controllers = tuple(controllers)
        self.names = tuple(c.name for c in self.controllers)
        self.chained = check_chain(provided, [(c.name, c.interfaces)
                                              for c in self.controllers])
        self.values = chain_values()
        for c, chained in zip(self.controllers, self.chained, strict=True):
            c.configure(self.values, chained=chained)
        # How many lead controllers need no joint value (run on a refused joint sample).
        self._without_joints = next((i for i, c in enumerate(self.controllers)
                                     if not set(c.interfaces.state) <= set(SUPPORT_STATE)),
                                    len(self.controllers))
        self._i_r = self.values["i_r"]
        self._limited = self.values["limited"]
        self._changed = np.zeros(4, dtype=np.bool_)
        self._sign = np.zeros(4)
        self._clock = clock_ns
        self.params = params
        self._log_error = log_error
        self._period_ns = int(round(params.t_s * 1e9))
        self._deadlines = deadlines
        self.ticks = 0
        self.faults = 0                # ticks in which a controller raised
        self.stops = 0                 # ticks in which a controller asked for a stop
        self.overruns = 0              # ticks longer than one period
        self.held_periods = 0          # periods the drives held the previous command
        self._held_run = 0             # held periods in the current run of overruns
        self.tick_ns_max = 0
        self._done = 0                 # controllers that updated in the last tick
        self._publish_calls = 0        # publish() calls, for observer_every
        self._last_fault = ""
        self._backstops = 0
        self.gc_pause_max = 0.0        # s, longest young-generation collection

    @property
    def nodes(self) -> tuple[Any, ...]:
        """Every hosted controller's nodes, for the host's executor."""
        return tuple(n for c in self.controllers for n in c.nodes)

    @classmethod
    def load(cls, params: HostParams, *, context: object, namespace: str, rig: RigConfig,
             provided: Sequence[str], log_error: Callable[[str], None],
             deadlines: bool = True) -> ChainHost:
        """Load `params.controllers` through their entry points and check the chain; the
        nodes built so far are closed when one fails to load or the chain does not fit."""
        built: list[ChainableController] = []
        try:
            for name in params.controllers:
                built.append(load_controller_factory(name)(context=context,
                                                           namespace=namespace, rig=rig))
            return cls(built, params, provided=provided, log_error=log_error,
                       deadlines=deadlines)
        except BaseException:
            for c in built:
                c.close()
            raise

    def tick(self, k: int, stamp_ns: int, *, driving: bool = True, joints: bool = True
             ) -> tuple[Vec | None, Trip | None]:
        """Run the chain on the values drive_io filled: (i_r, None) to check and write,
        or (None, trip) to stop the drives now.  driving: the drives run on this tick's
        command (a late tick while they are off holds nothing: not an overrun).
        joints False: the joint sample was refused; only the lead controllers that read
        no joint value run (support sensing), and there is no i_r."""
        t0 = self._clock()
        stop: tuple[str, ControllerStop] | None = None
        self._done = 0
        for c in self.controllers if joints else self.controllers[:self._without_joints]:
            try:
                c.update(stamp_ns)
            except ControllerStop as asked:
                stop = stop or (c.name, asked)        # its outputs are written: go on
            except Exception as exc:  # noqa: BLE001 - any failure of a controller is a trip
                self.faults += 1
                text = f"{type(exc).__name__}: {exc}"
                if text != self._last_fault:
                    self._last_fault = text
                    self._log_error(f"controller {c.name} raised at sample {k}:\n"
                                    f"{traceback.format_exc()}")
                return None, Trip(CONTROLLER_FAULT, float(self.faults), "calls", sample=k,
                                  detail=f"{c.name}: {text}"[:200])
            self._done += 1
        dt = self._clock() - t0
        self.ticks += 1
        if dt > self.tick_ns_max:
            self.tick_ns_max = dt
        if stop is not None:
            self.stops += 1
            who, why = stop
            return None, Trip(why.trip, float(why.value), why.unit, sample=k,
                              detail=f"{who}: {why.detail}"[:200])
        if dt > self._period_ns and self._deadlines and driving:
            held = dt // self._period_ns
            self.overruns += 1
            self.held_periods += held
            self._held_run += held
            if self._held_run > self.params.overrun_periods:
                return None, Trip(CONTROLLER_OVERRUN, float(self._held_run), "periods",
                                  sample=k, detail=f"chain {list(self.names)} took "
                                  f"{dt / 1e6:.3g} ms; more than "
                                  f"{self.params.overrun_periods} periods held in a row")
        else:
            self._held_run = 0
        return (self._i_r if joints else None), None

    def update(self, sup: Supervisor, k: int, stamp_ns: int, *, joints: bool = True
               ) -> tuple[Vec | None, Trip | None]:
        """drive_io's call, on every sample whatever the drives' state: the chain's i_r
        while `sup` is enabled, else None; a fault, stop or overrun latched on `sup`
        comes back as the trip to stop on (joints: as in `tick`)."""
        i_r, fault = self.tick(k, stamp_ns, driving=sup.enabled and joints, joints=joints)
        if fault is not None:
            return None, sup.trip if sup.trip_now(fault) else None
        return (i_r if sup.enabled else None), None

    def written(self, out: Vec) -> None:
        """After the write of a tick with joints: where `out` (4,) V, the command written
        (zero when none was), differs from the chain's i_r, the joint counts as limited
        in i_r's direction (`limited`, the planner's realizable reference)."""
        np.not_equal(out, self._i_r, out=self._changed)
        np.sign(self._i_r, out=self._sign)
        np.copyto(self._limited, self._sign, where=self._changed)

    def activate(self) -> None:
        """The drives were enabled: every controller restarts from the next sample."""
        self._held_run = 0
        for c in self.controllers:
            c.activate()

    def deactivate(self) -> None:
        for c in self.controllers:
            c.deactivate()

    def publish(self, stamp_ns: int) -> None:
        """After the write: the outputs of the controllers that updated in this tick, on
        every observer_every-th call."""
        self._publish_calls += 1
        if (self._publish_calls - 1) % self.params.observer_every:
            return
        for c in self.controllers[:self._done]:
            c.publish(stamp_ns)

    def between_ticks(self) -> None:
        """From the 50 Hz backstop timer: collect the young generations every second."""
        self._backstops += 1
        if self._backstops % _GC_EVERY == 0 and not gc.isenabled():
            self.gc_pause_max = max(self.gc_pause_max, collect_young())

    def health(self) -> dict[str, object]:
        return {"controllers": list(self.names),
                "chained": [n for n, c in zip(self.names, self.chained, strict=True) if c],
                "controller_ticks": self.ticks,
                "controller_faults": self.faults, "controller_stops": self.stops,
                "controller_overruns": self.overruns,
                "controller_held_periods": self.held_periods,
                "controller_max_ms": self.tick_ns_max / 1e6,
                "overrun_periods": self.params.overrun_periods,
                "gc_pause_max_ms": 1e3 * self.gc_pause_max}

    def close(self) -> None:
        for c in self.controllers:
            c.close()


def freeze_gc() -> int:
    """Collect, freeze the surviving heap and disable automatic GC; objects frozen."""
    gc.collect()
    gc.freeze()
    gc.disable()
    return gc.get_freeze_count()


N = TypeVar("N")


def frozen_after_start(node: N) -> N:
    """`node` once built; freeze the GC if it hosts controllers (the executable's main:
    start-up is over, so no collection pass lands in a tick)."""
    if getattr(node, "hosted_nodes", ()):
        freeze_gc()
    return node


def collect_young() -> float:
    """Collect generations 0 and 1 (between ticks); the pause in s."""
    t0 = time.perf_counter()
    gc.collect(1)
    return time.perf_counter() - t0


