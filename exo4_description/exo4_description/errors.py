"""The exo4 exception hierarchy.  Every package raises subclasses of Exo4Error."""

__all__ = ["Exo4Error", "ConfigError", "InputError"]


class Exo4Error(Exception):
    """Base class of every error raised on purpose by exo4."""


class ConfigError(Exo4Error):
    """A configuration file or parameter set is missing, malformed or out of range."""


class InputError(Exo4Error, ValueError):
    """An array given to a core has the wrong shape or holds non-finite values."""
