"""The simulated graph as data: which node processes, with which parameters and topics.

`sim_graph(TrialOptions)` is the node set of one trial (plant, drive_io,
support_sensing, planner, current_loop, optionally trial_recorder); `NodeSpec.command`
is a node's command line.  Where the packages' share folders and executables are.
"""

from __future__ import annotations

import json
import math
import shlex
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from exo4_description.params import rig_default, rig_field

from exo4_description import graph, topics
from exo4_description.config import CurrentLoopDefaults, load_rig

from ..errors import SimError
from ..plant_node import DEFAULT_BARRIER

__all__ = ["BringupError", "DEMO_STIFFNESS", "DEMO_TURNS", "Launcher", "NodeSpec",
           "TrialOptions", "console_script", "default_launcher", "installed_launcher",
           "installed_share", "layout_arguments", "package_share", "sim_graph"]

# N/m: rig.yaml's (the paper's reference, Table 2) and a soft support [paper Table 2]
DEMO_STIFFNESS = (rig_default("supports.lower_arm.k_s", 0), 312.0)
DEMO_TURNS = 3.0


class BringupError(SimError):
    """The graph could not be started, did not come up, or failed while running."""


def package_share(package: str) -> Path:
    """The share directory of an exo4 package: ament index, then <prefix>/share, then source."""
    try:
        from ament_index_python.packages import get_package_share_directory
        try:
            return Path(get_package_share_directory(package))
        except Exception:  # noqa: BLE001 - not in the ament index: try the other places
            pass
    except ImportError:
        pass
    candidates = [Path(sys.prefix) / "share" / package]
    try:
        module = __import__(package)
        if module.__file__ is not None:
            candidates.append(Path(module.__file__).resolve().parents[1])
    except ImportError:
        pass
    for candidate in candidates:
        if (candidate / "package.xml").is_file():
            return candidate
    raise BringupError(f"cannot find the share directory of {package} (looked in the ament "
                       f"index and {', '.join(str(c) for c in candidates)})")


def console_script(name: str) -> list[str]:
    """The command of an installed console script (next to this Python, else on PATH)."""
    found = Path(sys.executable).with_name(name)
    if found.exists():
        return [str(found)]
    import shutil
    which = shutil.which(name)
    if which is None:
        raise BringupError(f"executable {name!r} not found next to {sys.executable} or on "
                           f"PATH: is the package installed?")
    return [which]


Launcher = Callable[[str, str], list[str]]


def default_launcher(package: str, executable: str) -> list[str]:
    """The command prefix of a console script of the (editable or pip) installation."""
    return console_script(executable)


def installed_launcher(install_base: Path) -> Launcher:
    """Run the colcon-installed executables install/<pkg>/lib/<pkg>/<exe> of `install_base`
    in a shell that has sourced install/setup.bash (as `ros2 run` would find them)."""
    setup = Path(install_base) / "setup.bash"

    def launch(package: str, executable: str) -> list[str]:
        exe = Path(install_base) / package / "lib" / package / executable
        return ["bash", "-c", f'source {shlex.quote(str(setup))} && exec "$0" "$@"', str(exe)]
    return launch


@dataclass(frozen=True)
class NodeSpec:
    """One node process: its executable, parameters and the topics it uses (relative)."""

    name: str                               # the node's name in the graph
    package: str
    executable: str
    params: Mapping[str, Any] = field(default_factory=dict)
    params_files: tuple[Path, ...] = ()
    subscribes: tuple[str, ...] = ()        # topics it must be subscribed to
    publishes: tuple[str, ...] = ()         # topics it must be publishing
    first_output: str | None = None         # a topic whose first message shows it works

    def command(self, launcher: Launcher, namespace: str) -> list[str]:
        """The full command line."""
        from exo4_description.ros.arguments import format_param
        cmd = launcher(self.package, self.executable) + ["--ros-args", "-r",
                                                         f"__ns:={namespace}"]
        for path in self.params_files:
            cmd += ["--params-file", str(path)]
        for key, value in self.params.items():     # after the files: -p wins
            cmd += ["-p", f"{key}:={format_param(value)}"]
        return cmd


