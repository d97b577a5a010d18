"""The supervisor's limits (`SupervisorParams`), from rig.yaml by `from_rig`."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from exo4_description.params import rig_value
from exo4_description.validate import frozen_array
from numpy.typing import ArrayLike

from exo4_description.config import N_JOINTS, RigConfig

from ..errors import DriversConfigError
from .checks import ALL_CHECKS, Vec

__all__ = ["SupervisorParams"]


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
