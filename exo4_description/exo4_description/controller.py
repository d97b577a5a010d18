"""The joint-controller interface: a control law that drive_io runs in its own thread.

ros2_control's way, in Python: the hardware node (exo4_drivers' drive_io) reads a sample,
checks it, calls the controller's `update`, checks the command and writes it, all in one
thread and one callback; only then does anything cross a topic.  The controller
package (exo4_control) advertises its law under the entry-point group
`CONTROLLER_GROUP`; drive_io loads it by name with `load_controller_factory`.  The
interface lives here because both sides depend on exo4_description and on nothing of
each other (CONVENTIONS.md: dependencies point one way).

A factory is called once, in drive_io's process, as
``factory(context=..., namespace=..., rig=...)`` and returns the controller.  The
controller may own ROS nodes (its parameters, diagnostics and services stay a node of
its own); it lists them in `nodes`, and the host spins them on its executor, in the
loop thread, so a parameter change and a tick never run at the same time.  A controller
that finds the drives must stop (e.g. its planner reference is stale) raises
`ControllerStop` from `update`; the host latches it as the trip it names, in that tick.
Design and measurements: docs/realtime_loop.md.
"""

from __future__ import annotations

import importlib.metadata
from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from .errors import ConfigError, Exo4Error

__all__ = ["CONTROLLER_GROUP", "REFERENCE_STALE", "ControllerStop", "JointController",
           "ControllerFactory", "available_controllers", "load_controller_factory"]

CONTROLLER_GROUP = "exo4.controllers"
REFERENCE_STALE = "reference_stale"   # the hosted law's planner reference is too old


class ControllerStop(Exo4Error):  # noqa: N818 - a stop the law asks for, not its error
    """Raised by `JointController.update`: stop the drives with the trip `trip`
    (a name without spaces), its `value` in `unit`, and a `detail` for the log."""

    def __init__(self, trip: str, value: float, unit: str = "", detail: str = "") -> None:
        if not trip or any(c.isspace() for c in trip):
            raise ConfigError(f"ControllerStop: a trip name without spaces expected, got "
                              f"{trip!r}")
        super().__init__(f"{trip}: {value:g} {unit} ({detail})")
        self.trip = trip
        self.value = value
        self.unit = unit
        self.detail = detail

Vec = NDArray[np.float64]


@runtime_checkable
class JointController(Protocol):
    """A control law hosted in the drive loop's thread (module docstring)."""

    name: str

    @property
    def nodes(self) -> Sequence[Any]:
        """The rclpy nodes the host must spin on its executor (may be empty)."""
        ...

    def update(self, stamp_ns: int, q: Vec, dq: Vec, tau_L: Vec) -> Vec:
        """(4,) V i_r for the checked sample stamped `stamp_ns`: q rad, dq rad/s,
        tau_L Nm.  May return an internal buffer, valid until the next call.  Raises
        `ControllerStop` when the drives must stop (any other exception is a fault)."""
        ...

    def restart(self) -> None:
        """The drives are (re-)enabled: re-initialise from the next sample."""
        ...

    def publish(self, stamp_ns: int, i_r: Vec) -> None:
        """After the write: the observers' copy of the command (i_r as written)."""
        ...

    def close(self) -> None:
        """Release the nodes (the host has disabled the drives already)."""
        ...


ControllerFactory = Callable[..., JointController]


def available_controllers() -> tuple[str, ...]:
    """Names registered under `CONTROLLER_GROUP` by the installed packages."""
    return tuple(sorted(ep.name for ep in
                        importlib.metadata.entry_points(group=CONTROLLER_GROUP)))


def load_controller_factory(name: str) -> ControllerFactory:
    """The factory registered as `name` in `CONTROLLER_GROUP`; ConfigError if none."""
    found = [ep for ep in importlib.metadata.entry_points(group=CONTROLLER_GROUP)
             if ep.name == name]
    if not found:
        raise ConfigError(f"controller {name!r}: no entry point of that name in group "
                          f"{CONTROLLER_GROUP!r}; installed: {list(available_controllers())} "
                          f"(is exo4_control installed?)")
    factory = found[0].load()
    if not callable(factory):
        raise ConfigError(f"controller {name!r}: entry point {found[0].value} is not callable")
    return factory
