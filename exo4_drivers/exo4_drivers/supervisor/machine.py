"""The drive supervisor's state machine (`Supervisor`): trips, latching, enable.

A trip is latched: the drives stay disabled and every command is zero until `enable()`,
which re-arms only if the cause is gone (no e-stop input held, the latest sample passes
every enabled check, no protective stop and no enable interlock (a support still moving:
`enable_interlock`) within `protective_hold_periods`); a refusal
says what the operator must do (`OPERATOR_ACTION`), and a joint just outside its range
gives a recovery enable (`recovery`).  The watchdog counts raw samples, not seconds.
"""

from __future__ import annotations

from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

from exo4_description.config import N_JOINTS

from .. import kernels
from ..trips import (
    EMERGENCY_STOP,
    JOINT_RANGE,
    NON_FINITE_COMMAND,
    NON_FINITE_SENSOR,
    WATCHDOG,
    Trip,
)
from .checks import RAW_CHECKS, Vec, first, operator_action, run_checks
from .command_limits import saturate, soft_wall_limit
from .params import SupervisorParams
from .recovery import near_end, outside, recovery_command, recovery_limits

__all__ = ["DriveState", "Supervisor"]

_ZERO = np.zeros(N_JOINTS)
_ZERO.setflags(write=False)


def _first_non_finite(v: Vec) -> int:
    """Index of the first non-finite element of v, or -1 (the numpy path)."""
    finite = np.isfinite(v)
    return -1 if finite.all() else first(~finite)


class DriveState(StrEnum):
    """DISABLED: not enabled (start-up or on request); WAITING: enabled, no command yet,
    watchdog not armed; RUNNING: commands pass; TRIPPED: latched stop."""

    DISABLED = "disabled"
    WAITING = "waiting"
    RUNNING = "running"
    TRIPPED = "tripped"


