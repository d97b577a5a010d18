"""The closed loop in one process, tick for tick in the order of the ROS graph.

At tick k: the plant's raw sample at t_k; the drivers' q, dq, tau_L, f^e; the current
loop's i_r(t_k) from q_r(t_{k-1}); the supervisor; the planner's q_r(t_k); the plant
advances one t_s with i_r(t_k) held.  Multi-rate and same-tick variants:
docs/design/closed_loop.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any, Protocol

import numpy as np
from exo4_description.model import ExoModel
from numpy.typing import ArrayLike, NDArray

from exo4_description.config import N_JOINTS

from ..plant import Plant
from .driver_chain import DriverChain
from .errors import ExperimentError

__all__ = ["PlannerLike", "CurrentLoopLike", "Recording", "ClosedLoop", "ticks_for"]

Vec = NDArray[np.float64]


class _PlannerOutputLike(Protocol):
    q_r: Vec
    x_hat_h_la: Vec
    valid: bool


class PlannerLike(Protocol):
    """The planner's interface as the loop uses it (exo4_control.Planner fits)."""

    def reset(self, q: ArrayLike, dq: ArrayLike) -> None: ...

    def step(self, q: ArrayLike, dq: ArrayLike, f_e_ua: ArrayLike, f_e_la: ArrayLike, *,
             limited: ArrayLike | None = None) -> _PlannerOutputLike: ...


class CurrentLoopLike(Protocol):
    """The current loop's interface as the loop uses it (exo4_control.CurrentLoop fits)."""

    @property
    def saturated(self) -> NDArray[np.bool_]: ...

    def reset(self, q: ArrayLike, tau_hold: ArrayLike | None = None) -> None: ...

    def step(self, tau_L: ArrayLike, dq: ArrayLike, q_r: ArrayLike, q: ArrayLike) -> Vec: ...


# name -> columns (0 = a scalar per tick), dtype.  Base frame unless noted.
_LAYOUT: dict[str, tuple[int, type]] = {
    "t": (0, np.float64),              # s
    "q": (N_JOINTS, np.float64),       # rad, measured (drivers)
    "dq": (N_JOINTS, np.float64),      # rad/s, measured
    "tau_L": (N_JOINTS, np.float64),   # Nm, measured
    "q_r": (N_JOINTS, np.float64),     # rad, the reference the current loop used at t_k
    "q_r_next": (N_JOINTS, np.float64),  # rad, the planner's output at t_k (used at t_k+1)
    "i_r_cmd": (N_JOINTS, np.float64),  # V, the current loop's output
    "i_r": (N_JOINTS, np.float64),     # V, after the supervisor (what the drives get)
    "f_e_ua": (3, np.float64),         # N on the human, measured, in upper_arm_support
    "f_e_la": (3, np.float64),         # N on the human, measured, in lower_arm_support
    "x_hat_h_la": (3, np.float64),     # m, the planner's eq. (22) estimate (NaN if none)
    "planner_valid": (0, np.bool_),
    "drive_enabled": (0, np.bool_),
    # plant truth
    "q_true": (N_JOINTS, np.float64),
    "dq_true": (N_JOINTS, np.float64),
    "tau_L_true": (N_JOINTS, np.float64),
    "f_ua": (3, np.float64),           # N on the human, true
    "f_la": (3, np.float64),           # N on the human, true
    "x_ua": (3, np.float64),
    "x_la": (3, np.float64),
    "x_h_ua": (3, np.float64),         # m, NaN when not attached
    "x_h_la": (3, np.float64),
    "delta_ua": (3, np.float64),       # m, spring deflection in upper_arm_support
    "delta_la": (3, np.float64),       # m, in lower_arm_support
}


@dataclass(frozen=True)
class Recording:
    """Every tick of one run: arrays (N,) or (N, m), read-only (see `_LAYOUT` for units).

    `trips` lists the supervisor's trips (their `describe()` lines) in order.
    """

    t: Vec
    q: Vec
    dq: Vec
    tau_L: Vec
    q_r: Vec
    q_r_next: Vec
    i_r_cmd: Vec
    i_r: Vec
    f_e_ua: Vec
    f_e_la: Vec
    x_hat_h_la: Vec
    planner_valid: NDArray[np.bool_]
    drive_enabled: NDArray[np.bool_]
    q_true: Vec
    dq_true: Vec
    tau_L_true: Vec
    f_ua: Vec
    f_la: Vec
    x_ua: Vec
    x_la: Vec
    x_h_ua: Vec
    x_h_la: Vec
    delta_ua: Vec
    delta_la: Vec
    t_s: float = 0.0
    trips: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        n = len(self.t)
        for name, (cols, _) in _LAYOUT.items():
            arr = getattr(self, name)
            want = (n,) if cols == 0 else (n, cols)
            if arr.shape != want:
                raise ExperimentError(f"Recording.{name}: expected shape {want}, got "
                                      f"{arr.shape}")
            arr.setflags(write=False)

    @property
    def n(self) -> int:
        """Number of ticks."""
        return len(self.t)

    def arrays(self) -> dict[str, NDArray[Any]]:
        """name -> array, for saving and comparing."""
        return {f.name: getattr(self, f.name) for f in fields(self)
                if isinstance(getattr(self, f.name), np.ndarray)}


