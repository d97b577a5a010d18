"""The experiment runner: the paper's simulation studies, reproduced in one process.

The pure cores the ROS nodes wrap (the plant, the drivers' conversions and supervisor,
the current loop and the planner) composed tick for tick in the order of the lockstep
graph (`ClosedLoop`), the runs of each figure (`catalogue`), parallel sweeps (`sweep`)
and the `exo4-experiment` console entry point (`cli`).
"""

from .cache import ResultCache, run_key
from .catalogue import EXPERIMENTS, FULL, NAMES, QUICK, Experiment, Options, Report, Sweeps
from .closed_loop import ClosedLoop, CurrentLoopLike, PlannerLike, Recording, ticks_for
from .driver_chain import DriverChain, DriverSettings, JointSample
from .errors import ExperimentError, ResultsExistError, SchedulerError
from .excitation import SineMotion
from .impedance import amplitude_for, apparent_impedance, ideal_impedance, series_with_support
from .reference import (
    JointReference,
    JointReferencePlayer,
    ReferenceOutput,
    circle_joint_reference,
)
from .results import results_dir
from .runs import RunResult, RunSpec, build_loop, execute, fit_fundamental
from .sweep import SweepStats, connect, run_specs

__all__ = [
    "ClosedLoop", "Recording", "PlannerLike", "CurrentLoopLike", "ticks_for",
    "DriverChain", "DriverSettings", "JointSample",
    "JointReference", "JointReferencePlayer", "ReferenceOutput", "circle_joint_reference",
    "SineMotion", "apparent_impedance", "ideal_impedance", "series_with_support",
    "amplitude_for", "RunSpec", "RunResult", "execute", "build_loop", "fit_fundamental",
    "run_specs", "results_dir", "Options", "Sweeps", "FULL", "QUICK", "Report",
    "Experiment", "EXPERIMENTS", "NAMES", "ExperimentError", "ResultsExistError",
    "SchedulerError", "ResultCache", "run_key", "SweepStats", "connect",
]
