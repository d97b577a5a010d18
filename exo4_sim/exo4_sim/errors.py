"""The exo4_sim exceptions.  Every error the simulator raises on purpose is a `SimError`."""

from exo4_description.errors import Exo4Error

__all__ = ["SimError", "TrialError"]


class SimError(Exo4Error):
    """The plant simulator was configured or driven in a way it cannot honour."""


class TrialError(SimError):
    """A trial cannot be built: bad parameters, or a motion outside the rig's reach."""
