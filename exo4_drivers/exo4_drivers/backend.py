"""The hardware backend interface of drive_io: raw joint samples in, supervised i_r out.

No rclpy here.  A backend for the real rig implements `HardwareBackend` (start, read,
write, enable/disable, estop_active, fault, after_sample, close) and is added to
`drive_io_node.BACKENDS`.  The contract of each method: docs/design/backend.md.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from exo4_description.config import N_JOINTS

from .errors import BackendError, SampleError
from .trips import Trip

__all__ = ["RawJointSample", "HardwareBackend", "DaqBackend"]

Vec = NDArray[np.float64]


@dataclass(frozen=True)
class RawJointSample:
    """One raw sample: counts (4,), torque-sensor volts (4,) V, stamp in ns; support:
    the support force sensors' volts (6,) V (ua_x..la_z) or None, support_age: periods
    from the support sample to this one (0 = the same instant)."""

    counts: Vec
    volts: Vec
    stamp_ns: int
    support: Vec | None = None
    support_age: int = 0

    def __post_init__(self) -> None:
        if self.counts.shape != (N_JOINTS,) or self.volts.shape != (N_JOINTS,):
            raise SampleError(f"raw joint sample: expected counts and volts of shape "
                              f"({N_JOINTS},), got {self.counts.shape} and {self.volts.shape}")
        if self.support is not None and self.support.shape != (6,):
            raise SampleError(f"raw sample: expected support volts of shape (6,), got "
                              f"{self.support.shape}")


class HardwareBackend(ABC):
    """See docs/design/backend.md for the contract."""

    name: str = "abstract"
    reads_supports: bool = False     # can pair each sample with the supports' volts

    @abstractmethod
    def start(self, on_sample: Callable[[], None], *, supports: bool = False) -> None:
        """Begin acquisition; call on_sample() whenever read() has a new sample (with the
        supports' volts of the same instant when `supports`)."""

    @abstractmethod
    def read(self) -> RawJointSample | None:
        """The newest unread sample, or None."""

    @abstractmethod
    def write(self, i_r: Vec, stamp_ns: int) -> None:
        """Write the supervised current references (4,) V for the sample `stamp_ns`."""

    @abstractmethod
    def enable(self) -> None:
        """Drive enable line(s) on."""

    @abstractmethod
    def disable(self) -> None:
        """Drive enable line(s) off (no torque whatever write() does)."""

    @abstractmethod
    def estop_active(self) -> bool:
        """True while the hardware emergency stop is pressed."""

    def fault(self) -> Trip | None:
        """A named fault found by the backend itself, once; None if none (the default)."""
        return None

    def health(self) -> dict[str, object]:
        """The backend's own figures for drive_io's /diagnostics (none by default)."""
        return {}

    def after_sample(self) -> None:  # noqa: B027 - a hook; most backends need nothing
        """After drive_io's write and publications for a sample: what the backend
        publishes for the observers, off the write's path (nothing by default)."""

    def close(self) -> None:
        """Release the hardware; the default just disables the drives."""
        self.disable()


class DaqBackend(HardwareBackend):
    """Placeholder for the rig's data-acquisition backend: not implemented.

    It refuses to start so that a rig launch never runs on a silent stub; implement the
    contract above for the installed I/O (see exo4_drivers/README.md).
    """

    name = "daq"

    def __init__(self) -> None:
        raise BackendError("backend 'daq' is a placeholder: no data-acquisition backend is "
                           "implemented yet; implement exo4_drivers.backend.HardwareBackend "
                           "for the rig's I/O cards (README, 'Hardware backend')")

    def start(self, on_sample: Callable[[], None], *,
              supports: bool = False) -> None:  # pragma: no cover
        raise BackendError("not implemented")

    def read(self) -> RawJointSample | None:  # pragma: no cover
        raise BackendError("not implemented")

    def write(self, i_r: Vec, stamp_ns: int) -> None:  # pragma: no cover
        raise BackendError("not implemented")

    def enable(self) -> None:  # pragma: no cover
        raise BackendError("not implemented")

    def disable(self) -> None:  # pragma: no cover
        raise BackendError("not implemented")

    def estop_active(self) -> bool:  # pragma: no cover
        raise BackendError("not implemented")
