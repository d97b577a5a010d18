"""The exo4_drivers exception hierarchy (all are `Exo4Error`s)."""

from __future__ import annotations

from exo4_description.errors import ConfigError, Exo4Error, InputError

__all__ = ["DriversError", "DriversConfigError", "SampleError", "BackendError"]


class DriversError(Exo4Error):
    """Base class of every error raised on purpose by exo4_drivers."""


class DriversConfigError(DriversError, ConfigError):
    """A driver parameter (calibration, limit, filter, watchdog) is malformed or out of range."""


class SampleError(DriversError, InputError):
    """A raw sample has the wrong shape, or its time does not advance."""


class BackendError(DriversError):
    """The hardware backend cannot be created or does not answer."""
