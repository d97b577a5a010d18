"""The numpy plant: the "true" exo4 rig, raw signals out, drive commands i_r (V) in.

Drives, rigid body, supports, human and sensors built from the TRUE rig (rig.yaml with a
`PlantPerturbation`); no controller or driver imports.  `step(i_r)` advances one t_s
with i_r held, in `substeps` sub-steps: exact electrical step, semi-implicit Euler
mechanics (ABA), eq. (2) for the sensed tau_L.  Details: docs/design/plant.md.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from typing import Any

import numpy as np
from exo4_description.chain import SupportChain
from exo4_description.validate import as_vector
from numpy.typing import ArrayLike, NDArray

from exo4_description.config import N_JOINTS, RigConfig, load_rig

from .drives import DriveBank
from .errors import SimError
from .human import HumanImpedance
from .imperfections import Imperfections
from .perturbation import PlantPerturbation
from .plant_kernel import (
    COMPILED,
    DRIVE_ROWS,
    OUT_SIZE,
    SIGNAL_ROWS,
    STATE_ROWS,
    plant_period,
    sensor_signals,
)
from .plant_values import PlantEnergy, PlantState, PlantTruth, RawSensors
from .rigid_body import ArmDynamics, SupportFrames
from .sensors import ANALOG_RANGE, SensorModel
from .supports import SupportSpring, reaction
from .trials import Trial

__all__ = ["Plant", "PlantTruth", "RawSensors", "PlantState", "PlantEnergy", "DEFAULT_SUBSTEPS"]

Vec = NDArray[np.float64]

DEFAULT_SUBSTEPS = 4   # h = 0.25 ms at t_s = 1 ms; see test_plant's convergence test
CONTACT_BLOCK = 256    # periods of contact positions the compiled path computes at once
_NAN3 = np.full(3, np.nan)
_ZERO3 = np.zeros(3)
_ZERO4 = np.zeros(N_JOINTS)
_ZERO10 = np.zeros(N_JOINTS + 6)
for _a in (_NAN3, _ZERO3, _ZERO4):
    _a.setflags(write=False)




class _Eval:
    """Kinematics and support forces at one (q, t): the sub-step's explicit loads."""

    __slots__ = ("frames", "x_ua", "x_la", "x_h_ua", "x_h_la", "delta_ua", "delta_la",
                 "f_e_ua", "f_e_la", "f_ua", "f_la", "tau_h", "load")
    frames: SupportFrames | None     # None from the compiled path (it keeps x only)
    x_ua: Vec
    x_la: Vec
    x_h_ua: Vec
    x_h_la: Vec
    delta_ua: Vec
    delta_la: Vec
    f_e_ua: Vec
    f_e_la: Vec
    f_ua: Vec
    f_la: Vec
    tau_h: Vec
    load: Vec


def _support(spring: SupportSpring, x: Vec, R: Vec, J: Vec,
             x_h: Vec) -> tuple[Vec, Vec, Vec, Vec]:
    """(delta, f^e_h, f_h, tau_h) of one attached support (eq. 20, supports.reaction)."""
    delta = (x - x_h) @ R          # = R^T (x - x_h)
    f_e, parallel = spring.force_and_parallel(delta)
    f, tau = reaction(J, R, x, x_h, f_e, parallel=parallel)
    return delta, f_e, f, tau