class Supervisor:
    """State machine of the drive supervisor (see the module docstring).

    Call `on_sample(k, q, dq, tau_L)` for every raw sample k (consecutive integers) and
    `on_command(i_r, age)` for every command, where `age` is how many samples older than
    the latest one the sample it answers is (0 = the latest; None = unknown).
    """

    def __init__(self, params: SupervisorParams, *, enabled: bool = False,
                 compiled: bool | None = None) -> None:
        """compiled: pass a sample that meets every check with one compiled call (the
        named checks run only otherwise), and check and limit a command with two
        (default: when numba is installed); False = the numpy reference path."""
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
        self._interlock: tuple[int, str] | None = None   # (sample, reason): enable_interlock
        self.commands = 0                  # accepted (fresh) commands since start
        self.stale_commands = 0            # refused: too old or answering an unknown sample
        self.non_finite_commands = 0
        self._sat_total = np.zeros(N_JOINTS, dtype=np.int64)
        self._n_total = 0
        self._sat_window = np.zeros(N_JOINTS, dtype=np.int64)
        self._n_window = 0
        self._q: Vec | None = None         # latest finite q (rad), for the soft walls
        self._no_q = np.zeros(N_JOINTS)    # stands in for q (writable: one kernel type)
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
        q_finite = self._first_non_finite(q) < 0
        if self._recovery is not None and q_finite:
            back = self._recovery & ~near_end(self._params, q)
            inside = self._recovery_out & ~outside(self._params, q)
            if back.any() or inside.any():  # margin inside its range again: normal checks
                self._recovery = self._recovery & ~back
                self._recovery_out = self._recovery_out & ~inside & self._recovery
                self._recovery_params = recovery_limits(self._params, self._recovery,
                                                        self._recovery_out)
                if not self._recovery.any():
                    self._recovery = self._recovery_params = None
        p = self._params if self._recovery_params is None else self._recovery_params
        cause = raw_cause
        if cause is None and not self._all_clear(p, q, dq, tau_L):
            cause = run_checks(p, q, dq, tau_L)
        self._recovery_cause = None
        if cause is not None and cause.name == JOINT_RANGE and raw_cause is None \
                and self._params.recovery_margin > 0:
            # Would a recovery enable be allowed? (the joints out of range, their limits)
            p0 = self._params
            self._recovery_mask = near_end(p0, q)
            self._recovery_cause = run_checks(
                recovery_limits(p0, self._recovery_mask, outside(p0, q)), q, dq, tau_L)
        self._cause = cause
        if cause is None or cause.name not in (NON_FINITE_SENSOR, *RAW_CHECKS):
            if q_finite:
                if self._q is None:
                    self._q = q.copy()
                else:
                    np.copyto(self._q, q)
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

    def _first_non_finite(self, v: Vec) -> int:
        """Index of the first non-finite element of v, or -1 (compiled for a float64
        (4,) array)."""
        if self._compiled and type(v) is np.ndarray and v.dtype == np.float64 \
                and v.shape == (N_JOINTS,):
            return int(kernels.first_non_finite(v))
        return _first_non_finite(v)

    def on_command(self, i_r: Vec, age: int | None, *, out: Vec | None = None
                   ) -> Vec | None:
        """The i_r (4,) V to write for a command answering the sample `age` periods back.

        None: the command is stale (older than the watchdog window, or answering an
        unknown sample) and must not be written.  Zeros (a shared read-only array) unless
        running.  out: a float64 (4,) array to write a passed command into (and return);
        else a new array.
        """
        p = self._params
        if age is None or age < 0 or age >= p.watchdog_periods:
            self.stale_commands += 1
            return None
        fast = self._compiled and type(i_r) is np.ndarray and i_r.dtype == np.float64 \
            and i_r.shape == (N_JOINTS,)
        j = self._first_non_finite(i_r)
        if j >= 0:
            self.non_finite_commands += 1
            if self.enabled:
                self.trip_now(Trip(NON_FINITE_COMMAND, float(i_r[j]), "V", j))
            return _ZERO
        if not self.enabled:
            return _ZERO
        if self._recovery is not None and self._q is not None:
            i_r = recovery_command(p, i_r, self._q, self._recovery_out)
        self._state = DriveState.RUNNING
        self._k_fresh = self._k - age
        self.commands += 1
        self._n_total += 1
        self._n_window += 1
        self._n_wall_window += 1
        q = self._q
        walls = p.soft_wall > 0 and q is not None
        if fast:
            res = np.empty(N_JOINTS) if out is None else out
            kernels.command_limits(i_r, p.v_c_max, self._no_q if q is None else q, p.q_min,
                                   p.q_max, p.soft_wall if walls else 0.0, res,
                                   self._sat_total, self._sat_window, self._wall_total,
                                   self._wall_window)
            return res
        limited, clipped = saturate(i_r, p.v_c_max)
        self._sat_total += clipped
        self._sat_window += clipped
        if walls and q is not None:
            limited, walled = soft_wall_limit(limited, q, p.q_min, p.q_max, p.soft_wall)
            self._wall_total += walled
            self._wall_window += walled
        if out is None:
            return limited
        np.copyto(out, limited)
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

    @property
    def interlock(self) -> str:
        """The reason of the latest enable interlock ("" = none yet)."""
        return "" if self._interlock is None else self._interlock[1]

    def enable_interlock(self, reason: str) -> None:
        """Hold the next enable back for protective_hold_periods (not a stop: running
        drives go on): `reason` says why, e.g. a support that still moves fast."""
        self._interlock = (self._k, reason)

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
            near = near_end(self._params, self._q)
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
        if self._interlock is not None and self._k - self._interlock[0] < hold:
            return False, (f"{self._interlock[1]} ({self._k - self._interlock[0]} periods ago, "
                           f"< {hold}): the arm still moves in its supports; wait until it "
                           f"is at rest, then call ~/enable")
        cleared = self._trip
        self._trip = None
        self._state = DriveState.WAITING
        if recovery:
            p = self._params
            self._recovery = self._recovery_mask.copy()
            self._recovery_out = self._recovery & (outside(p, self._q) if self._q is not None
                                                   else self._recovery)
            self._recovery_params = recovery_limits(p, self._recovery, self._recovery_out)
            joints = ", ".join(str(int(j)) for j in np.flatnonzero(self._recovery))
            return True, (f"recovery enable: joint(s) {joints} outside the range may only be "
                          f"driven back in (|i_r| <= {self._params.recovery_fraction:g} v_c_max, "
                          f"|dq| <= {self._params.recovery_dq:g} rad/s)"
                          + (f", cleared {cleared.describe()}" if cleared else ""))
        return True, "enabled" + (f", cleared {cleared.describe()}" if cleared else "")

    def disable(self) -> None:
        """Disable on request (not a trip; `enable()` re-enables)."""
        if self._state is not DriveState.TRIPPED:
            self._state = DriveState.DISABLED
        self._recovery = self._recovery_params = None
