"""exo4-bringup: the simulated exo4 graph as separate processes, and the main job (`demo`).

A package by role (docs/howto/bringup.md): `spec` (the graph as data), `graph` (`SimGraph`,
the node processes, exo4_description.ros.process, and their monitor), `trial`
(`run_trial`), `cli` (`exo4-bringup`).
"""

from .cli import build_parser, main
from .graph import SimGraph
from .spec import (
    DEMO_STIFFNESS,
    DEMO_TURNS,
    BringupError,
    Launcher,
    NodeSpec,
    TrialOptions,
    default_launcher,
    installed_launcher,
    installed_share,
    layout_arguments,
    package_share,
    sim_graph,
)
from .trial import TrialResult, run_trial

__all__ = ["BringupError", "DEMO_STIFFNESS", "DEMO_TURNS", "Launcher",
           "NodeSpec", "SimGraph", "TrialOptions", "TrialResult", "build_parser",
           "default_launcher", "installed_launcher", "installed_share", "layout_arguments", "main",
           "package_share", "run_trial", "sim_graph"]
