"""The experiments' common parts: the sweeps, Options, Report, Experiment and the
helpers every report uses (flags, the run table, the JSON of the runs)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...profiles import PROFILES
from ...trials import START_POSES
from .. import plots
from ..errors import ExperimentError
from ..runs import RunResult, RunSpec, check_imperfections, check_step_deg, nominal_rig

Vec = NDArray[np.float64]
Results = Mapping[RunSpec, RunResult]
_Pairs = tuple[tuple[str, Any], ...]
IMPEDANCE_TOLERANCE = 0.05   # |z_app| may exceed k_s_la by 5 % before it is called an excess
MODES = ("dob_dltc", "sltc", "none")


@dataclass(frozen=True)
class Sweeps:
    """The swept values and trial lengths (FULL for the figures, QUICK for tests)."""

    k_s_la: tuple[float, ...]        # N/m, Figs. 7, 10, 11
    m_vd: tuple[float, ...]          # kg, Figs. 7, 8
    k_s_ua: tuple[float, ...]        # N/m, Fig. 8
    k_f: tuple[float, ...]           # Fig. 9
    k_s_ua_fig9: tuple[float, ...]   # N/m, Fig. 9's lines
    kuka_k_s: tuple[float, ...]      # N/m, Table 2 (the first is the 1245 N/m reference)
    kuka_m_vd: tuple[float, ...]     # kg
    imp_k_s: tuple[float, ...]       # N/m
    imp_frequency: tuple[float, ...]  # Hz
    imp_axes: tuple[int, ...]        # base axes excited
    step_duration: float             # s
    t_step: float                    # s
    kuka_turns: float
    kuka_ramp: float                 # s
    circle_turns: float
    circle_ramp: float               # s


# rig-literals: begin. The paper's sweep points (Figs. 7-9, Table 2), not rig defaults.
FULL = Sweeps(k_s_la=(150.0, 312.0, 620.0, 1245.0, 2490.0, 4980.0),
              m_vd=(0.25, 0.5, 1.0, 2.0), k_s_ua=(150.0, 312.0, 620.0, 1245.0, 2490.0, 4980.0),
              k_f=(0.0, 0.5, 1.0, 2.0, 4.0), k_s_ua_fig9=(312.0, 620.0, 1245.0, 2490.0),
              kuka_k_s=(1245.0, 620.0, 312.0, 150.0), kuka_m_vd=(0.5, 1.0),
              imp_k_s=(1245.0, 312.0), imp_frequency=(0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0),
              imp_axes=(0, 1, 2), step_duration=3.0, t_step=0.5, kuka_turns=2.0,
              kuka_ramp=1.0, circle_turns=2.0, circle_ramp=1.0)
QUICK = Sweeps(k_s_la=(312.0, 1245.0), m_vd=(0.5, 2.0), k_s_ua=(312.0, 1245.0),
               k_f=(0.0, 2.0), k_s_ua_fig9=(312.0, 1245.0), kuka_k_s=(1245.0, 312.0),
               kuka_m_vd=(0.5,), imp_k_s=(1245.0,), imp_frequency=(0.5, 5.0), imp_axes=(0,),
               step_duration=3.0, t_step=0.3, kuka_turns=0.25, kuka_ramp=0.5,
               circle_turns=0.25, circle_ramp=0.5)
# rig-literals: end


@dataclass(frozen=True)
class Options:
    """What the command line sets for every experiment.

    noise / supervise: "default" (the experiment's own, docs/design/catalogue.md), "on", "off".
    profile: "default" (the experiment's own: paper for Section 5, rig otherwise), "rig",
    "paper"; perturbation: "profile" (the profile's), "default", "nominal".
    mode: the current-loop mode of the experiments that do not sweep it (default: rig.yaml).
    step_joint: the human joint of the Section 5 step (-1: all four together, the default);
    step_deg: its amplitude (the paper's 20 deg by default); rise: its Hann-velocity rise
    in s; start: its start pose (trials.START_POSES).
    planner / current_loop: (name, value) overrides of the controller parameters.
    joint_loop: run the joint-level loop at rig.yaml joint_loop.t_s with its omega_c (the
    real-time target's rate; the planner stays at control.t_s), not at control.t_s as
    the ROS graph does.  About ten times the compute.
    """

    quick: bool = False
    seed: int = 0
    noise: str = "default"
    supervise: str = "default"
    perturbation: str = "profile"
    profile: str = "default"
    imperfections: tuple[str, ...] = ()
    mode: str | None = None
    step_joint: int = -1
    step_deg: float = RunSpec.step_deg
    rise: float = RunSpec.rise           # s, the step's rise
    start: str = RunSpec.start           # the step's start pose (trials.START_POSES)
    planner: _Pairs = ()
    current_loop: _Pairs = ()
    joint_loop: bool = False

    def __post_init__(self) -> None:
        if self.step_joint not in (-1, 0, 1, 2, 3):
            raise ExperimentError(f"--step-joint: expected -1 (all) or 0..3, got "
                                  f"{self.step_joint}")
        check_step_deg(self.step_deg, "--step-deg")
        if not self.rise >= RunSpec.rise:
            raise ExperimentError(f"--rise: expected >= {RunSpec.rise} s (the text's 5 Hz), got "
                                  f"{self.rise}")
        if self.start not in START_POSES:
            raise ExperimentError(f"--start: expected one of {START_POSES}, got {self.start!r}")
        swept = {"m_vd", "b_vd", "k_hat_s_la", "k_f"} & {name for name, _ in self.planner}
        if swept:
            raise ExperimentError(f"planner overrides {sorted(swept)}: these are set per run "
                                  "(m_vd, b_vd = 40 m_vd, K_hat_s_la = k_s_la, k_f) by the "
                                  "experiments")
        for name in ("noise", "supervise"):
            if getattr(self, name) not in ("default", "on", "off"):
                raise ExperimentError(f"--{name}: expected default, on or off, got "
                                      f"{getattr(self, name)!r}")
        check_imperfections(self.imperfections, "--imperfections")
        if self.profile not in ("default", *PROFILES):
            raise ExperimentError(f"--profile: expected default or one of {PROFILES}, got "
                                  f"{self.profile!r}")
        if self.mode is not None and self.mode not in MODES:
            raise ExperimentError(f"--mode: expected one of {MODES}, got {self.mode!r}")

    @property
    def sweeps(self) -> Sweeps:
        return QUICK if self.quick else FULL

    def common(self, *, noise: bool, supervise: bool, profile: str = "rig") -> dict[str, Any]:
        """RunSpec fields shared by an experiment's runs, with its defaults."""
        def pick(choice: str, default: bool) -> bool:
            return default if choice == "default" else choice == "on"
        rig = nominal_rig()
        return {"seed": self.seed, "noise": pick(self.noise, noise),
                "k_s_la": float(rig.lower_arm.k_s[0]), "k_s_ua": float(rig.upper_arm.k_s[0]),
                "m_vd": float(rig.planner.m_vd[0]), "k_f": float(rig.planner.k_f[0]),
                "supervise": pick(self.supervise, supervise), "perturbation": self.perturbation,
                "profile": profile if self.profile == "default" else self.profile,
                "imperfections": tuple(self.imperfections),
                "mode": self.mode or nominal_rig().current_loop.mode,
                "planner": self.planner, "current_loop": self.current_loop_pairs(),
                "joint_t_s": rig.joint_loop.t_s if self.joint_loop else 0.0}

    def current_loop_pairs(self) -> _Pairs:
        """The current-loop overrides; with joint_loop, omega_c defaults to joint_loop's."""
        if not self.joint_loop or any(name == "omega_c" for name, _ in self.current_loop):
            return self.current_loop
        return (("omega_c", nominal_rig().joint_loop.omega_c), *self.current_loop)


@dataclass
class Report:
    """An experiment's outcome: a table (header, rows), JSON-ready data, files written."""

    name: str
    title: str
    header: tuple[str, ...]
    rows: list[tuple[Any, ...]]
    data: dict[str, Any]
    files: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Experiment:
    """A named reproduction: its runs and its report."""

    name: str
    title: str
    specs: Callable[[Options], list[RunSpec]]
    report: Callable[[Results, Options, Path], Report]


# -- helpers --------------------------------------------------------------------------
def _flags(s: Mapping[str, Any]) -> str:
    out = []
    if s["sat_fraction"] > 0:
        out.append(f"SAT{100 * s['sat_fraction']:.0f}%")
    if s["hit_stop_la"] or s["hit_stop_ua"]:
        out.append("STOP")
    if s.get("settled") is False:
        out.append("OSC")
    if s["trips"]:
        out.append("TRIP")
    return " ".join(out) or "ok"


def _flagged(s: Mapping[str, Any]) -> bool:
    return _flags(s) != "ok"


def _status(s: Mapping[str, Any]) -> str:
    """plots.STATUSES: unstable (not settled, hard stop, trip), saturated (on the way, but
    settled), ok."""
    if s["hit_stop_la"] or s["hit_stop_ua"] or s["trips"] or s.get("settled") is False:
        return plots.UNSTABLE
    return plots.SATURATED if s["sat_fraction"] > 0 else plots.OK


def _get(results: Results, spec: RunSpec) -> RunResult:
    try:
        return results[spec]
    except KeyError:
        raise ExperimentError(f"no result for run {spec.describe()}") from None


def _step(o: Options, **kw: Any) -> RunSpec:
    sw = o.sweeps
    base = o.common(noise=False, supervise=False, profile="paper")
    base.update(kw)
    return RunSpec(kind="step", duration=sw.step_duration, t_step=sw.t_step,
                   step_joint=o.step_joint, step_deg=o.step_deg, rise=o.rise, start=o.start,
                   **base)


def _run_row(r: RunResult, *first: Any) -> tuple[Any, ...]:
    s = r.summary
    return (*first, s["f_la_peak"], s["f_la_rms"], s["f_ua_peak"], s["f_ua_rms"],
            100 * s["sat_fraction"], 1e3 * s["defl_la_peak"], 1e3 * s["defl_ua_peak"], _flags(s))


_RUN_COLS = ("peak|f_la| N", "rms|f_la| N", "peak|f_ua| N", "rms|f_ua| N", "sat %",
             "defl_la mm", "defl_ua mm", "flags")
# flags: SATn% = share of ticks at 10 V, STOP = into a hard stop, OSC = not settled at the
# end (saturating or moving over the last runs.TAIL s), TRIP = a supervisor trip.


def _runs_json(results: Sequence[RunResult]) -> list[dict[str, Any]]:
    return [{"spec": r.spec.as_dict(), "summary": r.summary, "wall_s": r.wall_s}
            for r in results]
