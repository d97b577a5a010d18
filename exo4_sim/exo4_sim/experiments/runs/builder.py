"""Building one run from its spec, in the calling process, and running it.

`build_loop` makes the rig, the nominal `ExoModel` (planner and IK), the plant with its
perturbed rig, the drivers, the current loop and the planner, and composes them in a
`ClosedLoop`; `execute` runs it.  Pinocchio objects do not pickle, so sweeps ship specs
to worker processes, never models.  K_hat_s_la = k_s_la (eq. 22), b_vd = b_vd_per_m_vd m_vd.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np
from exo4_control.current_loop import CurrentLoop
from exo4_control.params import CurrentLoopParams, PlannerParams
from exo4_control.planner import Planner
from exo4_description.model import ExoModel
from exo4_description.params import declarations

from exo4_description.config import JointLoopDefaults, RigConfig

from ...imperfections import Imperfections
from ...perturbation import PlantPerturbation
from ...plant import DEFAULT_SUBSTEPS, Plant
from ...trials import Trial, kuka_trial, start_pose, step_trial, task_circle_trial
from ..closed_loop import ClosedLoop, ticks_for
from ..driver_chain import DriverChain, DriverSettings
from ..errors import ExperimentError
from ..excitation import SineMotion
from ..reference import JointReferencePlayer, circle_joint_reference
from .spec import (
    TARE_SAMPLES,
    RunResult,
    RunSpec,
    nominal_model,
    nominal_rig,
    sine_window,
    spec_profile,
)
from .summary import summarise

__all__ = ["build_trial", "build_loop", "execute"]

_PLANNER_SCALARS = tuple(d.name for d in declarations(PlannerParams) if d.shape is None)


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


def execute(spec: RunSpec, *, compiled_plant: bool = True) -> RunResult:
    """Build and run one spec in this process (the sweep workers call this);
    compiled_plant as `build_loop`."""
    start = time.perf_counter()
    loop, trial, duration = build_loop(spec, compiled_plant=compiled_plant)
    rec = loop.run(duration, hold=spec.hold, tare_samples=TARE_SAMPLES if spec.tare else 0)
    summary, series, traces = summarise(spec, trial, rec)
    return RunResult(spec=spec, summary=summary, series=series, traces=traces,
                     wall_s=time.perf_counter() - start)
