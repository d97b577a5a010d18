"""Chainable controllers: control laws that drive_io runs, in order, in its own thread.

ros2_control's chained controllers, in Python (docs/design/chained-loop.md).  drive_io
hosts an ordered chain (its `controllers` parameter); on every checked sample it fills
the state values, calls each controller's `update` in turn, writes the last one's `i_r`
and only then lets each controller publish its outputs for the observers.  Controllers
exchange named values (`CHAIN_VALUES`) in pre-allocated arrays, so one tick moves no
message and allocates nothing.  A controller is advertised under the entry-point group
`CONTROLLER_GROUP`; its factory is called as ``factory(context=..., namespace=...,
rig=...)`` in drive_io's process.  The interface lives here because exo4_drivers and
exo4_control both depend on exo4_description and on nothing of each other.
"""

from __future__ import annotations

import importlib.metadata
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from .errors import ConfigError, Exo4Error

__all__ = ["CHAIN_VALUES", "CONTROLLER_GROUP", "HOST_STATE", "REFERENCE_STALE",
           "SUPPORT_STATE", "ChainableController", "ControllerFactory", "ControllerStop",
           "HostedNode",
           "Interfaces", "available_controllers", "chain_values", "check_chain",
           "load_controller_factory"]

CONTROLLER_GROUP = "exo4.controllers"
REFERENCE_STALE = "reference_stale"   # the hosted law's planner reference is too old

# The values a chain exchanges: name -> length (SI units, the paper's names).
CHAIN_VALUES: Mapping[str, int] = {
    "q": 4, "dq": 4, "tau_L": 4,          # rad, rad/s, Nm: drive_io's encoders and sensors
    "v_s": 6,                             # V, support force sensors ua_x..la_z (backend)
    "support_age": 1,                     # periods from the support sample to the joint one
    "f_h_ua": 3, "f_h_la": 3,             # N on the human, support frames (support_sensing)
    "q_r": 4, "dq_r": 4, "ddq_r": 4,      # rad, rad/s, rad/s^2 (planner, eq. 24)
    "x_hat_h_la": 3,                      # m in base (planner, eq. 22)
    "i_r": 4,                             # V, the drives' current references (current loop)
    "limited": 4,                         # -1/0/+1 per joint: the direction the last command
                                          # was limited in (the current loop's saturation,
                                          # and drive_io's supervision after the write)
}
HOST_STATE = ("q", "dq", "tau_L")         # what drive_io provides from every joint sample
SUPPORT_STATE = ("v_s", "support_age")    # what a backend that reads the supports adds

Vec = NDArray[np.float64]


class ControllerStop(Exo4Error):  # noqa: N818 - a stop the law asks for, not its error
    """Raised by `update` once the controller has written its outputs: stop the drives
    with the trip `trip` (a name without spaces), its `value` in `unit`, and a `detail`."""

    def __init__(self, trip: str, value: float, unit: str = "", detail: str = "") -> None:
        if not trip or any(c.isspace() for c in trip):
            raise ConfigError(f"ControllerStop: a trip name without spaces expected, got "
                              f"{trip!r}")
        super().__init__(f"{trip}: {value:g} {unit} ({detail})")
        self.trip = trip
        self.value = value
        self.unit = unit
        self.detail = detail


@dataclass(frozen=True)
class Interfaces:
    """The values a controller reads and provides (names of `CHAIN_VALUES`).

    state: read every tick, from the host or an earlier controller (required).
    reference: the controller before it provides them (chained mode: its topic inputs
    are off), or none of them are provided and it reads its own topics.
    feedback: read as the previous tick left them, from the host or any controller of
    the chain (required; e.g. the planner's `limited`, written after the current loop).
    """

    state: tuple[str, ...] = ()
    reference: tuple[str, ...] = ()
    provides: tuple[str, ...] = ()
    feedback: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        unknown = [n for n in (*self.state, *self.reference, *self.provides, *self.feedback)
                   if n not in CHAIN_VALUES]
        if unknown:
            raise ConfigError(f"Interfaces: unknown values {unknown}; known: "
                              f"{list(CHAIN_VALUES)}")


