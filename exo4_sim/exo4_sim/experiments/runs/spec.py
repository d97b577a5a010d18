"""What defines one run: a plain, picklable `RunSpec`, and the `RunResult` it gives.

Kinds: "step" (Section 5), "kuka" (Section 7), "circle" (Fig. 17, open loop), "sine"
(Section 8's z_app(j w)); plant profiles "rig" or "paper" (exo4_sim.profiles).  Each
kind's trial and the summary's definitions: docs/design/runs.md.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from exo4_description.model import ExoModel
from exo4_description.params import rig_field
from numpy.typing import NDArray

from exo4_description.config import RigConfig, load_rig

from ...imperfections import IMPERFECTIONS
from ...profiles import PROFILES, PlantProfile, profile
from ...trials import START_POSES, STEP_AMPLITUDE, STEP_RISE
from ..errors import ExperimentError
from ..excitation import SineMotion

__all__ = ["RunSpec", "RunResult", "KINDS", "TARE_SAMPLES", "DECIMATE", "TAIL", "SETTLED_DQ",
           "check_step_deg", "check_imperfections", "nominal_rig", "nominal_model",
           "spec_profile", "sine_window"]

Vec = NDArray[np.float64]
KINDS = ("step", "kuka", "circle", "sine")
TARE_SAMPLES = 100   # readings averaged by the pre-trial tare (support_sensing tare_window)
DECIMATE = 10        # traces kept for plots: every 10th planner period (100 Hz)
TAIL = 0.3           # s, the end of a run that `settled` looks at
SETTLED_DQ = 0.1     # rad/s: a run has settled when no joint moves faster over TAIL (the
                     # human is still then) and no command saturates there
_Pairs = tuple[tuple[str, Any], ...]


def check_step_deg(deg: float, name: str) -> None:
    """Refuse a Section 5 step amplitude outside 0 < deg <= 45 (ExperimentError naming
    `name`)."""
    if not (math.isfinite(deg) and 0 < deg <= 45):
        raise ExperimentError(f"{name}: expected 0 < deg <= 45, got {deg}")


def check_imperfections(names: tuple[str, ...], name: str) -> None:
    """Refuse names outside exo4_sim.imperfections.IMPERFECTIONS (ExperimentError naming
    `name`)."""
    unknown = sorted(set(names) - set(IMPERFECTIONS))
    if unknown:
        raise ExperimentError(f"{name}: unknown {unknown}; known are {IMPERFECTIONS}")


@dataclass(frozen=True)
class RunSpec:
    """Everything that defines one run, as plain values (hashable, picklable).

    duration: s, 0 = the trial's own.  planner / current_loop: (name, value) overrides
    of PlannerParams / CurrentLoopParams (a scalar planner value applies to every axis).
    supervise: run the supervisor's checks, soft walls and the support-force stops (the
    graph's drive_io / support_sensing defaults); False keeps only the 10 V saturation.
    hold: the plant starts with its amplifiers holding the arm still at the start pose
    (as the rig's drives take over from the locking disks); False starts at zero current.
    joint_t_s: s, the period of the joint-level loop (plant sampling, drivers, current
    loop); 0 = rig.yaml control.t_s, everything at one rate as in the ROS graph.  A
    shorter period (it must divide control.t_s) runs the loop as a real-time target
    would, the planner still at control.t_s (`ClosedLoop` planner_every); the drivers'
    sample-count windows are scaled to keep their length in seconds.
    """

    kind: str
    # Defaults: rig.yaml's (every axis the same).
    k_s_la: float = rig_field("supports.lower_arm.k_s", 0)   # N/m
    k_s_ua: float = rig_field("supports.upper_arm.k_s", 0)   # N/m
    m_vd: float = rig_field("planner.m_vd", 0)               # kg
    k_f: float = rig_field("planner.k_f", 0)                 # force-controller gain, eq. (6)
    mode: str = rig_field("current_loop.mode")               # current-loop mode
    seed: int = 0
    noise: bool = False          # sensor noise (seeded)
    perturbation: str = "profile"  # "profile" (the profile's) | "default" | "nominal"
    profile: str = "rig"         # plant profile, exo4_sim.profiles: "rig" | "paper"
    imperfections: tuple[str, ...] = ()   # exo4_sim.imperfections.IMPERFECTIONS switched on
    supervise: bool = True
    tare: bool = True            # tare the support force sensors before the trial
    hold: bool = True            # start with the drives holding the arm (Plant.reset(hold))
    duration: float = 0.0
    # step
    step_joint: int = -1         # -1: all four human joints; 0..3 one joint
    t_step: float = 0.5          # s
    step_deg: float = math.degrees(STEP_AMPLITUDE)   # deg, the step's amplitude (Sec. 5)
    rise: float = STEP_RISE      # s, the step's Hann-velocity rise (5 Hz main lobe at 0.4 s)
    start: str = "mid"           # the step's start pose, trials.START_POSES
    # kuka / circle
    turns: float = 2.0
    ramp: float = 1.0            # s
    t_start: float = 0.5         # s
    # sine
    axis: int = 0
    frequency: float = 1.0       # Hz
    amplitude: float = 0.005     # m
    settle: float = 0.5          # s after the fade-in before the fit window
    planner: _Pairs = ()
    current_loop: _Pairs = ()
    joint_t_s: float = 0.0       # s, 0 = control.t_s (the ROS graph's single rate)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ExperimentError(f"RunSpec.kind: expected one of {KINDS}, got {self.kind!r}")
        if self.perturbation not in ("profile", "default", "nominal"):
            raise ExperimentError(f"RunSpec.perturbation: expected 'profile', 'default' or "
                                  f"'nominal', got {self.perturbation!r}")
        check_imperfections(self.imperfections, "RunSpec.imperfections")
        if self.profile not in PROFILES:
            raise ExperimentError(f"RunSpec.profile: expected one of {PROFILES}, got "
                                  f"{self.profile!r}")
        for name in ("k_s_la", "k_s_ua", "m_vd"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ExperimentError(f"RunSpec.{name}: expected > 0, got {getattr(self, name)}")
        check_step_deg(self.step_deg, "RunSpec.step_deg")
        if not (math.isfinite(self.rise) and self.rise >= STEP_RISE):
            raise ExperimentError(f"RunSpec.rise: expected >= {STEP_RISE} s (the text's 5 Hz), "
                                  f"got {self.rise}")
        if self.start not in START_POSES:
            raise ExperimentError(f"RunSpec.start: expected one of {START_POSES}, got "
                                  f"{self.start!r}")
        if not (math.isfinite(self.joint_t_s) and self.joint_t_s >= 0):
            raise ExperimentError(f"RunSpec.joint_t_s: expected >= 0 s, got {self.joint_t_s}")

    def planner_every(self, t_s: float) -> int:
        """Joint-loop ticks per planner period t_s (1 when joint_t_s is 0)."""
        if self.joint_t_s == 0.0:
            return 1
        n = int(round(t_s / self.joint_t_s))
        if not (n >= 1 and math.isclose(n * self.joint_t_s, t_s, rel_tol=1e-9)):
            raise ExperimentError(f"RunSpec.joint_t_s: {self.joint_t_s:g} s must divide the "
                                  f"planner period control.t_s = {t_s:g} s")
        return n

    def describe(self) -> str:
        """A short label for progress lines."""
        base = f"{self.kind} {self.mode} k_s_la={self.k_s_la:g} m_vd={self.m_vd:g}"
        if self.profile != "rig":
            base += f" profile={self.profile}"
        if self.imperfections:
            base += f" +{'+'.join(self.imperfections)}"
        if self.joint_t_s:
            base += f" joint_t_s={self.joint_t_s * 1e3:g}ms"
        if self.kind == "step":
            base += f" k_s_ua={self.k_s_ua:g} k_f={self.k_f:g}"
            if self.step_deg != math.degrees(STEP_AMPLITUDE):
                base += f" step={self.step_deg:g}deg"
            if self.step_joint >= 0:
                base += f" q_h{self.step_joint + 1}"
            if self.rise != STEP_RISE:
                base += f" rise={self.rise:g}s"
            if self.start != "mid":
                base += f" start={self.start}"
        if self.kind == "sine":
            base += f" axis={'xyz'[self.axis]} f={self.frequency:g} Hz"
        return base

    def as_dict(self) -> dict[str, Any]:
        """The spec as JSON-ready values."""
        d = asdict(self)
        d["planner"] = dict(self.planner)
        d["current_loop"] = dict(self.current_loop)
        d["imperfections"] = list(self.imperfections)
        return d


@dataclass(frozen=True)
class RunResult:
    """The numbers of one run: `summary` (JSON-ready scalars and short lists), `series`
    (full-rate 1-D arrays the experiment needs, e.g. |f_la| for the dB metrics) and
    `traces` (every DECIMATE-th planner period, for plots)."""

    spec: RunSpec
    summary: dict[str, Any]
    series: dict[str, Vec] = field(default_factory=dict)
    traces: dict[str, Vec] = field(default_factory=dict)
    wall_s: float = 0.0


@functools.lru_cache(maxsize=1)
def nominal_rig() -> RigConfig:
    """The installed rig.yaml (cached per process)."""
    return load_rig()


@functools.lru_cache(maxsize=1)
def nominal_model() -> ExoModel:
    """The nominal ExoModel for the planner and the IK (cached per process)."""
    return ExoModel(nominal_rig())


def sine_window(spec: RunSpec) -> tuple[float, float]:
    """(t_fit_start, t_end) s: the fit window is an integer number of periods, >= 1 s."""
    m = SineMotion(x0=np.zeros(3), axis=spec.axis, amplitude=spec.amplitude,
                   frequency=spec.frequency)
    start = m.t0 + m.fade + spec.settle
    periods = max(1, math.ceil(1.0 * spec.frequency))
    return start, start + periods / spec.frequency



def spec_profile(spec: RunSpec) -> PlantProfile:
    """The plant profile of a spec."""
    return profile(spec.profile)


