"""The experiment runner's exceptions (all are `SimError`s, hence `Exo4Error`s)."""

from __future__ import annotations

from ..errors import SimError

__all__ = ["ExperimentError", "ResultsExistError", "SchedulerError"]


class ExperimentError(SimError):
    """An experiment cannot be set up or run as asked (bad option, bad composition)."""


class ResultsExistError(ExperimentError, FileExistsError):
    """The results folder exists already: the runner never overwrites results."""


class SchedulerError(ExperimentError):
    """The Dask scheduler given to a sweep cannot be reached."""
