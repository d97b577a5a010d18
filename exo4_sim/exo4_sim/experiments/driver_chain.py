"""The drivers' conversions and the drive supervisor, composed as the ROS graph runs them.

`DriverChain` runs drive_io's and support_sensing's pure cores in one process, in the
graph's order, from the NOMINAL rig, with the nodes' parameter defaults.  Its small,
deliberate differences from the graph: docs/design/driver_chain.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from exo4_description.params import rig_field
from exo4_drivers.encoders import EncoderParams, JointEncoders
from exo4_drivers.force_sensing import (
    ForceCalibration,
    ForceSensorParams,
    SupportForceSensor,
    SupportMotion,
)
from exo4_drivers.supervisor import (
    ALL_CHECKS,
    ChannelCheckParams,
    ChannelMonitor,
    Supervisor,
    SupervisorParams,
)
from exo4_drivers.torque_sensing import TorqueCalibration, tau_from_volts
from exo4_drivers.trips import (
    ENCODER_INVALID,
    LOWER_ARM_FORCE,
    SENSOR_FROZEN,
    SENSOR_OUT_OF_RANGE,
    UPPER_ARM_FORCE,
    Trip,
)
from numpy.typing import NDArray

from exo4_description.config import N_JOINTS, RigConfig, SupportParams

from .errors import ExperimentError

__all__ = ["DriverSettings", "DriverChain", "JointSample"]

Vec = NDArray[np.float64]
_ZERO4 = np.zeros(N_JOINTS)
_ZERO4.setflags(write=False)


@dataclass(frozen=True)
class DriverSettings:
    """The drivers' parameters that the runner may change (defaults = the nodes').

    `DriverSettings.off()` keeps only the 10 V saturation (no trips, no soft walls).
    """

    velocity_cutoff: float = rig_field("drivers.velocity_cutoff")    # rad/s
    watchdog_periods: int = rig_field("drivers.watchdog_periods")    # control periods
    checks: tuple[str, ...] = field(default_factory=lambda: tuple(ALL_CHECKS))
    soft_wall: float | None = None         # rad, drive_io soft_wall (None: rig.yaml's)
    frozen_samples: int = rig_field("drivers.frozen_samples")    # drive_io / support_sensing
    analog_range: float = rig_field("drivers.analog_range")      # V, drive_io / support_sensing
    force_cutoff: float = 0.0              # rad/s, support_sensing filter_cutoff (0 = off)
    force_limit_samples: int = 1           # support_sensing limit_samples
    force_limits: bool = True              # raise the protective stop on |f| > limit
    settle_speed: float = rig_field("drivers.settle_speed")    # m/s, support_sensing (0 = off)
    settle_window: int = rig_field("drivers.settle_window")    # samples, support_sensing

    def __post_init__(self) -> None:
        unknown = set(self.checks) - set(ALL_CHECKS)
        if unknown:
            raise ExperimentError(f"DriverSettings.checks: unknown {sorted(unknown)}; known "
                                  f"are {list(ALL_CHECKS)}")

    @classmethod
    def off(cls) -> DriverSettings:
        """No supervision beyond the 10 V saturation (the paper's Simulink studies)."""
        return cls(checks=(), soft_wall=0.0, force_limits=False, settle_speed=0.0)

    def channel_checks(self, names: tuple[str, ...]) -> ChannelCheckParams:
        """The nodes' ChannelCheckParams for a group of analog channels."""
        return ChannelCheckParams(
            names=names,
            frozen_samples=self.frozen_samples if SENSOR_FROZEN in self.checks else 0,
            analog_range=self.analog_range if SENSOR_OUT_OF_RANGE in self.checks else math.inf)


@dataclass(frozen=True)
class JointSample:
    """What drive_io and support_sensing publish for one raw sample."""

    q: Vec        # (4,) rad, D-H angles (eq. 1)
    dq: Vec       # (4,) rad/s
    tau_L: Vec    # (4,) Nm at the output shafts
    f_e_ua: Vec   # (3,) N on the human, in upper_arm_support
    f_e_la: Vec   # (3,) N on the human, in lower_arm_support


class DriverChain:
    """exo4_drivers' cores in the order of the graph (docs/design/driver_chain.md)."""

    def __init__(self, rig: RigConfig, settings: DriverSettings | None = None, *,
                 compiled: bool | None = None) -> None:
        """compiled: the force sensors' compiled path (default: when numba is installed);
        False = their numpy reference path."""
        self.rig = rig
        self.compiled = compiled
        self.settings = s = settings if settings is not None else DriverSettings()
        self.encoders = JointEncoders(EncoderParams.from_rig(rig,
                                                             velocity_cutoff=s.velocity_cutoff))
        self.torque = TorqueCalibration.from_rig(rig)
        self.sensor_ua = SupportForceSensor(self._force_params(UPPER_ARM_FORCE, rig.upper_arm),
                                            compiled=compiled)
        self.sensor_la = SupportForceSensor(self._force_params(LOWER_ARM_FORCE, rig.lower_arm),
                                            compiled=compiled)
        self.motion = tuple(SupportMotion(sp, window=s.settle_window, t_s=rig.t_s)
                            for sp in (rig.upper_arm, rig.lower_arm))
        self.supervisor = Supervisor(
            SupervisorParams.from_rig(rig, watchdog_periods=s.watchdog_periods,
                                      checks=s.checks, soft_wall=s.soft_wall),
            enabled=True)
        self.torque_monitor = ChannelMonitor(
            s.channel_checks(tuple(f"tau_L_{n}" for n in rig.joints.name)))
        self.force_monitor = ChannelMonitor(
            s.channel_checks(("ua_x", "ua_y", "ua_z", "la_x", "la_y", "la_z")))
        self.trips: list[Trip] = []
        self._k = -1
        self._t_prev: int | None = None       # ns, the last sample's stamp

    def _force_params(self, name: str, support: SupportParams) -> ForceSensorParams:
        s = self.settings
        return ForceSensorParams(name=name, calibration=ForceCalibration.from_support(support),
                                 limit=float(support.force_limit),
                                 limit_samples=s.force_limit_samples, cutoff=s.force_cutoff)

    @property
    def enabled(self) -> bool:
        """The drive-enable line (hw/drive_enable)."""
        return self.supervisor.enabled

    def tare(self, support_volts: NDArray[np.float64]) -> None:
        """Set both supports' offsets to the mean of raw readings (M, 6) V, as ~/tare_* do."""
        v = np.asarray(support_volts, dtype=np.float64)
        if v.ndim != 2 or v.shape[1] != 6 or v.shape[0] < 1 or not np.all(np.isfinite(v)):
            raise ExperimentError(f"tare: expected finite (M, 6) volts, got shape {v.shape}")
        mean = v.mean(axis=0)
        for sensor, part in ((self.sensor_ua, mean[:3]), (self.sensor_la, mean[3:])):
            p = sensor.params
            cal = ForceCalibration(gain=p.calibration.gain, offset=part)
            sensor.params = ForceSensorParams(name=p.name, calibration=cal, limit=p.limit,
                                              limit_samples=p.limit_samples, cutoff=p.cutoff,
                                              tare_window=p.tare_window)

    def sense(self, t: float, counts: NDArray[np.int64], torque_v: Vec,
              support_v: Vec) -> JointSample:
        """One raw sample at time t (s): drive_io's and support_sensing's raw-signal checks
        and conversions, then the supervisor's sample checks and the support-force stops."""
        # As drive_io does, from integer nanosecond stamps: the same dt to the last bit
        # (t - t_prev in seconds differs from it by an ulp, which the encoders'
        # quantisation can turn into a count, and the runs would part).
        ns = round(t * 1e9)
        dt = None if self._t_prev is None else (ns - self._t_prev) * 1e-9
        self._t_prev = ns
        self._k += 1
        c = np.asarray(counts, dtype=np.float64)
        raw = self._check_counts(c) or self.torque_monitor.update(torque_v)
        q, dq = self.encoders.update(c, dt)
        tau_L = tau_from_volts(torque_v, self.torque, out=np.empty(4), compiled=True)
        self._record(self.supervisor.on_sample(self._k, q, dq, tau_L, raw_cause=raw))
        fault = self.force_monitor.update(support_v)
        f_ua = self.sensor_ua.update(support_v[:3], dt)
        f_la = self.sensor_la.update(support_v[3:], dt)
        if fault is not None:
            self._protective(Trip(fault.name, fault.value, fault.unit, fault.index,
                                  sample=self._k, detail=f"support_sensing {fault.detail}"))
        if self.settings.force_limits:
            for sensor in (self.sensor_ua, self.sensor_la):
                force_trip = sensor.limit_trip(self._k)
                if force_trip is not None:
                    self._protective(force_trip)
        if self.settings.settle_speed > 0:
            for name, motion, sensor in zip(("upper_arm", "lower_arm"), self.motion,
                                            (self.sensor_ua, self.sensor_la), strict=True):
                speed = motion.update(sensor.f_raw)
                if self.settings.settle_speed < speed < math.inf:
                    self.supervisor.enable_interlock(f"{name}_support_moving: {speed:.3g} m/s")
        return JointSample(q=q, dq=dq, tau_L=tau_L, f_e_ua=f_ua, f_e_la=f_la)

    def _check_counts(self, counts: Vec) -> Trip | None:
        """drive_io's encoder checks: non-finite (always), non-integer (encoder_invalid)."""
        found = self.encoders.check_counts(counts,
                                           integers=ENCODER_INVALID in self.settings.checks)
        if found is None:
            return None
        name, j = found
        return Trip(name, float(counts[j]), "counts", j, detail="encoder")

    def _protective(self, trip: Trip) -> None:
        if self.supervisor.enabled:
            self.supervisor.protective_stop(trip.name, trip.value, detail=trip.detail)
            self._record(self.supervisor.trip)

    def _record(self, trip: Trip | None) -> None:
        if trip is not None and (not self.trips or self.trips[-1] is not trip):
            self.trips.append(trip)

    def command(self, i_r: Vec) -> Vec:
        """drive_io's answer to a current_command for the latest sample: (4,) V to write."""
        out = self.supervisor.on_command(i_r, 0)
        self._record(self.supervisor.trip)
        return _ZERO4 if out is None else out