class Plant:
    """The true rig for one trial.

    rig: the NOMINAL configuration (default: the installed rig.yaml); the plant applies
    `perturbation` to it (default `PlantPerturbation.default()`, a modest documented
    mismatch; pass `PlantPerturbation.nominal()` for the exact rig).
    trial: the contacts' motion and the start pose.
    k_s_la, k_s_ua: N/m (scalar or (3,)) support stiffness overriding rig.yaml, for
    stiffness sweeps; the perturbation's relative k_s error (zero by default) applies
    on top.
    seed, noise: the sensor noise generator and whether noise is added.
    substeps: sub-steps per control period.
    human: a `HumanImpedance` for a compliant human; None = infinitely stiff (default).
    friction: False removes all friction and gear losses (energy tests only).
    coulomb: (4,) Nm optional output-side Coulomb friction.
    joint_stops: the mechanical end stops at the range ends.
    support_stops: False makes the supports pure springs (eq. 19, the paper's Section 5
    model): no hard stop beyond their travel.
    imperfections: the real-rig imperfections switched on (exo4_sim.imperfections;
    no_quantization is the caller's: it changes the rig both sides see).
    compiled: run each period in the compiled kernel (plant_kernel) where it applies
    (numba present, infinitely stiff human, no backlash); False, or where it does not
    apply, runs the numpy/pinocchio reference path.  `self.compiled` says which runs.
    """

    def __init__(self, rig: RigConfig | None = None, *, trial: Trial,
                 k_s_la: ArrayLike | None = None, k_s_ua: ArrayLike | None = None,
                 perturbation: PlantPerturbation | None = None, seed: int = 0,
                 noise: bool = False, substeps: int = DEFAULT_SUBSTEPS,
                 human: HumanImpedance | None = None, friction: bool = True,
                 coulomb: ArrayLike | None = None, joint_stops: bool = True,
                 drive_enabled: bool = True, support_stops: bool = True,
                 imperfections: Imperfections | None = None, compiled: bool = True) -> None:
        if not isinstance(trial, Trial):
            raise SimError(f"Plant: trial must be a Trial, got {type(trial).__name__}")
        if not (isinstance(substeps, int) and substeps >= 1):
            raise SimError(f"Plant: substeps must be an int >= 1, got {substeps!r}")
        self.nominal_rig = rig if rig is not None else load_rig()
        self.perturbation = (perturbation if perturbation is not None
                             else PlantPerturbation.default())
        self.rig = self.perturbation.apply(self.nominal_rig)   # the TRUE rig
        self.trial = trial
        self.t_s = float(self.rig.t_s)
        self.substeps = substeps
        self.h = self.t_s / substeps
        self.seed = int(seed)
        self.noise = bool(noise)
        self.human = human
        self.joint_stops = bool(joint_stops)
        self.support_stops = bool(support_stops)
        self.imperfections = imperfections if imperfections is not None else Imperfections()
        extra = self.imperfections.coulomb()
        if extra is not None:
            coulomb = extra if coulomb is None else np.asarray(coulomb, dtype=np.float64) + extra
        drift = self.imperfections.drift_rates(self.seed)
        self._drift = None if drift is None else (drift[0].copy(), drift[1].copy())
        self.drives = DriveBank(self.rig.drives, self.h, coulomb=coulomb, friction=friction)
        self.body = ArmDynamics(self.rig, self.drives.J_refl)
        self.spring_ua = self._spring(
            "ua", None if k_s_ua is None else _stiffness(k_s_ua, "k_s_ua")
            * (1.0 + self.perturbation.k_s_ua))
        self.spring_la = self._spring(
            "la", None if k_s_la is None else _stiffness(k_s_la, "k_s_la")
            * (1.0 + self.perturbation.k_s_la))
        self.sensors = SensorModel(self.rig)
        self._J_refl = self.drives.J_refl
        self._eta = self.drives.eta
        self._drive_enabled = bool(drive_enabled)
        play = self.imperfections.backlash()
        self._play = None if play is None or not np.any(play > 0) else 0.5 * play
        self.compiled = bool(compiled and COMPILED and human is None and self._play is None)
        self._kernel: tuple[NDArray[Any], ...] | None = None
        self._sampled: tuple[Vec, Vec] | None = None
        self._st = np.zeros((STATE_ROWS, N_JOINTS))   # the compiled path's last state
        if self.compiled:
            self._chain = SupportChain(self.body.exo)
            self._xh_block = np.zeros((0, 2, 3))
            self._xh_first = 0
            self._kernel = self._kernel_constants()
            sm = self.sensors
            self._signals = (np.array([getattr(sm, name) for name in SIGNAL_ROWS]),
                             sm.force_gain, sm.force_offset, ANALOG_RANGE)
        self.reset()

    # -- state -----------------------------------------------------------------------
    def reset(self, q0: ArrayLike | None = None, *, hold: bool = False) -> RawSensors:
        """Back to t = 0 at rest at q0 (default trial.q_start), noise re-seeded.

        Returns the sample at t = 0.  A q0 other than the trial's start pose starts
        with the supports deflected (the contacts are registered at q_start).
        hold: start with the amplifiers in the steady state that holds the arm still at
        q0 (i_a = (g + tau_h) / (eta k_t), v_c = r_a i_a / k_r), as a rig whose drives
        took the load over from the locking disks; `holding_command()` is the i_r that
        keeps it.  Without it the arm starts with zero current and sags at once.
        """
        q = np.array(self.trial.q_start if q0 is None else as_vector(q0, N_JOINTS, "q0"))
        self._q = q
        self._dq = np.zeros(N_JOINTS)
        self._i_a = np.zeros(N_JOINTS)
        self._v_c = np.zeros(N_JOINTS)
        self._sat = np.zeros(N_JOINTS)
        self._i_r = np.zeros(N_JOINTS)
        self._sub = 0
        self._period = 0
        self._rng = np.random.Generator(np.random.PCG64(self.seed))
        # Backlash (imperfections): phi = motor-side angle - q at the output, its rate,
        # and the flank each gear rests on (+1 / -1, 0 in flight).  Start on the flank
        # that holds the gravity torque.
        self._phi = np.zeros(N_JOINTS)
        self._omega = np.zeros(N_JOINTS)
        self._flank = np.ones(N_JOINTS)
        x_ua, x_la = self.trial.human_positions(0.0)
        v_ua, v_la = self.trial.human_velocities(0.0)
        if self.human is not None:
            self._x_c = np.concatenate((x_ua, x_la))
            self._v_contact = np.concatenate((v_ua, v_la))
        else:
            self._x_c = np.full(6, np.nan)
            self._v_contact = np.full(6, np.nan)
        self._sampled = None
        self._ev = self._evaluate(0.0)
        if self._play is not None:
            load = self.body.gravity(q) + self._ev.load
            self._flank = np.where(load < 0, -1.0, 1.0)
            self._phi = self._flank * self._play
        if hold and self._drive_enabled:
            d = self.drives
            self._i_r = self.holding_command()
            self._i_a = self._i_r / d.h_c
            self._v_c = d.r_a * self._i_a / d.k_r      # di/dt = 0 at omega_m = 0
        return self.sample()

    def set_stiffness(self, *, k_s_la: ArrayLike | None = None,
                      k_s_ua: ArrayLike | None = None) -> None:
        """Change the true support stiffness now (N/m, scalar or (3,)), as the constructor's
        k_s_la / k_s_ua would (the perturbation's relative k_s error applies on top).

        The forces at the current state are re-evaluated.  A caller that must not jolt
        the arm blends the value in over several calls.
        """
        if k_s_la is not None:
            self.spring_la = self._spring(
                "la", _stiffness(k_s_la, "k_s_la") * (1.0 + self.perturbation.k_s_la))
        if k_s_ua is not None:
            self.spring_ua = self._spring(
                "ua", _stiffness(k_s_ua, "k_s_ua") * (1.0 + self.perturbation.k_s_ua))
        self._sampled = None
        self._ev = self._evaluate(self._sub * self.h)
        if self._kernel is not None:
            self._kernel = self._kernel_constants()

    def _spring(self, which: str, k_s: Vec | None) -> SupportSpring:
        params = self.rig.upper_arm if which == "ua" else self.rig.lower_arm
        spring = SupportSpring.from_params(params, k_s=k_s)
        k_eff = self.imperfections.series_stiffness(spring.k_s)
        return dataclasses.replace(spring, k_s=k_eff,
                                   k_stop=spring.k_stop if self.support_stops else 0.0)

    def holding_command(self) -> Vec:
        """(4,) V, the set value whose steady current holds the arm still at the current q.

        i_r = h_c (g(q) + tau_h + tau_stop) / (eta k_t) of the TRUE rig (no gear loss at
        rest), clipped to +/- 10 V.  An oracle for starting runs, not a controller.
        """
        d = self.drives
        tau = self.body.gravity(self._q) + self._ev.load
        return d.command(d.h_c * tau / d.motor_torque(np.ones(N_JOINTS)))

    @property
    def t(self) -> float:
        """s, the time of the current state (the last sample)."""
        return self._period * self.t_s

    @property
    def drive_enabled(self) -> bool:
        """Whether the servo amplifiers are enabled (False: power stage open, i_a = 0)."""
        return self._drive_enabled

    @drive_enabled.setter
    def drive_enabled(self, value: bool) -> None:
        self._drive_enabled = bool(value)
        self._sampled = None
        if not self._drive_enabled:
            self._i_a = np.zeros(N_JOINTS)
            self._v_c = np.zeros(N_JOINTS)
            self._sat = np.zeros(N_JOINTS)

    def snapshot(self) -> PlantState:
        """Everything that evolves, for `restore` (e.g. to branch a run)."""
        if self._play is not None:
            raise SimError("Plant.snapshot: not supported with the backlash imperfection")
        return PlantState(substep=self._sub, period=self._period, q=self._q, dq=self._dq,
                          i_a=self._i_a, v_c=self._v_c, sat=self._sat, i_r=self._i_r,
                          x_c=self._x_c,
                          v_c_contact=self._v_contact,
                          rng_state=dict(self._rng.bit_generator.state),
                          drive_enabled=self._drive_enabled)

    def restore(self, state: PlantState) -> RawSensors:
        """Return to a snapshot of this plant; gives the sample there (noise continues)."""
        self._sub, self._period = state.substep, state.period
        self._q, self._dq = np.array(state.q), np.array(state.dq)
        self._i_a, self._v_c, self._sat = np.array(state.i_a), np.array(state.v_c), \
            np.array(state.sat)
        self._i_r = np.array(state.i_r)
        self._x_c, self._v_contact = np.array(state.x_c), np.array(state.v_c_contact)
        self._rng.bit_generator.state = copy.deepcopy(state.rng_state)
        self._drive_enabled = state.drive_enabled
        self._sampled = None
        self._ev = self._evaluate(self._sub * self.h)
        return self._sample(draw_noise=False)

    # -- the loop ----------------------------------------------------------------------
    def step(self, i_r: ArrayLike) -> RawSensors:
        """Advance one control period t_s with i_r (4,) V held; the sample at its end."""
        cmd = self.drives.command(as_vector(i_r, N_JOINTS, "i_r"))
        self._i_r = cmd
        if self._kernel is not None:
            return self._step_compiled(cmd)
        drives, body, h = self.drives, self.body, self.h
        J_refl, eta = self._J_refl, self._eta
        enabled = self._drive_enabled
        q, dq = self._q, self._dq
        i_a, v_c, sat = self._i_a, self._v_c, self._sat
        ev = self._ev
        play = self._play
        for _ in range(self.substeps):
            if play is None:
                i_a, v_c, sat, i_mean = drives.advance(i_a, v_c, sat, cmd, eta * dq, enabled)
                tau_m = drives.motor_torque(i_mean)
                tau_f, d_f = drives.friction_torque(dq, tau_m)
                ddq = body.forward(q, dq, tau_m - tau_f - ev.load, J_refl + h * d_f)
            else:
                i_a, v_c, sat, i_mean = drives.advance(i_a, v_c, sat, cmd,
                                                       eta * (dq + self._omega), enabled)
                ddq = self._backlash_substep(q, dq, drives.motor_torque(i_mean), ev.load, h)
            if self.human is not None:
                self._step_contacts(ev, h)
            dq = dq + h * ddq
            q = q + h * dq
            if play is not None:
                dq = self._backlash_impacts(q, dq)
            self._sub += 1
            self._q, self._dq = q, dq
            ev = self._ev = self._evaluate(self._sub * h)
        self._i_a, self._v_c, self._sat = i_a, v_c, sat
        self._period += 1
        if not math.isfinite(float(dq @ dq)):
            raise SimError(f"Plant: the state diverged (dq = {dq.tolist()} rad/s) at "
                           f"t = {self.t:.4f} s; the commands or options drove it unstable")
        return self.sample()

    def sample(self) -> RawSensors:
        """The sensors at the current state (draws noise when noise is on)."""
        return self._sample(draw_noise=True)

    def _noise(self, t: float, draw: bool) -> tuple[Vec | None, Vec | None]:
        """(4,) V torque and (6,) V force channel noise at t, or None where there is none."""
        n_t: Vec | None = None
        n_f: Vec | None = None
        if self.noise and draw:
            n = self._rng.standard_normal(self.sensors.n_noise) * self.sensors.noise_std
            n_t, n_f = n[:N_JOINTS], n[N_JOINTS:]
        if self._drift is not None:           # imperfections: sensor_drift
            n_t = self._drift[0] * t + (0.0 if n_t is None else n_t)
            n_f = self._drift[1] * t + (0.0 if n_f is None else n_f)
        return n_t, n_f

    def _sample(self, *, draw_noise: bool) -> RawSensors:
        if self._sampled is not None:            # the compiled period's own end sample
            return self._sample_compiled(draw_noise)
        ev = self._ev
        q, dq = self._q, self._dq
        if self._play is None:
            tau_m = self.drives.motor_torque(self._i_a)
            tau_f, _ = self.drives.friction_torque(dq, tau_m)
            ddq = self.body.forward(q, dq, tau_m - tau_f - ev.load, self._J_refl)
            tau_L = tau_m - tau_f - self._J_refl * ddq
        else:   # backlash: the shaft carries the gear torque, none in flight
            free = self._flank == 0
            tau_m = self.drives.motor_torque(self._i_a)
            tau_f, _ = self.drives.friction_torque(dq + self._omega, tau_m)
            drive = np.where(free, 0.0, tau_m - tau_f)
            ddq = self.body.forward(q, dq, drive - ev.load, np.where(free, 0.0, self._J_refl))
            tau_L = np.where(free, 0.0, drive - self._J_refl * ddq)
        f_e = np.concatenate((ev.f_e_ua, ev.f_e_la))
        t = self._period * self.t_s
        n_t, n_f = self._noise(t, draw_noise)
        torque_v = self.sensors.torque_voltage(tau_L, n_t)
        support_v = self.sensors.force_voltage(f_e, n_f)
        q_enc = q if self._play is None else q + self._phi   # backlash: motor-side encoder
        truth = PlantTruth(
            t=t, q=q.copy(), dq=dq.copy(), ddq=ddq, tau_L=tau_L, i_a=self._i_a.copy(),
            v_c=self._v_c.copy(), i_r=self._i_r.copy(), tau_h=ev.tau_h,
            f_e_ua=ev.f_e_ua, f_e_la=ev.f_e_la, f_ua=ev.f_ua, f_la=ev.f_la,
            x_ua=ev.x_ua, x_la=ev.x_la, x_h_ua=ev.x_h_ua, x_h_la=ev.x_h_la,
            delta_ua=ev.delta_ua, delta_la=ev.delta_la, drive_enabled=self._drive_enabled)
        return RawSensors(t=t, encoder_counts=self.sensors.encoder_counts(q_enc),
                          torque_v=torque_v, support_v=support_v, truth=truth)

    # -- the compiled path (plant_kernel) --------------------------------------------------
    def _kernel_constants(self) -> tuple[NDArray[Any], ...]:
        """plant_period's constants after x_h: dp, G, sc, link, const, frame_joint, work,
        sp, qlim (plant_kernel's packed layouts)."""
        d, model = self.drives, self.body.model
        dp = np.array([getattr(d, name) if name not in ("decay", "mean_decay")
                       else getattr(d, f"_{name}") for name in DRIVE_ROWS], dtype=np.float64)
        stops = self.body.stops
        sc = np.array([self.h, float(d._has_tanh), 1.0 / d.v_s, float(self.joint_stops),
                       stops.k, stops.b, *np.asarray(model.gravity.linear)], dtype=np.float64)
        link = np.array([[model.inertias[i].mass, *model.inertias[i].lever,
                          *np.ravel(model.inertias[i].inertia)]
                         for i in range(1, model.njoints)], dtype=np.float64)
        sp = np.array([[float(attached), *spring.k_s, spring.travel, spring.k_stop,
                        float(spring._isotropic)]          # type: ignore[attr-defined]
                       for attached, spring in ((self.trial.attach_ua, self.spring_ua),
                                                (self.trial.attach_la, self.spring_la))],
                      dtype=np.float64)
        qlim = np.array([stops.q_min, stops.q_max], dtype=np.float64)
        chain = self._chain
        return (dp, np.ascontiguousarray(d._G), sc, link, chain.const, chain.frame_joint,
                chain.work, sp, qlim)

    def _contact_block(self, first: int) -> Vec:
        """(substeps + 1, 2, 3) m: x_h at the sub-step times first ... first + substeps,
        from a block of CONTACT_BLOCK periods computed at once."""
        S = self.substeps
        start = self._xh_first
        if not (start <= first and first + S < start + len(self._xh_block)):
            n = CONTACT_BLOCK * S + 1
            self._xh_block = self.trial.human_positions_many(
                (first + np.arange(n, dtype=np.float64)) * self.h)
            self._xh_first = start = first
        return self._xh_block[first - start:first - start + S + 1]

    def _step_compiled(self, cmd: Vec) -> RawSensors:
        S, trial = self.substeps, self.trial
        x_h = self._contact_block(self._sub)
        if self._sampled is not None:    # the state is still the last period's st
            st = self._st.copy()
        else:
            st = np.concatenate((self._q, self._dq, self._i_a, self._v_c, self._sat,
                                 _ZERO4)).reshape(STATE_ROWS, N_JOINTS)
        out = np.empty(OUT_SIZE)
        assert self._kernel is not None
        plant_period(S, self._drive_enabled, cmd, st, x_h, *self._kernel, out)
        self._sub += S
        self._q, self._dq, self._i_a, self._v_c, self._sat = st[0], st[1], st[2], st[3], st[4]
        out.setflags(write=False)        # the truth's views of it are read-only with it
        ev = _Eval()
        ev.frames = None
        ev.x_ua, ev.x_la = out[30:33], out[33:36]
        ev.x_h_ua = x_h[S, 0] if trial.attach_ua else _NAN3
        ev.x_h_la = x_h[S, 1] if trial.attach_la else _NAN3
        ev.delta_ua = out[0:3] if trial.attach_ua else _NAN3
        ev.delta_la = out[3:6] if trial.attach_la else _NAN3
        ev.f_e_ua, ev.f_e_la, ev.f_ua, ev.f_la = out[6:9], out[9:12], out[12:15], out[15:18]
        ev.tau_h, ev.load = out[18:22], st[5].copy()
        for arr in (st, cmd, ev.x_h_ua, ev.x_h_la):   # the truth's (views of them)
            arr.setflags(write=False)
        self._st = st
        self._f_e = out[6:12]
        self._ev = ev
        self._sampled = (out[22:26], out[26:30])
        self._period += 1
        dq = self._dq
        if not math.isfinite(float(dq @ dq)):
            raise SimError(f"Plant: the state diverged (dq = {dq.tolist()} rad/s) at "
                           f"t = {self.t:.4f} s; the commands or options drove it unstable")
        return self.sample()

    def _sample_compiled(self, draw_noise: bool) -> RawSensors:
        """`_sample` after a compiled period: the signals in one `sensor_signals` call and
        the values built unchecked from views of the period's read-only buffers, whose
        shapes the kernel's layout fixes (the checks were a third of the plant's tick)."""
        ev = self._ev
        assert self._sampled is not None
        ddq, tau_L = self._sampled
        t = self._period * self.t_s
        n_t, n_f = self._noise(t, draw_noise)
        has_noise = n_t is not None or n_f is not None
        noise = np.zeros(N_JOINTS + 6) if has_noise else _ZERO10
        if has_noise:
            noise[:N_JOINTS] = 0.0 if n_t is None else n_t
            noise[N_JOINTS:] = 0.0 if n_f is None else n_f
        counts = np.empty(N_JOINTS, dtype=np.int64)
        torque_v, support_v = np.empty(N_JOINTS), np.empty(6)
        sensor_signals(self._q, tau_L, self._f_e, noise, has_noise, *self._signals, counts,
                       torque_v, support_v)
        for arr in (counts, torque_v, support_v):
            arr.setflags(write=False)
        truth = PlantTruth._of_kernel(
            t=t, q=self._q, dq=self._dq, ddq=ddq, tau_L=tau_L, i_a=self._i_a, v_c=self._v_c,
            i_r=self._i_r, tau_h=ev.tau_h, f_e_ua=ev.f_e_ua, f_e_la=ev.f_e_la, f_ua=ev.f_ua,
            f_la=ev.f_la, x_ua=ev.x_ua, x_la=ev.x_la, x_h_ua=ev.x_h_ua, x_h_la=ev.x_h_la,
            delta_ua=ev.delta_ua, delta_la=ev.delta_la, drive_enabled=self._drive_enabled)
        return RawSensors._of_kernel(t=t, encoder_counts=counts, torque_v=torque_v,
                                     support_v=support_v, truth=truth)

    # -- backlash (exo4_sim.imperfections) ------------------------------------------------
    def _backlash_substep(self, q: Vec, dq: Vec, tau_m: Vec, load: Vec, h: float) -> Vec:
        """ddq of the links for one sub-step; advances the rotors in flight (phi, omega).

        On a flank the drive and link are one body (as without backlash); a drive whose
        gear torque would pull off its flank leaves it.  In flight the link gets no gear
        torque and the rotor J_refl moves under tau_m - tau_f (friction at its own speed).
        """
        J = self._J_refl
        free = self._flank == 0
        tau_f, d_f = self.drives.friction_torque(dq + self._omega, tau_m)
        drive = np.where(free, 0.0, tau_m - tau_f)
        ddq = self.body.forward(q, dq, drive - load, np.where(free, 0.0, J + h * d_f))
        gear = drive - (J + h * d_f) * ddq
        leave = ~free & (self._flank * gear < 0)
        if free.any():
            dd_rotor = (tau_m - tau_f) / (J + h * d_f)
            self._omega = np.where(free, self._omega + h * (dd_rotor - ddq), 0.0)
            self._phi = np.where(free, self._phi + h * self._omega, self._phi)
        self._flank = np.where(leave, 0.0, self._flank)
        return ddq

    def _backlash_impacts(self, q: Vec, dq: Vec) -> Vec:
        """Rotors in flight that reached a flank: inelastic impact; returns the new dq."""
        play = self._play
        assert play is not None
        hit = (self._flank == 0) & (np.abs(self._phi) >= play) & (self._phi * self._omega > 0)
        if not hit.any():
            return dq
        engaged = self._flank != 0
        M = self.body.mass_matrix(q) - np.diag(np.where(engaged, 0.0, self._J_refl))
        Minv = np.linalg.inv(M)
        out = dq.copy()
        for j in np.flatnonzero(hit):
            m_link = 1.0 / Minv[j, j]          # the link's inertia seen at joint j
            J = self._J_refl[j]
            v = (J * (dq[j] + self._omega[j]) + m_link * dq[j]) / (J + m_link)
            out[j] = v
            self._omega[j] = 0.0
            self._phi[j] = math.copysign(play[j], self._phi[j])
            self._flank[j] = math.copysign(1.0, self._phi[j])
        return out

    # -- internals ----------------------------------------------------------------------
    def _contacts(self, t: float) -> tuple[Vec, Vec]:
        if self.human is None:
            return self.trial.human_positions(t)
        trial = self.trial
        return (self._x_c[:3] if trial.attach_ua else _NAN3,
                self._x_c[3:] if trial.attach_la else _NAN3)

    def _evaluate(self, t: float) -> _Eval:
        ev = _Eval()
        fr = ev.frames = self.body.supports(self._q)
        ev.x_ua, ev.x_la = fr.x_ua, fr.x_la
        x_h_ua, x_h_la = self._contacts(t)
        ev.x_h_ua, ev.x_h_la = x_h_ua, x_h_la
        trial = self.trial
        if trial.attach_ua:
            ev.delta_ua, ev.f_e_ua, ev.f_ua, tau_ua = _support(
                self.spring_ua, fr.x_ua, fr.R_ua, fr.J_ua, x_h_ua)
        else:
            ev.delta_ua, ev.f_e_ua, ev.f_ua, tau_ua = _NAN3, _ZERO3, _ZERO3, None
        if trial.attach_la:
            ev.delta_la, ev.f_e_la, ev.f_la, tau_la = _support(
                self.spring_la, fr.x_la, fr.R_la, fr.J_la, x_h_la)
        else:
            ev.delta_la, ev.f_e_la, ev.f_la, tau_la = _NAN3, _ZERO3, _ZERO3, None
        if tau_ua is None:
            tau_h = _ZERO4 if tau_la is None else tau_la
        else:
            tau_h = tau_ua if tau_la is None else tau_ua + tau_la
        ev.tau_h = tau_h
        load = tau_h
        if self.joint_stops:
            stop = self.body.stops.torque(self._q, self._dq)
            if stop is not None:
                load = tau_h + stop
        ev.load = load
        return ev

    def _step_contacts(self, ev: _Eval, h: float) -> None:
        """Compliant human: one implicit step of each attached contact (f held over h)."""
        assert self.human is not None
        t_next = (self._sub + 1) * h
        xp_ua, xp_la = self.trial.human_positions(t_next)
        vp_ua, vp_la = self.trial.human_velocities(t_next)
        if self.trial.attach_ua:
            x, v = self.human.step("ua", self._x_c[:3], self._v_contact[:3], xp_ua, vp_ua,
                                   ev.f_ua, h)
            self._x_c = np.concatenate((x, self._x_c[3:]))
            self._v_contact = np.concatenate((v, self._v_contact[3:]))
        if self.trial.attach_la:
            x, v = self.human.step("la", self._x_c[3:], self._v_contact[3:], xp_la, vp_la,
                                   ev.f_la, h)
            self._x_c = np.concatenate((self._x_c[:3], x))
            self._v_contact = np.concatenate((self._v_contact[:3], v))

    # -- diagnostics ---------------------------------------------------------------------
    def energy(self) -> PlantEnergy:
        """Mechanical energy at the current state (kinetic incl. J_refl, gravity, springs)."""
        kinetic, potential = self.body.energy(self._q, self._dq)
        ev = self._ev
        springs = 0.0
        if self.trial.attach_ua:
            springs += self.spring_ua.energy(ev.delta_ua)
        if self.trial.attach_la:
            springs += self.spring_la.energy(ev.delta_la)
        return PlantEnergy(kinetic=kinetic, gravity=potential, springs=springs)

    @property
    def J_refl(self) -> Vec:
        """(4,) kg m^2, the drives' reflected inertia j_m eta^2 + j_g (true rig)."""
        return self._J_refl.copy()


def _stiffness(value: ArrayLike, name: str) -> Vec:
    arr = np.broadcast_to(np.asarray(value, dtype=np.float64), (3,)).copy()
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise SimError(f"Plant: {name} must be > 0 N/m (scalar or (3,)), got {arr.tolist()}")
    return arr
