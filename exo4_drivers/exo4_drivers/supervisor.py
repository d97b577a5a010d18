"""The drive supervisor: the last line between the control law and the motors.

Every i_r (V, the current reference of the CCDC drives, Sec. 4.3 / Fig. 6) passes here:

1. a non-finite i_r trips `non_finite_command` and writes zeros;
2. |i_r| is saturated at v_c_max (10 V, the converters' analog input range, Sec. 7) and
   the saturation duty (the fraction of commands clipped, per joint) is counted;
3. a command watchdog: once armed by the first accepted command after an enable, a raw
   sample that arrives more than `watchdog_periods` periods after the sample the last
   accepted command answered trips `watchdog` - zero commands, drives disabled.

4. soft walls (command side): within `soft_wall` rad of either end of a joint's Table C4
   range the part of i_r that drives the joint further towards that end is scaled down
   linearly, to zero at the end (`soft_wall_limit`); i_r away from the end passes.  The
   wall only takes the drive's own push away: gravity or the human can still move the
   joint to the end, where the joint_range check below makes a protective stop.  The
   fraction of commands the wall changed is counted per joint (`soft_wall_duty`).

Every raw sample runs the sample checks (`SAMPLE_CHECKS`, each one a named function):
non-finite q/dq/tau_L, joint range (Table C4, plus a margin: the protective stop at the
range end), joint velocity (joints.dq_max) and joint torque (the rated torque).  The
node's raw-signal checks (`ChannelMonitor`: non-finite, out-of-range and frozen analog
channels; the node's own encoder and stamp checks) come in as `raw_cause`; the names
are `RAW_CHECKS`.  An emergency stop (topic, service or the backend's hardware line)
and protective stops from other nodes (named trips, e.g. a support force over its
ISO/TS 15066 limit) trip too.

Frozen channels (`ChannelMonitor`): an analog channel (a torque or force sensor, after
the ADC) is frozen when its value has been bit-identical for `frozen_samples`
consecutive samples, it had changed at least once before (so a channel that never
moves, e.g. an unattached support in a noise-free simulation, is not flagged), and at
least one other channel of the same group changed within those samples (so a paused or
perfectly still noise-free simulation, where every channel stands, is not flagged).
Encoder counts are never checked this way: they are quantised and legitimately stand
still at rest.  False alarms: a conditioned analog channel with noise of sigma >= 1 LSB
repeats a reading with probability p <= 1/(2 sqrt(pi) sigma/LSB) ~ 0.28 per sample, so
N = 20 identical readings in a row have p^N < 1e-11 (rig.yaml: 2 mV torque-sensor
noise is ~6.5 LSB of a 16-bit +/-10 V ADC, p ~ 0.04 and p^20 ~ 1e-28).  A rig whose
channels are quieter than 1 LSB must raise frozen_samples or turn the check off.

A trip is latched: the drives stay disabled and every command is zero until `enable()`,
which re-arms only if the cause is gone (no e-stop input held, the latest sample passes
every enabled check, no protective stop within `protective_hold_periods`); a refusal
says what the operator must do (`OPERATOR_ACTION`).

Recovery enable: a joint resting at most `recovery_margin` rad outside its range (the
arm sagged there while the drives were off) does not lock the rig out.  If that is the
only cause, `enable()` re-arms in recovery: while such a joint is outside its range its
i_r may only push it back in, at most `recovery_fraction` v_c_max, its joint_velocity
limit is `recovery_dq`, and it trips joint_range if it goes further than
`recovery_margin` out; once every joint is back in range the normal checks hold again
(as an industrial controller lets an operator jog out of a soft limit).

The watchdog counts raw samples, not seconds: in lockstep the samples come in sim time
and in free-running at t_s, so N periods mean the same in both, and a paused simulation
does not trip it.  (The drive node adds a wall-clock backstop for a sample that waits
for its command, which is what a dead controller looks like in lockstep.)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from exo4_description.params import rig_value
from exo4_description.validate import frozen_array
from numpy.typing import ArrayLike, NDArray

from exo4_description.config import N_JOINTS, RigConfig

from . import kernels
from .errors import DriversConfigError
from .trips import (
    EMERGENCY_STOP,
    ENCODER_INVALID,
    JOINT_RANGE,
    JOINT_TORQUE,
    JOINT_VELOCITY,
    NON_FINITE_COMMAND,
    NON_FINITE_SENSOR,
    SENSOR_FROZEN,
    SENSOR_OUT_OF_RANGE,
    SENSOR_STALE,
    WATCHDOG,
    Trip,
)

__all__ = ["DriveState", "SupervisorParams", "Supervisor", "SampleCheck", "SAMPLE_CHECKS",
           "RAW_CHECKS", "ALL_CHECKS", "OPERATOR_ACTION", "operator_action", "saturate",
           "soft_wall_limit", "ChannelCheckParams", "ChannelMonitor"]

Vec = NDArray[np.float64]
_ZERO = np.zeros(N_JOINTS)
_ZERO.setflags(write=False)


class DriveState(StrEnum):
    """DISABLED: not enabled (start-up or on request); WAITING: enabled, no command yet,
    watchdog not armed; RUNNING: commands pass; TRIPPED: latched stop."""

    DISABLED = "disabled"
    WAITING = "waiting"
    RUNNING = "running"
    TRIPPED = "tripped"


@dataclass(frozen=True)
class SupervisorParams:
    """Limits of the supervisor.  Arrays are per joint q1..q4."""

    v_c_max: Vec                 # (4,) V, |i_r| saturation
    watchdog_periods: int        # N >= 1 control periods
    q_min: Vec                   # (4,) rad, D-H range (Table C4)
    q_max: Vec                   # (4,) rad
    range_margin: float          # rad beyond the range before joint_range trips
    dq_trip: Vec                 # (4,) rad/s, joint_velocity trips above
    tau_trip: Vec                # (4,) Nm, joint_torque trips above
    checks: frozenset[str]       # enabled checks (names in ALL_CHECKS)
    protective_hold_periods: int  # periods a protective stop blocks re-enable
    soft_wall: float = 0.0       # rad, command-limiting zone ahead of each range end; 0 = off
    recovery_margin: float = 0.0  # rad outside the range a recovery enable accepts; 0 = off
    recovery_fraction: float = 1.0  # of v_c_max: |i_r| of a joint in recovery (1 = v_c_max)
    recovery_dq: float = math.inf  # rad/s, joint_velocity limit in recovery (inf = dq_trip)

    def __post_init__(self) -> None:
        for key in ("v_c_max", "q_min", "q_max", "dq_trip", "tau_trip"):
            arr = frozen_array(getattr(self, key), (N_JOINTS,), key)
            object.__setattr__(self, key, arr)
        for key in ("v_c_max", "dq_trip", "tau_trip"):
            if np.any(getattr(self, key) <= 0):
                raise DriversConfigError(f"{key}: every value must be > 0, got "
                                         f"{getattr(self, key).tolist()}")
        if np.any(self.q_min >= self.q_max):
            raise DriversConfigError("q_min must be < q_max on every joint")
        if not (isinstance(self.watchdog_periods, int) and self.watchdog_periods >= 1):
            raise DriversConfigError(f"watchdog_periods: expected an integer >= 1, got "
                                     f"{self.watchdog_periods!r}")
        if not (isinstance(self.protective_hold_periods, int)
                and self.protective_hold_periods >= 0):
            raise DriversConfigError(f"protective_hold_periods: expected an integer >= 0, got "
                                     f"{self.protective_hold_periods!r}")
        if not (math.isfinite(self.range_margin) and self.range_margin >= 0):
            raise DriversConfigError(f"range_margin: expected a finite value >= 0 rad, got "
                                     f"{self.range_margin}")
        width = float(np.min(self.q_max - self.q_min))
        if not (math.isfinite(self.soft_wall) and 0 <= self.soft_wall < 0.5 * width):
            raise DriversConfigError(f"soft_wall: expected 0 <= soft_wall < half the narrowest "
                                     f"joint range ({0.5 * width:.4f} rad), got {self.soft_wall}")
        if not (math.isfinite(self.recovery_margin) and 0 <= self.recovery_margin <= 0.5):
            raise DriversConfigError(f"recovery_margin: expected 0 <= value <= 0.5 rad, got "
                                     f"{self.recovery_margin}")
        if not (0 < self.recovery_fraction <= 1):
            raise DriversConfigError(f"recovery_fraction: expected 0 < value <= 1, got "
                                     f"{self.recovery_fraction}")
        if not self.recovery_dq > 0:
            raise DriversConfigError(f"recovery_dq: expected a value > 0 rad/s, got "
                                     f"{self.recovery_dq}")
        checks = frozenset(self.checks)
        unknown = checks - set(ALL_CHECKS)
        if unknown:
            raise DriversConfigError(f"checks: unknown {sorted(unknown)}; known are "
                                     f"{list(ALL_CHECKS)}")
        object.__setattr__(self, "checks", checks)

    @classmethod
    def from_rig(cls, rig: RigConfig, *, watchdog_periods: int | None = None,
                 range_margin: float = 0.0,
                 dq_trip: ArrayLike | None = None, tau_trip: ArrayLike | None = None,
                 v_c_max: ArrayLike | None = None, checks: Iterable[str] | None = None,
                 protective_hold_periods: int = 100,
                 soft_wall: float | None = None,
                 recovery_margin: float | None = None) -> SupervisorParams:
        """Defaults from rig.yaml: v_c_max of each joint's drive, the Table C4 range,
        joints.dq_max and tau_rated as the trip levels, joints.soft_wall_deg,
        drivers.watchdog_periods, the joints.recovery_* limits; every check of
        ALL_CHECKS."""
        rec = rig.joints
        return cls(
            v_c_max=np.array([d.v_c_max for d in rig.drives]) if v_c_max is None
            else np.asarray(v_c_max, dtype=np.float64),
            watchdog_periods=(rig_value(rig, "drivers.watchdog_periods")
                              if watchdog_periods is None else watchdog_periods),
            q_min=rig.joints.q_min, q_max=rig.joints.q_max,
            range_margin=range_margin,
            dq_trip=rig.joints.dq_max if dq_trip is None else np.asarray(dq_trip, float),
            tau_trip=rig.joints.tau_rated if tau_trip is None else np.asarray(tau_trip, float),
            checks=frozenset(ALL_CHECKS if checks is None else checks),
            protective_hold_periods=protective_hold_periods,
            soft_wall=float(rig.joints.soft_wall if soft_wall is None else soft_wall),
            recovery_margin=float(rec.recovery_margin if recovery_margin is None
                                  else recovery_margin),
            recovery_fraction=float(rec.recovery_fraction), recovery_dq=float(rec.recovery_dq))


SampleCheck = Callable[[SupervisorParams, Vec, Vec, Vec], Trip | None]


def _run_checks(p: SupervisorParams, q: Vec, dq: Vec, tau_L: Vec) -> Trip | None:
    """The first failing enabled sample check (SAMPLE_CHECKS order), or None."""
    for name, check in SAMPLE_CHECKS.items():
        if name in p.checks:
            cause = check(p, q, dq, tau_L)
            if cause is not None:
                return cause
    return None


def _first(mask: NDArray[np.bool_]) -> int:
    return int(np.argmax(mask))


def _check_finite(p: SupervisorParams, q: Vec, dq: Vec, tau_L: Vec) -> Trip | None:
    for label, arr, unit in (("q", q, "rad"), ("dq", dq, "rad/s"), ("tau_L", tau_L, "Nm")):
        bad = ~np.isfinite(arr)
        if bad.any():
            j = _first(bad)
            return Trip(NON_FINITE_SENSOR, float(arr[j]), unit, j, detail=label)
    return None


def _check_range(p: SupervisorParams, q: Vec, dq: Vec, tau_L: Vec) -> Trip | None:
    bad = (q < p.q_min - p.range_margin) | (q > p.q_max + p.range_margin)
    if bad.any():
        j = _first(bad)
        return Trip(JOINT_RANGE, float(q[j]), "rad", j,
                    detail=f"range [{p.q_min[j]:.4f}, {p.q_max[j]:.4f}] rad "
                           f"+/- {p.range_margin:g}")
    return None


def _check_velocity(p: SupervisorParams, q: Vec, dq: Vec, tau_L: Vec) -> Trip | None:
    bad = np.abs(dq) > p.dq_trip
    if bad.any():
        j = _first(bad)
        return Trip(JOINT_VELOCITY, float(dq[j]), "rad/s", j, detail=f"limit {p.dq_trip[j]:g}")
    return None


def _check_torque(p: SupervisorParams, q: Vec, dq: Vec, tau_L: Vec) -> Trip | None:
    bad = np.abs(tau_L) > p.tau_trip
    if bad.any():
        j = _first(bad)
        return Trip(JOINT_TORQUE, float(tau_L[j]), "Nm", j, detail=f"limit {p.tau_trip[j]:g}")
    return None


# Order matters: the first failing check names the trip (non-finite before range, ...).
SAMPLE_CHECKS: Mapping[str, SampleCheck] = {
    NON_FINITE_SENSOR: _check_finite,
    JOINT_RANGE: _check_range,
    JOINT_VELOCITY: _check_velocity,
    JOINT_TORQUE: _check_torque,
}


# The node's raw-signal checks (ChannelMonitor, encoder counts, stamps); they reach the
# supervisor as `raw_cause` or `sensor_fault`.  NON_FINITE_SENSOR is always on.
RAW_CHECKS = (SENSOR_OUT_OF_RANGE, SENSOR_FROZEN, SENSOR_STALE, ENCODER_INVALID)
ALL_CHECKS = (*SAMPLE_CHECKS, *RAW_CHECKS)


# What the operator must do before the next ~/enable, by the cause that refuses it.
OPERATOR_ACTION: Mapping[str, str] = {
    EMERGENCY_STOP: "release the emergency stop (button, or emergency_stop False), then "
                    "call ~/enable",
    JOINT_RANGE: "with the drives off, move the joint back towards its range by hand "
                 "(a recovery enable takes it from up to recovery_margin outside), then "
                 "call ~/enable",
    JOINT_VELOCITY: "the arm is still moving: wait until it is at rest, then call ~/enable",
    JOINT_TORQUE: "a joint is loaded beyond its rated torque: relieve it (the wearer's "
                  "push, an obstacle, the arm resting on an end stop), then call ~/enable",
    NON_FINITE_SENSOR: "check the sensor and its cabling; ~/enable once its readings are "
                       "valid",
    SENSOR_OUT_OF_RANGE: "check the sensor and its cabling (or relieve an overloaded "
                         "support); ~/enable once its readings are in range",
    SENSOR_FROZEN: "check the sensor and its cabling; ~/enable once it reads again",
    SENSOR_STALE: "check the data acquisition (samples do not advance); ~/enable once "
                  "they do",
    ENCODER_INVALID: "check the encoder and its cabling; ~/enable once the counts are "
                     "valid",
}


def operator_action(name: str) -> str:
    """What to do about a cause named `name` before calling ~/enable again."""
    return OPERATOR_ACTION.get(name, "remove the cause, then call ~/enable")


def saturate(i_r: Vec, v_c_max: Vec) -> tuple[Vec, NDArray[np.bool_]]:
    """(clip(i_r, -v_c_max, v_c_max), which joints were clipped)."""
    return np.clip(i_r, -v_c_max, v_c_max), np.abs(i_r) > v_c_max


def soft_wall_limit(i_r: Vec, q: Vec, q_min: Vec, q_max: Vec, width: float
                    ) -> tuple[Vec, NDArray[np.bool_]]:
    """Command-side soft walls: (limited i_r (4,) V, which joints were limited).

    Positive i_r drives q up (i_r = (h_c/k_t) tau_r, tau_r = c eta (q_r - q), eq. 18/25).
    The part pushing towards the nearer range end is scaled by the distance to that end
    over `width` (1 at `width` rad from the end, 0 at and beyond it); the part pushing
    away is not touched.  width = 0 returns i_r unchanged.
    """
    if width <= 0:
        return i_r, np.zeros(i_r.shape, dtype=bool)
    up = np.clip((q_max - q) / width, 0.0, 1.0)
    down = np.clip((q - q_min) / width, 0.0, 1.0)
    out = np.where(i_r > 0, i_r * up, i_r * down)
    return out, out != i_r


@dataclass(frozen=True)
class ChannelCheckParams:
    """Raw-signal checks of one group of analog channels (e.g. the 4 torque sensors)."""

    names: tuple[str, ...]       # channel names, for the trip details
    frozen_samples: int          # N identical readings make a frozen channel; 0 = off
    analog_range: float          # V, |v| >= this is at/beyond the input range; inf = off
    unit: str = "V"

    def __post_init__(self) -> None:
        names = tuple(self.names)
        if not names or len(set(names)) != len(names):
            raise DriversConfigError(f"ChannelCheckParams: distinct channel names expected, "
                                     f"got {list(names)}")
        object.__setattr__(self, "names", names)
        if not (isinstance(self.frozen_samples, int) and self.frozen_samples >= 0):
            raise DriversConfigError(f"frozen_samples: expected an integer >= 0 (0 = off), got "
                                     f"{self.frozen_samples!r}")
        if not (self.analog_range > 0):   # inf is allowed: the check is off
            raise DriversConfigError(f"analog_range: expected > 0 V (inf = off), got "
                                     f"{self.analog_range}")


class ChannelMonitor:
    """Non-finite, out-of-range and frozen analog channels (module docstring).

    `update(v)` once per raw sample; the first failing channel as a Trip, or None.
    Order: non_finite_sensor, sensor_out_of_range, sensor_frozen.  A non-finite sample
    does not change the frozen-run state (it is not a reading).
    """

    def __init__(self, params: ChannelCheckParams, *, compiled: bool | None = None) -> None:
        """compiled: run `update` as one compiled call (default: when numba is
        installed); False = the numpy reference path."""
        n = len(params.names)
        self._compiled = kernels.COMPILED if compiled is None else bool(
            compiled and kernels.COMPILED)
        if self._compiled:
            kernels.warm_up()
        self._params = params
        self._n = n
        self._last = np.zeros(n)
        self._same = np.zeros(n, dtype=np.int64)      # readings equal to the previous one
        self._armed = np.zeros(n, dtype=bool)          # has changed at least once
        self._changed_k = np.full(n, -(2 ** 62), dtype=np.int64)  # sample of the last change
        self._k = -1

    @property
    def params(self) -> ChannelCheckParams:
        return self._params

    @params.setter
    def params(self, value: ChannelCheckParams) -> None:
        if len(value.names) != self._n:
            raise DriversConfigError(f"ChannelMonitor: {self._n} channels, got params for "
                                     f"{len(value.names)}")
        self._params = value

    def reset(self) -> None:
        """Forget the history (the next reading starts a new run on every channel)."""
        self._same[:] = 0
        self._armed[:] = False
        self._changed_k[:] = -(2 ** 62)
        self._k = -1

    def update(self, v: Vec) -> Trip | None:
        p = self._params
        if self._compiled:
            self._k, code, j = kernels.channel_update(
                v, self._last, self._same, self._armed, self._changed_k, self._k,
                p.analog_range, p.frozen_samples)
            if code == kernels.OK:
                return None
            if code == kernels.NON_FINITE:
                return Trip(NON_FINITE_SENSOR, float(v[j]), p.unit, j, detail=p.names[j])
            if code == kernels.RAILED:
                return self._railed(v, j)
            return self._frozen(v, j)
        finite = np.isfinite(v)
        if not finite.all():
            j = _first(~finite)
            return Trip(NON_FINITE_SENSOR, float(v[j]), p.unit, j, detail=p.names[j])
        self._k += 1
        k = self._k
        if k > 0:
            changed = v != self._last
            self._same = np.where(changed, 0, self._same + 1)
            self._armed |= changed
            self._changed_k[changed] = k
        np.copyto(self._last, v)
        railed = np.abs(v) >= p.analog_range
        if railed.any():
            return self._railed(v, _first(railed))
        N = p.frozen_samples
        if N > 0 and k >= N:
            recent = (k - self._changed_k) < N
            others = int(recent.sum()) - recent
            frozen = self._armed & (self._same >= N) & (others > 0)
            if frozen.any():
                return self._frozen(v, _first(frozen))
        return None

    def _railed(self, v: Vec, j: int) -> Trip:
        p = self._params
        return Trip(SENSOR_OUT_OF_RANGE, float(v[j]), p.unit, j,
                    detail=f"{p.names[j]}: at or beyond the +/-{p.analog_range:g} "
                           f"{p.unit} input range")

    def _frozen(self, v: Vec, j: int) -> Trip:
        p = self._params
        return Trip(SENSOR_FROZEN, float(v[j]), p.unit, j,
                    detail=f"{p.names[j]}: bit-identical for {int(self._same[j])} "
                           f"samples while other channels change")


class Supervisor:
    """State machine of the drive supervisor (see the module docstring).

    Call `on_sample(k, q, dq, tau_L)` for every raw sample k (consecutive integers) and
    `on_command(i_r, age)` for every command, where `age` is how many samples older than
    the latest one the sample it answers is (0 = the latest; None = unknown).
    """

    def __init__(self, params: SupervisorParams, *, enabled: bool = False,
                 compiled: bool | None = None) -> None:
        """compiled: pass a sample that meets every check with one compiled call
        (default: when numba is installed); the named checks run only otherwise."""
        self._compiled = kernels.COMPILED if compiled is None else bool(
            compiled and kernels.COMPILED)
        if self._compiled:
            kernels.warm_up()
        self._bounds: tuple[SupervisorParams, Vec, Vec] | None = None
        self._params = params
        self._state = DriveState.WAITING if enabled else DriveState.DISABLED
        self._trip: Trip | None = None
        self._trip_count = 0
        self._k = -1                       # index of the latest raw sample
        self._k_fresh = -1                 # sample answered by the last accepted command
        self._cause: Trip | None = None    # the latest sample's failing check, if any
        self._estop_inputs: dict[str, bool] = {}
        self._k_protective: int | None = None
        self.commands = 0                  # accepted (fresh) commands since start
        self.stale_commands = 0            # refused: too old or answering an unknown sample
        self.non_finite_commands = 0
        self._sat_total = np.zeros(N_JOINTS, dtype=np.int64)
        self._n_total = 0
        self._sat_window = np.zeros(N_JOINTS, dtype=np.int64)
        self._n_window = 0
        self._q: Vec | None = None         # latest finite q (rad), for the soft walls
        self._wall_total = np.zeros(N_JOINTS, dtype=np.int64)
        self._wall_window = np.zeros(N_JOINTS, dtype=np.int64)
        self._n_wall_window = 0
        # Recovery (module docstring): the joints outside their range, the limits then.
        self._recovery: NDArray[np.bool_] | None = None
        self._recovery_params: SupervisorParams | None = None
        self._recovery_cause: Trip | None = None   # the latest sample under those limits
        self._recovery_mask = np.zeros(N_JOINTS, dtype=bool)
        self._recovery_out = np.zeros(N_JOINTS, dtype=bool)  # outside at the enable

    # --- state ---------------------------------------------------------------------
    @property
    def params(self) -> SupervisorParams:
        return self._params

    @params.setter
    def params(self, value: SupervisorParams) -> None:
        self._params = value

    @property
    def state(self) -> DriveState:
        return self._state

    @property
    def running(self) -> bool:
        """True when commands pass to the drives."""
        return self._state is DriveState.RUNNING

    @property
    def enabled(self) -> bool:
        """True in WAITING and RUNNING (the drive-enable line is on)."""
        return self._state in (DriveState.WAITING, DriveState.RUNNING)

    @property
    def trip(self) -> Trip | None:
        """The latched trip (the first cause since the last enable), or None."""
        return self._trip

    @property
    def recovering(self) -> bool:
        """True while a recovery enable drives joints back into their range."""
        return self._recovery is not None

    @property
    def trip_count(self) -> int:
        return self._trip_count

    @property
    def cause(self) -> Trip | None:
        """The latest sample's failing check (present even while disabled)."""
        return self._cause

    @property
    def sample_index(self) -> int:
        return self._k

    def saturation_duty(self) -> Vec:
        """(4,) fraction of accepted commands clipped at v_c_max, since the start."""
        return self._sat_total / self._n_total if self._n_total else np.zeros(N_JOINTS)

    def take_window_saturation_duty(self) -> Vec:
        """(4,) the same since the previous call (e.g. per diagnostics period); resets."""
        duty = self._sat_window / self._n_window if self._n_window else np.zeros(N_JOINTS)
        self._sat_window[:] = 0
        self._n_window = 0
        return duty

    def soft_wall_duty(self) -> Vec:
        """(4,) fraction of accepted commands a soft wall changed, since the start."""
        return self._wall_total / self._n_total if self._n_total else np.zeros(N_JOINTS)

    def take_window_soft_wall_duty(self) -> Vec:
        """(4,) the same since the previous call; resets."""
        n = self._n_wall_window
        duty = self._wall_window / n if n else np.zeros(N_JOINTS)
        self._wall_window[:] = 0
        self._n_wall_window = 0
        return duty

    # --- events --------------------------------------------------------------------
    def trip_now(self, trip: Trip) -> bool:
        """Latch `trip` (first cause wins); True if it stopped running/waiting drives."""
        self._trip_count += 1
        if self._state is DriveState.TRIPPED:
            return False
        was_enabled = self.enabled
        if trip.sample < 0:
            trip = Trip(trip.name, trip.value, trip.unit, trip.index, self._k, trip.detail)
        self._trip = trip
        self._state = DriveState.TRIPPED
        self._recovery = self._recovery_params = None
        return was_enabled

    def on_sample(self, k: int, q: Vec, dq: Vec, tau_L: Vec, *,
                  raw_cause: Trip | None = None) -> Trip | None:
        """Run the sample checks and the watchdog for raw sample `k`; the new trip if any.

        raw_cause: the node's raw-signal check result for this sample (it wins over the
        sample checks, whose input it invalidates); like them it blocks `enable()` while
        it lasts.
        """
        self._k = k
        if self._recovery is not None and np.all(np.isfinite(q)):
            back = self._recovery & ~self._near_end(q)
            inside = self._recovery_out & ~self._outside(q)
            if back.any() or inside.any():  # margin inside its range again: normal checks
                self._recovery = self._recovery & ~back
                self._recovery_out = self._recovery_out & ~inside & self._recovery
                self._recovery_params = self._recovery_limits(self._recovery,
                                                              self._recovery_out)
                if not self._recovery.any():
                    self._recovery = self._recovery_params = None
        p = self._params if self._recovery_params is None else self._recovery_params
        cause = raw_cause
        if cause is None and not self._all_clear(p, q, dq, tau_L):
            cause = _run_checks(p, q, dq, tau_L)
        self._recovery_cause = None
        if cause is not None and cause.name == JOINT_RANGE and raw_cause is None \
                and self._params.recovery_margin > 0:
            # Would a recovery enable be allowed? (the joints out of range, their limits)
            self._recovery_mask = self._near_end(q)
            self._recovery_cause = _run_checks(
                self._recovery_limits(self._recovery_mask, self._outside(q)), q, dq, tau_L)
        self._cause = cause
        if cause is None or cause.name not in (NON_FINITE_SENSOR, *RAW_CHECKS):
            if np.isfinite(q).all():
                self._q = q.copy()
        if not self.enabled:
            return None
        if cause is not None:
            self.trip_now(cause)
            return self._trip
        if self._state is DriveState.RUNNING and k - self._k_fresh > p.watchdog_periods:
            self.trip_now(Trip(WATCHDOG, float(k - self._k_fresh), "periods",
                               detail=f"no fresh command for more than {p.watchdog_periods}"))
            return self._trip
        return None

    def _all_clear(self, p: SupervisorParams, q: Vec, dq: Vec, tau_L: Vec) -> bool:
        """Compiled: True when every sample check passes (kernels.sample_all_clear);
        False means "run the named checks" (always, on the numpy path)."""
        if not self._compiled:
            return False
        b = self._bounds
        if b is None or b[0] is not p:
            b = self._bounds = (p, p.q_min - p.range_margin, p.q_max + p.range_margin)
        return bool(kernels.sample_all_clear(q, dq, tau_L, b[1], b[2], p.dq_trip,
                                             p.tau_trip))

    def on_command(self, i_r: Vec, age: int | None) -> Vec | None:
        """The i_r (4,) V to write for a command answering the sample `age` periods back.

        None: the command is stale (older than the watchdog window, or answering an
        unknown sample) and must not be written.  Zeros unless running.
        """
        p = self._params
        if age is None or age < 0 or age >= p.watchdog_periods:
            self.stale_commands += 1
            return None
        finite = np.isfinite(i_r)
        if not finite.all():
            self.non_finite_commands += 1
            j = _first(~finite)
            if self.enabled:
                self.trip_now(Trip(NON_FINITE_COMMAND, float(i_r[j]), "V", j))
            return _ZERO
        if not self.enabled:
            return _ZERO
        if self._recovery is not None and self._q is not None:
            # Only back into the range, at most recovery_fraction v_c_max.
            lim = p.recovery_fraction * p.v_c_max
            below, above = self._q < p.q_min, self._q > p.q_max
            out_ = self._recovery_out & (below | above)
            i_r = np.where(out_, np.clip(i_r, -lim, lim), i_r)
            i_r = np.where(out_ & below, np.maximum(i_r, 0.0), i_r)
            i_r = np.where(out_ & above, np.minimum(i_r, 0.0), i_r)
        self._state = DriveState.RUNNING
        self._k_fresh = self._k - age
        self.commands += 1
        out, clipped = saturate(i_r, p.v_c_max)
        self._sat_total += clipped
        self._sat_window += clipped
        self._n_total += 1
        self._n_window += 1
        self._n_wall_window += 1
        if p.soft_wall > 0 and self._q is not None:
            out, walled = soft_wall_limit(out, self._q, p.q_min, p.q_max, p.soft_wall)
            self._wall_total += walled
            self._wall_window += walled
        return out

    def sensor_fault(self, trip: Trip) -> bool:
        """A raw-signal fault found outside `on_sample` (e.g. a stamp that does not
        advance): latch it if enabled, and keep it as the cause (blocking `enable()`)
        until the next good sample.  True if it stopped running/waiting drives."""
        self._cause = trip
        if not self.enabled:
            return False
        return self.trip_now(trip)

    def emergency_stop(self, source: str, active: bool = True, *, hold: bool = True) -> bool:
        """An e-stop from `source` ("topic", "service", "backend"); True if it tripped now.

        With hold=True the input stays active until called with active=False (a line or a
        latched topic); a momentary one (a service call) uses hold=False.
        """
        if hold:
            self._estop_inputs[source] = active
        if active:
            return self.trip_now(Trip(EMERGENCY_STOP, 1.0, "", detail=source))
        return False

    def protective_stop(self, name: str, value: float, *, detail: str = "") -> bool:
        """A named trip from another node; blocks re-enable for protective_hold_periods."""
        self._k_protective = self._k
        return self.trip_now(Trip(name, value, "", detail=detail or "protective_stop"))

    def enable(self) -> tuple[bool, str]:
        """Re-enable after a stop if its cause is gone: (done, reason).  A refusal says
        what the operator must do; a joint just outside its range gives a recovery enable
        (module docstring)."""
        held = [s for s, on in self._estop_inputs.items() if on]
        if held:
            return False, (f"emergency stop still active ({', '.join(sorted(held))}): "
                           f"{operator_action(EMERGENCY_STOP)}")
        if self.enabled:
            return True, f"already {self._state.value}"
        recovery = False
        if self._cause is None and self._params.recovery_margin > 0 and self._q is not None:
            near = self._near_end(self._q)
            if near.any():                 # at a range end: it may sag past it at once
                self._recovery_mask = near
                recovery = True
        if self._cause is not None:
            if self._cause.name != JOINT_RANGE or self._params.recovery_margin <= 0:
                return False, (f"cause still present: {self._cause.describe()}; "
                               f"{operator_action(self._cause.name)}")
            rc = self._recovery_cause
            if rc is not None:
                action = (f"{operator_action(rc.name)}" if rc.name != JOINT_RANGE else
                          f"it is more than recovery_margin {self._params.recovery_margin:g} "
                          f"rad outside; {operator_action(JOINT_RANGE)}")
                return False, (f"cause still present: {self._cause.describe()}, no recovery "
                               f"enable ({rc.describe()}): {action}")
            recovery = True
        hold = self._params.protective_hold_periods
        if self._k_protective is not None and self._k - self._k_protective < hold:
            return False, (f"a protective stop arrived {self._k - self._k_protective} periods "
                           f"ago (< {hold}); its cause may still be present: wait until it "
                           f"is gone (e.g. relieve the support), then call ~/enable")
        cleared = self._trip
        self._trip = None
        self._state = DriveState.WAITING
        if recovery:
            self._recovery = self._recovery_mask.copy()
            self._recovery_out = self._recovery & (self._outside(self._q) if self._q is not None
                                                   else self._recovery)
            self._recovery_params = self._recovery_limits(self._recovery, self._recovery_out)
            joints = ", ".join(str(int(j)) for j in np.flatnonzero(self._recovery))
            return True, (f"recovery enable: joint(s) {joints} outside the range may only be "
                          f"driven back in (|i_r| <= {self._params.recovery_fraction:g} v_c_max, "
                          f"|dq| <= {self._params.recovery_dq:g} rad/s)"
                          + (f", cleared {cleared.describe()}" if cleared else ""))
        return True, "enabled" + (f", cleared {cleared.describe()}" if cleared else "")

    def _near_end(self, q: Vec) -> NDArray[np.bool_]:
        """Joints outside their range or less than recovery_margin inside it."""
        p = self._params
        m = p.recovery_margin
        return (q < p.q_min + m) | (q > p.q_max - m)

    def _outside(self, q: Vec) -> NDArray[np.bool_]:
        p = self._params
        return (q < p.q_min) | (q > p.q_max)

    def _recovery_limits(self, mask: NDArray[np.bool_], out: NDArray[np.bool_]
                         ) -> SupervisorParams:
        """The sample-check limits of a recovery enable: the range widened by
        recovery_margin for the joints in `mask`, |dq| <= recovery_dq for those `out`."""
        p = self._params
        m = p.recovery_margin
        return dataclasses.replace(
            p, q_min=np.where(mask, p.q_min - m, p.q_min),
            q_max=np.where(mask, p.q_max + m, p.q_max),
            dq_trip=np.where(out, np.minimum(p.dq_trip, p.recovery_dq), p.dq_trip))

    def disable(self) -> None:
        """Disable on request (not a trip; `enable()` re-enables)."""
        if self._state is not DriveState.TRIPPED:
            self._state = DriveState.DISABLED
        self._recovery = self._recovery_params = None
