"""One simulated run: a plain, picklable `RunSpec` in, a `RunResult` of numbers out.

`execute(spec)` builds everything from the spec in the calling process (the rig, the
nominal `ExoModel` for the planner and the IK, the plant with its perturbed rig, the
drivers, the current loop, the planner) and runs the `ClosedLoop`.  Pinocchio objects
do not pickle, so sweeps ship specs to worker processes, never models.

Run kinds (`RunSpec.kind`):

- "step": Section 5, the human's 20 deg band-limited step (`exo4_sim.trials.step_trial`;
  all four human joints together unless `step_joint` names one), infinitely stiff
  human, both supports attached, x''_d = 0 (transparency).
- "kuka": Section 7, the lower-arm contact on a 10 cm circle in the base X-Z plane at
  1 rad/s (`kuka_trial`), the upper-arm support not attached.
- "circle": Fig. 17, open-loop task-space tracking: the planner bypassed, the current
  loop fed the IK of a 10 cm, 0.32 Hz circle of the lower-arm support, nothing attached.
- "sine": Section 8, the lower-arm contact oscillating along one base axis
  (`excitation.SineMotion`); the fundamental of force and motion gives z_app(j w).

Plant profiles (`RunSpec.profile`, exo4_sim.profiles): "rig" (default, Section 7's rig)
or "paper" (Section 5's assumptions: pure springs, no gear loss, nominal plant, 10 V =
rated torque, same-tick q_r); `perturbation` "profile" takes the profile's.

In every closed-loop run K_hat_s_la = k_s_la (eq. 22) and b_vd = b_vd_per_m_vd m_vd
(rig.yaml: 40 m_vd, Sec. 5).

Summary numbers (all from the plant's truth unless named `_meas`): |f| is the
Euclidean norm of the 3-D force on the human in base; `*_peak` is the maximum over the
whole run, `*_rms` the root mean square over the whole run (ticks are uniform);
`sat_fraction` is the share of ticks in which any applied |i_r| is within 0.01 V of
10 V (exo4_sim.metrics.saturation_fraction); `defl_*_peak` is the largest spring
deflection |delta_i| on any axis and `hit_stop_*` says whether it passed the 10 mm
travel into the hard stop (always False without stops, the paper profile);
`beyond_travel_*` says whether it passed the rig's 10 mm travel, stop or not;
`settled` (step runs; None for the others, which end in motion): over the last TAIL s
no command saturates and every |dq| < SETTLED_DQ (a run that ends in a limit cycle has
not).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from exo4_control.current_loop import CurrentLoop
from exo4_control.params import CurrentLoopParams, PlannerParams
from exo4_control.planner import Planner
from exo4_description.model import ExoModel
from exo4_description.params import declarations, rig_field
from numpy.typing import NDArray

from exo4_description.config import JointLoopDefaults, RigConfig, load_rig

from ..exact_following import exact_following_torque
from ..imperfections import IMPERFECTIONS, Imperfections
from ..metrics import Circle, circle_distance, saturation_fraction
from ..perturbation import PlantPerturbation
from ..plant import DEFAULT_SUBSTEPS, Plant
from ..profiles import PROFILES, PlantProfile, profile
from ..trials import (
    START_POSES,
    STEP_AMPLITUDE,
    STEP_RISE,
    CircleMotion,
    Trial,
    kuka_trial,
    start_pose,
    step_trial,
    task_circle_trial,
)
from .closed_loop import ClosedLoop, Recording, ticks_for
from .driver_chain import DriverChain, DriverSettings
from .errors import ExperimentError
from .excitation import SineMotion
from .reference import JointReferencePlayer, circle_joint_reference

__all__ = ["RunSpec", "RunResult", "execute", "build_trial", "build_loop", "nominal_rig",
           "nominal_model", "fit_fundamental", "KINDS", "TARE_SAMPLES", "DECIMATE"]

Vec = NDArray[np.float64]
KINDS = ("step", "kuka", "circle", "sine")
TARE_SAMPLES = 100   # readings averaged by the pre-trial tare (support_sensing tare_window)
DECIMATE = 10        # traces kept for plots: every 10th planner period (100 Hz)
_SAT_TOL = 0.01      # V (exo4_sim.metrics.SATURATION_TOL)
TAIL = 0.3           # s, the end of a run that `settled` looks at
SETTLED_DQ = 0.1     # rad/s: a run has settled when no joint moves faster over TAIL (the
                     # human is still then) and no command saturates there
_Pairs = tuple[tuple[str, Any], ...]
_PLANNER_SCALARS = tuple(d.name for d in declarations(PlannerParams) if d.shape is None)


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


def build_trial(spec: RunSpec, model: ExoModel) -> Trial:
    """The trial of a spec (registered with the nominal model at its start pose)."""
    if spec.kind == "step":
        joint = None if spec.step_joint < 0 else spec.step_joint
        kwargs: dict[str, Any] = {"t_step": spec.t_step,
                                  "amplitude": math.radians(spec.step_deg),
                                  "rise": spec.rise, "q_start": start_pose(model, spec.start)}
        if spec.duration > 0:
            kwargs["duration"] = spec.duration
        return step_trial(joint, model=model, **kwargs)
    if spec.kind == "kuka":
        return kuka_trial(model=model, turns=spec.turns, ramp=spec.ramp, t_start=spec.t_start)
    if spec.kind == "circle":
        return task_circle_trial(model=model, turns=spec.turns, ramp=spec.ramp,
                                 t_start=spec.t_start)
    q0 = model.mid_range()
    _, x_la = model.support_positions(q0)
    motion = SineMotion(x0=x_la, axis=spec.axis, amplitude=spec.amplitude,
                        frequency=spec.frequency)
    return Trial(name="sine", q_start=q0, duration=sine_window(spec)[1], attach_ua=False,
                 attach_la=True, motion=motion,
                 description=f"lower-arm contact: {spec.amplitude * 1e3:g} mm sine at "
                             f"{spec.frequency:g} Hz along base {'XYZ'[spec.axis]}")


def sine_window(spec: RunSpec) -> tuple[float, float]:
    """(t_fit_start, t_end) s: the fit window is an integer number of periods, >= 1 s."""
    m = SineMotion(x0=np.zeros(3), axis=spec.axis, amplitude=spec.amplitude,
                   frequency=spec.frequency)
    start = m.t0 + m.fade + spec.settle
    periods = max(1, math.ceil(1.0 * spec.frequency))
    return start, start + periods / spec.frequency


def _planner_params(spec: RunSpec, rig: RigConfig) -> PlannerParams:
    three = np.ones(3)
    values: dict[str, Any] = {
        "m_vd": spec.m_vd * three, "b_vd": rig.planner.b_vd_per_m_vd * spec.m_vd * three,
        "k_hat_s_la": spec.k_s_la * three, "k_f": spec.k_f * three}
    if not spec_profile(spec).support_stops:
        values["k_stop_la"] = 0.0     # the plant's pure springs: eq. (22) as printed
    layout = PlannerParams.layout()
    for name, value in spec.planner:
        if name not in layout:
            raise ExperimentError(f"planner override {name!r}: known are {sorted(layout)}")
        if name in _PLANNER_SCALARS or np.ndim(value) > 0:
            values[name] = value
        else:   # a scalar for a vector gain: the same on every axis / joint
            sl = layout[name]
            values[name] = np.full(sl.stop - sl.start, float(value))
    return PlannerParams.from_rig(rig, **values)


def spec_profile(spec: RunSpec) -> PlantProfile:
    """The plant profile of a spec."""
    return profile(spec.profile)


def build_loop(spec: RunSpec, *, compiled_plant: bool = True) -> tuple[ClosedLoop, Trial,
                                                                      float]:
    """(the closed loop, its trial, the duration in s) for a spec.

    compiled_plant: False runs the plant's numpy/pinocchio reference path (`Plant`'s
    compiled option; the benchmark and the fast-vs-reference test use it)."""
    prof = spec_profile(spec)
    imperfections = Imperfections.from_rig_yaml(spec.imperfections)
    rig = imperfections.rig(prof.controller_rig(nominal_rig()))
    model = nominal_model()
    n_plan = spec.planner_every(rig.t_s)
    loop_params = CurrentLoopParams.from_rig(rig, mode=spec.mode, **dict(spec.current_loop))

    # The joint-level loop's rig: the same rig sampled at joint_t_s, whose joint loop is
    # this one (the planner keeps control.t_s).
    def at_joint_rate(r: RigConfig) -> RigConfig:
        return r if n_plan == 1 else dataclasses.replace(
            r, t_s=spec.joint_t_s, joint_loop=JointLoopDefaults(t_s=spec.joint_t_s,
                                                               omega_c=loop_params.omega_c))
    joint_rig = at_joint_rate(rig)
    trial = build_trial(spec, model)
    duration = spec.duration if spec.duration > 0 else trial.duration
    which = prof.perturbation if spec.perturbation == "profile" else spec.perturbation
    perturbation = (PlantPerturbation.default() if which == "default"
                    else PlantPerturbation.nominal())
    # The plant's sub-step stays at most control.t_s / DEFAULT_SUBSTEPS (0.25 ms); a faster
    # joint loop needs no more than one sub-step per tick.
    substeps = max(1, math.ceil(DEFAULT_SUBSTEPS * joint_rig.t_s / rig.t_s - 1e-9))
    plant = Plant(at_joint_rate(imperfections.rig(prof.plant_rig(nominal_rig()))),
                  trial=trial, k_s_la=spec.k_s_la, k_s_ua=spec.k_s_ua,
                  perturbation=perturbation, seed=spec.seed, noise=spec.noise,
                  support_stops=prof.support_stops, substeps=substeps,
                  imperfections=imperfections, compiled=compiled_plant)
    current_loop = CurrentLoop(rig.drives, loop_params, t_s=joint_rig.t_s)
    planner: Any
    if spec.kind == "circle":
        reference = circle_joint_reference(model, trial, ticks_for(duration, rig.t_s), rig.t_s)
        planner = JointReferencePlayer(reference)
    else:
        planner = Planner(model, _planner_params(spec, rig), t_s=rig.t_s,
                          restart_time=rig.planner.restart_time)
    settings = DriverSettings() if spec.supervise else DriverSettings.off()
    if n_plan > 1:      # the same windows in seconds
        settings = dataclasses.replace(settings,
                                       watchdog_periods=settings.watchdog_periods * n_plan,
                                       frozen_samples=settings.frozen_samples * n_plan)
    drivers = DriverChain(joint_rig, settings)
    return (ClosedLoop(plant, planner, current_loop, drivers, planner_every=n_plan,
                       hold_torque=model.gravity_torque,
                       same_tick_reference=prof.reference_same_tick),
            trial, duration)


def fit_fundamental(t: Vec, y: NDArray[np.float64], frequency: float, *,
                    drift: bool = False) -> NDArray[np.complex128]:
    """Least-squares fundamental of y (N,) or (N, m) at `frequency` Hz: the complex
    amplitude Y with y ~ Re(Y e^{j w t}) + c (a constant is fitted too; with drift, also
    a ramp c' t)."""
    w = 2.0 * math.pi * frequency
    cols = [np.cos(w * t), np.sin(w * t), np.ones_like(t)] + ([t] if drift else [])
    A = np.column_stack(cols)
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    # y = a cos + b sin = Re((a - j b) e^{jwt})
    return np.asarray(coef[0] - 1j * coef[1], dtype=np.complex128)


def _norm(x: Vec) -> Vec:
    return np.asarray(np.linalg.norm(x, axis=1), dtype=np.float64)


def _peak_deflection(delta: Vec) -> float:
    finite = delta[np.all(np.isfinite(delta), axis=1)]
    return float(np.abs(finite).max()) if finite.size else 0.0


def summarise(spec: RunSpec, trial: Trial, rec: Recording) -> tuple[dict[str, Any],
                                                                   dict[str, Vec],
                                                                   dict[str, Vec]]:
    """(summary, series, traces) of a recording (module docstring for the definitions)."""
    rig = nominal_rig()
    f_la, f_ua = _norm(rec.f_la), _norm(rec.f_ua)
    f_la_meas = _norm(rec.f_e_la)
    i_norm = _norm(rec.i_r)
    travel_la, travel_ua = rig.lower_arm.travel, rig.upper_arm.travel
    stops = spec_profile(spec).support_stops
    defl_la, defl_ua = _peak_deflection(rec.delta_la), _peak_deflection(rec.delta_ua)
    disabled = np.flatnonzero(~rec.drive_enabled)
    s: dict[str, Any] = {
        "duration_s": float(rec.n * rec.t_s),
        "f_la_peak": float(f_la.max()), "f_la_rms": float(np.sqrt(np.mean(f_la**2))),
        "f_ua_peak": float(f_ua.max()), "f_ua_rms": float(np.sqrt(np.mean(f_ua**2))),
        "f_la_meas_rms": float(np.sqrt(np.mean(f_la_meas**2))),
        "tau_L_peak": np.abs(rec.tau_L_true).max(axis=0).tolist(),
        "tau_L_meas_peak": np.abs(rec.tau_L).max(axis=0).tolist(),
        "i_r_peak": np.abs(rec.i_r).max(axis=0).tolist(),
        "sat_fraction": saturation_fraction(rec.i_r, limit=float(rig.drives[0].v_c_max),
                                            tol=_SAT_TOL),
        "dq_peak": np.abs(rec.dq_true).max(axis=0).tolist(),
        "defl_la_peak": defl_la, "defl_ua_peak": defl_ua,
        "hit_stop_la": bool(stops and defl_la > travel_la),
        "hit_stop_ua": bool(stops and defl_ua > travel_ua),
        "beyond_travel_la": bool(defl_la > travel_la),
        "beyond_travel_ua": bool(defl_ua > travel_ua),
        "trips": list(rec.trips),
        "t_disabled": float(rec.t[disabled[0]]) if disabled.size else None,
        "planner_invalid_ticks": int(np.sum(~rec.planner_valid)),
    }
    tail = rec.t >= rec.t[-1] - TAIL
    s["sat_fraction_tail"] = saturation_fraction(rec.i_r[tail],
                                                 limit=float(rig.drives[0].v_c_max),
                                                 tol=_SAT_TOL)
    s["dq_tail_peak"] = float(np.abs(rec.dq_true[tail]).max())
    # Only the step trials end at rest (the human still); elsewhere "settled" is None.
    s["settled"] = (bool(s["sat_fraction_tail"] == 0 and s["dq_tail_peak"] < SETTLED_DQ)
                    if spec.kind == "step" else None)
    series: dict[str, Vec] = {}
    dec = slice(None, None, DECIMATE * spec.planner_every(rig.t_s))
    traces: dict[str, Vec] = {"t": rec.t[dec]}
    if spec.kind == "kuka":
        motion = trial.motion
        assert isinstance(motion, CircleMotion)
        circle = Circle(center=motion.centre, radius=motion.radius)
        on = rec.t >= motion.t0
        s.update({"x_hat_err_rms": None, "x_hat_err_max": None, "x_h_err_max": None,
                  "circle_center": motion.centre.tolist(), "circle_radius": motion.radius})
        if on.any():          # None: the run ended before the circle started (at rest)
            dist = circle_distance(rec.x_hat_h_la[on], circle)
            dist_true = circle_distance(rec.x_h_la[on], circle)
            s.update({"x_hat_err_rms": float(np.sqrt(np.mean(dist**2))),
                      "x_hat_err_max": float(dist.max()),
                      "x_h_err_max": float(dist_true.max())})
        series.update({"f_la": f_la, "f_la_meas": f_la_meas, "i_r_norm": i_norm})
        traces.update({"x_hat_h_la": rec.x_hat_h_la[dec], "x_h_la": rec.x_h_la[dec],
                       "f_la": f_la[dec], "f_la_meas": f_la_meas[dec], "i_r_norm": i_norm[dec]})
    elif spec.kind == "circle":
        ref = trial.reference
        assert ref is not None
        x_ref = np.array([ref.state(float(t))[0] for t in rec.t])
        err = _norm(rec.x_la - x_ref)
        after = rec.t >= ref.t0 + ref.ramp
        s.update({"err_rms": float(np.sqrt(np.mean(err[after]**2))),
                  "err_max": float(err[after].max()), "err_mean": float(err[after].mean())})
        live = after & rec.drive_enabled     # until a trip, if any
        s["err_rms_enabled"] = float(np.sqrt(np.mean(err[live]**2))) if live.any() else None
        s["err_max_enabled"] = float(err[live].max()) if live.any() else None
        traces.update({"x_la": rec.x_la[dec], "x_ref": x_ref[dec], "err": err[dec],
                       "tau_L": rec.tau_L[dec], "i_r": rec.i_r[dec]})
    elif spec.kind == "sine":
        t_fit, _ = sine_window(spec)
        win = rec.t >= t_fit - 1e-9
        F = fit_fundamental(rec.t[win], rec.f_la[win], spec.frequency)          # (3,) N
        X = complex(fit_fundamental(rec.t[win], rec.x_h_la[win, spec.axis],
                                    spec.frequency))                            # m
        s.update({"F_re": F.real.tolist(), "F_im": F.imag.tolist(),
                  "X_re": X.real, "X_im": X.imag})
    else:
        traces.update({"f_la": f_la[dec], "f_ua": f_ua[dec], "tau_L": rec.tau_L_true[dec],
                       "i_r": rec.i_r[dec]})
        before = rec.t < spec.t_step
        # Fig. 10's physical bound (exo4_sim.exact_following), at the planner's rate.
        s["tau_exact_peak"] = np.abs(exact_following_torque(
            trial, nominal_model(), rec.t[dec])).max(axis=0).tolist()
        s["f_la_peak_before_step"] = float(f_la[before].max()) if before.any() else 0.0
        s["f_ua_peak_before_step"] = float(f_ua[before].max()) if before.any() else 0.0
    return s, series, traces


def execute(spec: RunSpec, *, compiled_plant: bool = True) -> RunResult:
    """Build and run one spec in this process (the sweep workers call this);
    compiled_plant as `build_loop`."""
    start = time.perf_counter()
    loop, trial, duration = build_loop(spec, compiled_plant=compiled_plant)
    rec = loop.run(duration, hold=spec.hold, tare_samples=TARE_SAMPLES if spec.tare else 0)
    summary, series, traces = summarise(spec, trial, rec)
    return RunResult(spec=spec, summary=summary, series=series, traces=traces,
                     wall_s=time.perf_counter() - start)
