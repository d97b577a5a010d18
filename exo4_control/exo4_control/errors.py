"""The exo4_control exception hierarchy (all are `Exo4Error`s)."""

from __future__ import annotations

from exo4_description.errors import Exo4Error

__all__ = ["ControlError", "ParameterError", "ControlInputError"]


class ControlError(Exo4Error):
    """Base class of every error raised on purpose by exo4_control."""


class ParameterError(ControlError):
    """A control parameter is missing, non-finite, of the wrong length or out of range."""


class ControlInputError(ControlError, ValueError):
    """An array given to a control core has the wrong shape (non-finite values never raise)."""