@dataclass(frozen=True)
class TrialOptions:
    """One simulated trial: the plant's trial and stiffness, the controller's settings."""

    label: str = "trial"
    mode: str = "lockstep"                  # lockstep | free_running
    loop: str = "separate"                  # graph.LOOPS: separate | chained (drive_io hosts)
    trial: str = "kuka"
    duration: float = 0.0                   # s, 0 = the trial's own length
    kuka_turns: float = 2.0
    k_s_la: float = rig_field("supports.lower_arm.k_s", 0)  # N/m, every axis, rig.yaml's
    k_hat_s_la: float | None = None         # N/m, the planner's estimate; None = k_s_la
    m_vd: float | None = None               # kg, None = rig.yaml (b_vd follows the ratio)
    compensator: str | None = None          # dob_dltc | sltc | none; None = rig.yaml
    design: str = "arm"                     # arm (rig.yaml defaults) | paper (paper_design)
    seed: int = 0
    noise: bool = True
    perturbation: str = "default"
    record: bool = False
    bag: Path | None = None                 # the bag directory (must not exist)
    lockstep_timeout: float = 2.0           # s wall
    extra: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)  # node -> params

    def __post_init__(self) -> None:
        if self.mode not in ("lockstep", "free_running"):
            raise BringupError(f"mode: expected lockstep or free_running, got {self.mode!r}")
        if self.loop not in graph.LOOPS:
            raise BringupError(f"loop: expected one of {list(graph.LOOPS)}, got {self.loop!r}")
        if not (math.isfinite(self.k_s_la) and self.k_s_la > 0):
            raise BringupError(f"k_s_la: expected > 0 N/m, got {self.k_s_la}")
        if self.record and self.bag is None:
            raise BringupError("record: a bag path is needed")
        if self.design not in CurrentLoopDefaults.DESIGNS:
            raise BringupError(f"design: expected one of {CurrentLoopDefaults.DESIGNS}, "
                               f"got {self.design!r}")

    @property
    def lockstep(self) -> bool:
        return self.mode == "lockstep"

    def metadata(self) -> dict[str, Any]:
        """What the recorder stores as trial metadata."""
        from exo4_description.config import load_rig
        rig = load_rig()
        extra: dict[str, Any] = {}
        if self.trial == "kuka":
            # The KUKA circle the plant plays (analysis: Fig. 15 reference, tracking error).
            from exo4_description.model import ExoModel

            from ..plant_node import make_trial
            from ..trials import CircleMotion
            circle = make_trial("kuka", model=ExoModel(rig), kuka_turns=self.kuka_turns).motion
            if not isinstance(circle, CircleMotion):
                raise BringupError(f"the kuka trial's motion is not a circle: {circle!r}")
            extra["reference_circle"] = {
                "center": [float(v) for v in circle.centre],
                "radius": float(circle.radius), "plane": "xz"}
        return {**extra, "stiffness": self.k_s_la,
                "k_hat_s_la": self.k_s_la if self.k_hat_s_la is None else self.k_hat_s_la,
                "impedance": float(rig.planner.m_vd[0]) if self.m_vd is None else self.m_vd,
                "compensator": (rig.current_loop.mode if self.compensator is None
                                else self.compensator),
                "trial_type": {"kuka": "kuka_circle"}.get(self.trial, self.trial),
                "design": self.design,
                "seed": self.seed, "label": self.label, "mode": self.mode, "loop": self.loop,
                "kuka_turns": self.kuka_turns, "noise": self.noise,
                "perturbation": self.perturbation}


def installed_share(install_base: Path) -> Callable[[str], Path]:
    """The share directories of a colcon install (install/<pkg>/share/<pkg>)."""
    return lambda package: Path(install_base) / package / "share" / package


def layout_arguments(opts: TrialOptions, *, namespace: str) -> dict[str, Any]:
    """The sim layout's launch arguments (exo4_description.graph) for a trial."""
    return {"namespace": namespace, "mode": opts.mode, "trial": opts.trial,
            "duration": float(opts.duration), "kuka_turns": float(opts.kuka_turns),
            "k_s_la": float(opts.k_s_la),
            "compensator": (load_rig().current_loop.mode if opts.compensator is None
                            else opts.compensator),
            "seed": int(opts.seed), "noise": bool(opts.noise), "record": bool(opts.record),
            "bag": "" if opts.bag is None else str(opts.bag)}


def sim_graph(opts: TrialOptions, *,
              share: Callable[[str], Path] = package_share) -> tuple[NodeSpec, ...]:
    """The node set of one simulated trial: exo4_description.graph.sim_layout() (what
    sim.launch.py starts) for the trial's arguments, plus what only bringup sets (the
    planner's own estimate k_hat_s_la and m_vd, the current-loop design, the plant's
    perturbation and lockstep barrier, ~/start instead of autostart, the recorder's
    metadata); `share` finds each package's share directory (for its config/*.yaml)."""
    layout = graph.sim_layout(loop=opts.loop)
    args = layout_arguments(opts, namespace=topics.DEFAULT_NAMESPACE)
    barrier = DEFAULT_BARRIER if opts.lockstep else ()
    k_hat = float(opts.k_s_la if opts.k_hat_s_la is None else opts.k_hat_s_la)
    design = {name: list(v) if isinstance(v, tuple) else v   # ROS arrays: lists
              for name, v in load_rig().current_loop.design(opts.design)}
    if opts.compensator is not None:
        design["mode"] = opts.compensator
    additions: dict[str, dict[str, Any]] = {
        "plant": {"perturbation": opts.perturbation,
                  "lockstep_timeout": float(opts.lockstep_timeout), "autostart": False},
        "planner": {"k_hat_s_la": [k_hat] * 3,
                    **({} if opts.m_vd is None else {"m_vd": [float(opts.m_vd)] * 3})},
        "current_loop": design,
        "trial_recorder": ({"trial_metadata": json.dumps(opts.metadata(), sort_keys=True)}
                           if opts.record else {}),
    }
    given = {name: dict(params) for name, params in opts.extra.items()}
    if opts.loop == "chained":       # the hosted nodes read drive_io's process's parameters
        for name in graph.CHAIN:
            additions["drive_io"] = {**additions.get("drive_io", {}),
                                     **additions.pop(name, {}), **given.pop(name, {})}
    out = []
    for entry in layout.nodes:
        if entry.when is not None and not args[entry.when]:
            continue
        files = tuple(share(f.package).joinpath(*f.path) for f in entry.files)
        for f in files:
            if not f.is_file():
                raise BringupError(f"missing parameter file {f}")
        subscribes = entry.subscribes
        if entry.name == "plant":
            subscribes += tuple(t for t in barrier if t not in subscribes)
        params = {k: graph.resolve(v, args) for k, v in entry.params.items()}
        out.append(NodeSpec(entry.name, entry.package, entry.executable,
                            params={**params, **additions.get(entry.name, {}),
                                    **given.get(entry.name, {})},
                            params_files=files, subscribes=subscribes,
                            publishes=entry.publishes, first_output=entry.first_output))
    unknown = set(given) - {s.name for s in out}
    if unknown:
        raise BringupError(f"parameters given for unknown node(s) {sorted(unknown)}; the "
                           f"graph has {[s.name for s in out]}")
    return tuple(out)