def ticks_for(duration: float, t_s: float) -> int:
    """Number of ticks in `duration` s: round(duration / t_s), at least 1."""
    if not (math.isfinite(duration) and duration > 0):
        raise ExperimentError(f"duration: expected > 0 s, got {duration}")
    return max(1, int(round(duration / t_s)))


class ClosedLoop:
    """Plant + drivers + current loop + planner, in the graph's order (docs/design/closed_loop.md).

    plant: a fresh `Plant` (it is reset at the start of `run`); planner: a `PlannerLike`;
    current_loop: a `CurrentLoopLike`; drivers: a `DriverChain` built from the nominal rig.
    One `run` per instance: the drivers' state (encoders, supervisor) is not rewound.
    hold_torque: q -> the current loop's tau_hold at the start (default: the gravity
    torque of the drivers' rig's model, as the current_loop node).
    command_delay: periods by which the command the plant applies lags the sample it
    answers: 0 is the lockstep graph (and the rig when every command is on time); 1 is a
    free-running graph whose commands all arrive after the next sample, the plant applying
    the one before (bench/README: most periods on this machine); until the first command
    is that old, the first one is applied.  `Recording.i_r` holds what was applied.
    same_tick_reference: the current loop uses the planner's q_r of the same tick (module
    docstring), not the previous tick's.
    reference_delay: the age, in periods, of the planner reference the current loop uses:
    1 is the lockstep graph (tick k uses the planner's output of tick k-1); d > 1 is a
    planner steadily d-1 periods behind (tick k uses the output of tick k-d; until there
    is one, the first q is held).  Only 1 with same_tick_reference.
    """

    def __init__(self, plant: Plant, planner: PlannerLike, current_loop: CurrentLoopLike,
                 drivers: DriverChain, *, planner_every: int = 1,
                 hold_torque: Callable[[Vec], Vec] | None = None,
                 command_delay: int = 0, same_tick_reference: bool = False,
                 reference_delay: int = 1) -> None:
        if not (isinstance(command_delay, int) and command_delay >= 0):
            raise ExperimentError(f"ClosedLoop.command_delay: expected an integer >= 0, got "
                                  f"{command_delay!r}")
        self.command_delay = command_delay
        if not (isinstance(reference_delay, int) and reference_delay >= 1):
            raise ExperimentError(f"ClosedLoop.reference_delay: expected an integer >= 1, "
                                  f"got {reference_delay!r}")
        if same_tick_reference and reference_delay != 1:
            raise ExperimentError("ClosedLoop: same_tick_reference uses the reference of the "
                                  f"same tick; reference_delay must be 1, got {reference_delay}")
        self.reference_delay = reference_delay
        self.same_tick_reference = bool(same_tick_reference)
        if not (isinstance(planner_every, int) and planner_every >= 1):
            raise ExperimentError(f"ClosedLoop.planner_every: expected an integer >= 1, got "
                                  f"{planner_every!r}")
        self.planner_every = planner_every
        self.plant = plant
        self.planner = planner
        self.current_loop = current_loop
        self.drivers = drivers
        self.hold_torque = (hold_torque if hold_torque is not None
                            else ExoModel(drivers.rig).gravity_torque)
        self._used = False

    def run(self, duration: float, *, hold: bool = False, tare_samples: int = 0,
            progress: Callable[[float, float], None] | None = None) -> Recording:
        """Run `duration` s (round(duration / t_s) ticks) from the trial's start.

        hold: start the plant with its amplifiers already holding the arm still
        (`Plant.reset(hold=True)`, the plant node's hold_at_start); otherwise the arm
        starts with zero current and sags until the loop takes the load.
        tare_samples: when > 0, the support force sensors are tared first on that many
        readings of the plant at rest at t = 0 (the contacts are registered there, so the
        true force is zero), as `~/tare_*` would be called before a trial.
        progress: called as progress(t, duration) about once per simulated second.
        """
        if self._used:
            raise ExperimentError("ClosedLoop.run: one run per ClosedLoop (build a new one)")
        self._used = True
        plant, planner, loop, drivers = self.plant, self.planner, self.current_loop, self.drivers
        t_s = plant.t_s
        n = ticks_for(duration, t_s)
        rec: dict[str, NDArray[Any]] = {
            name: (np.zeros(n, dtype=dt) if cols == 0 else np.zeros((n, cols), dtype=dt))
            for name, (cols, dt) in _LAYOUT.items()}
        # Local names of the rows to fill: no dict look-ups in the loop.
        r_t, r_q, r_dq, r_tau = rec["t"], rec["q"], rec["dq"], rec["tau_L"]
        r_qr, r_qrn, r_icmd, r_ir = rec["q_r"], rec["q_r_next"], rec["i_r_cmd"], rec["i_r"]
        r_fua, r_fla, r_xhat = rec["f_e_ua"], rec["f_e_la"], rec["x_hat_h_la"]
        r_valid, r_en = rec["planner_valid"], rec["drive_enabled"]
        r_qt, r_dqt, r_taut = rec["q_true"], rec["dq_true"], rec["tau_L_true"]
        r_fua_t, r_fla_t = rec["f_ua"], rec["f_la"]
        r_xua, r_xla, r_xhua, r_xhla = rec["x_ua"], rec["x_la"], rec["x_h_ua"], rec["x_h_la"]
        r_dua, r_dla = rec["delta_ua"], rec["delta_la"]

        raw = plant.reset(hold=hold)
        if tare_samples > 0:
            # Taring draws fresh sensor noise from the plant's seeded generator.
            drivers.tare(np.array([plant.sample().support_v for _ in range(tare_samples)]))
        q_r = np.zeros(N_JOINTS)
        every = max(1, int(round(1.0 / t_s)))
        n_plan = self.planner_every
        delay = self.command_delay
        same_tick = self.same_tick_reference
        line = np.zeros((delay + 1, N_JOINTS))  # the last delay + 1 commands, by tick
        ref_delay = self.reference_delay
        refs = np.zeros((ref_delay, N_JOINTS))  # the planner's last ref_delay outputs, by tick
        out: _PlannerOutputLike | None = None
        limited = np.zeros(N_JOINTS)     # per joint: the direction its command was limited in
        for k in range(n):
            s = drivers.sense(raw.t, raw.encoder_counts, raw.torque_v, raw.support_v)
            if k == 0:
                planner.reset(s.q, s.dq)
                loop.reset(s.q, self.hold_torque(s.q))
                np.copyto(q_r, s.q)            # no reference yet: hold the first q
            plan_now = out is None or k % n_plan == 0
            if same_tick and plan_now:
                out = planner.step(s.q, s.dq, s.f_e_ua, s.f_e_la, limited=limited)
                np.copyto(q_r, out.q_r)
            i_cmd = loop.step(s.tau_L, s.dq, q_r, s.q)
            i_out = drivers.command(i_cmd)
            np.multiply(np.sign(i_cmd), loop.saturated | (i_out != i_cmd), out=limited)
            if delay:
                line[k % (delay + 1)] = i_out
                i_out = line[max(k - delay, 0) % (delay + 1)]
            if plan_now and not same_tick:
                out = planner.step(s.q, s.dq, s.f_e_ua, s.f_e_la, limited=limited)
            assert out is not None
            tr = raw.truth
            r_t[k] = raw.t
            r_q[k] = s.q
            r_dq[k] = s.dq
            r_tau[k] = s.tau_L
            r_qr[k] = q_r
            r_qrn[k] = out.q_r
            r_icmd[k] = i_cmd
            r_ir[k] = i_out
            r_fua[k] = s.f_e_ua
            r_fla[k] = s.f_e_la
            r_xhat[k] = out.x_hat_h_la
            r_valid[k] = out.valid
            r_en[k] = drivers.enabled
            r_qt[k] = tr.q
            r_dqt[k] = tr.dq
            r_taut[k] = tr.tau_L
            r_fua_t[k] = tr.f_ua
            r_fla_t[k] = tr.f_la
            r_xua[k] = tr.x_ua
            r_xla[k] = tr.x_la
            r_xhua[k] = tr.x_h_ua
            r_xhla[k] = tr.x_h_la
            r_dua[k] = tr.delta_ua
            r_dla[k] = tr.delta_la
            # joint_reference for tick k+1: the planner's output of tick k+1-ref_delay.
            refs[k % ref_delay] = out.q_r
            if k + 1 >= ref_delay:
                np.copyto(q_r, refs[(k + 1 - ref_delay) % ref_delay])
            if plant.drive_enabled != drivers.enabled:
                plant.drive_enabled = drivers.enabled   # hw/drive_enable
            raw = plant.step(i_out)
            if progress is not None and (k + 1) % every == 0:
                progress((k + 1) * t_s, n * t_s)
        return Recording(**rec, t_s=t_s,
                         trips=tuple(trip.describe() for trip in drivers.trips))