@runtime_checkable
class ChainableController(Protocol):
    """A controller hosted in drive_io's chain (module docstring)."""

    name: str
    interfaces: Interfaces

    @property
    def nodes(self) -> Sequence[Any]:
        """The rclpy nodes the host spins on its executor, between two ticks."""
        ...

    def configure(self, values: Mapping[str, Vec], *, chained: bool) -> None:
        """Bind the chain's arrays; chained: take `interfaces.reference` from `values`
        and switch the topic inputs for them off."""
        ...

    def activate(self) -> None:
        """The drives are (re-)enabled: restart from the next measured state (soft start)."""
        ...

    def deactivate(self) -> None:
        """The drives were stopped or disabled."""
        ...

    def update(self, stamp_ns: int) -> None:
        """One tick: read `values`, write what it provides.  Raises `ControllerStop` (after
        writing) when the drives must stop; any other exception is a fault."""
        ...

    def publish(self, stamp_ns: int) -> None:
        """After the drives' write: the outputs of this tick on the controller's topics."""
        ...

    def close(self) -> None:
        """Release the nodes (the host has disabled the drives already)."""
        ...


class HostedNode:
    """The part every controller around one hosted rclpy node shares: `nodes`, a
    restart on `activate` (the node's `request_reset`), nothing to do on `deactivate`
    (the next activation re-initialises), `close` destroys the node."""

    def __init__(self, node: Any) -> None:
        self.node = node

    @property
    def nodes(self) -> Sequence[Any]:
        return (self.node,)

    def activate(self) -> None:
        self.node.request_reset()

    def deactivate(self) -> None:
        """Nothing: the next activation restarts from the measured state."""

    def close(self) -> None:
        self.node.destroy_node()


ControllerFactory = Callable[..., ChainableController]


def chain_values() -> dict[str, Vec]:
    """A fresh set of the chain's arrays (NaN until written; `limited` 0: none yet)."""
    out = {name: np.full(n, np.nan) for name, n in CHAIN_VALUES.items()}
    out["limited"].fill(0.0)
    return out


def check_chain(provided: Sequence[str], chain: Sequence[tuple[str, Interfaces]]
                ) -> tuple[bool, ...]:
    """Whether each controller of `chain` ((name, interfaces) in order) runs chained;
    ConfigError naming the first value that nothing before its reader provides, or a chain
    whose last controller does not provide i_r."""
    names = [n for n, _ in chain]
    have = set(provided)
    anywhere = have.union(*(itf.provides for _, itf in chain))
    for name, itf in chain:
        absent = [v for v in itf.feedback if v not in anywhere]
        if absent:
            raise ConfigError(f"controller chain {names}: {name} reads {absent[0]!r} of the "
                              f"previous tick, which neither the backend nor any controller "
                              f"of the chain provides")
    chained = []
    for name, itf in chain:
        missing = [v for v in itf.state if v not in have]
        if missing:
            raise ConfigError(f"controller chain {names}: {name} reads {missing[0]!r}, which "
                              f"neither the backend nor an earlier controller provides")
        ref = [v in have for v in itf.reference]
        if any(ref) and not all(ref):
            gone = itf.reference[ref.index(False)]
            raise ConfigError(f"controller chain {names}: {name} reads {gone!r}, which no "
                              f"earlier controller provides (its other references are)")
        chained.append(bool(ref) and all(ref))
        have |= set(itf.provides)
    if chain and "i_r" not in chain[-1][1].provides:
        raise ConfigError(f"controller chain {names}: the last controller, {names[-1]}, "
                          f"does not provide 'i_r', the drives' command")
    return tuple(chained)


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
                          f"(are exo4_drivers and exo4_control installed?)")
    factory = found[0].load()
    if not callable(factory):
        raise ConfigError(f"controller {name!r}: entry point {found[0].value} is not callable")
    return factory
