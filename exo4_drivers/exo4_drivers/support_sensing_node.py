"""support_sensing: the two compliant arm supports' force sensors (Fig. 14, eq. 19).

On every hw/support_raw sample (sensor_msgs/JointState, names ua_x..la_z, effort = V)
it publishes upper_arm_support/force and lower_arm_support/force at once
(geometry_msgs/WrenchStamped, frame_id upper_arm_support / lower_arm_support, force =
f^e_h on the human in N, torque = 0, the raw sample's stamp): f = gain (v - offset) per
axis, optionally low-passed (filter_cutoff).

~/tare_upper_arm and ~/tare_lower_arm (std_srvs/Trigger) set that support's offsets to
the mean of the last tare_window raw readings (do it with the arm out of the supports);
the new offsets become the <support>.force_offset parameters.

When |f| (unfiltered) stays above <support>.force_limit (rig.yaml: 150 N upper arm,
160 N lower arm, ISO/TS 15066 quasi-static) for limit_samples samples (default 1: the
stop goes out on the first sample over the limit), it publishes the named trip
("upper_arm_force: 163.2 N ...") on protective_stop, and repeats it every
trip_republish_periods samples while the force stays over the limit, so drive_io knows
the cause is still present.  Each protective stop ends with "[sample stamp <ns> ns]",
the stamp of the sample that caused it.

While a support deflects faster than settle_speed (over settle_window samples: the arm
swings against the wearer, e.g. bouncing in the hard stop after a stop; `SupportMotion`)
it publishes "<support>_support_moving: <speed> m/s ..." on enable_interlock, at once and
every trip_republish_periods samples while it lasts: drive_io refuses ~/enable until
protective_hold_periods after the last one.  It never stops running drives.

Sensor checks (`checks`, see exo4_drivers.supervisor.ChannelMonitor): non-finite volts
(always), a channel at/beyond +/-analog_range (sensor_out_of_range), a channel
bit-identical for frozen_samples samples while another changes (sensor_frozen), a
stamp that does not advance and hw/support_raw lagging more than stale_periods behind
joint_states (sensor_stale).  A failing sample is not published (the planner never
sees a wrong force, only a missing one) and the named trip goes out on protective_stop,
repeated like the force limit while the fault lasts.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
from exo4_description.params import ANY_LENGTH, check_fields, param
from exo4_description.ros.diagnostics import DiagnosticsPublisher, Health, Level
from exo4_description.ros.params import (
    NodeSettings,
    ParameterSet,
    ParamSpec,
    ParamValue,
    integer,
    number,
    specs_of,
)
from exo4_description.ros.qos import LOOP_QOS, STOP_EVENT_QOS, WRITER_QOS
from exo4_description.ros.spin import run
from exo4_description.ros.stamps import set_stamp_ns, to_nanoseconds
from geometry_msgs.msg import WrenchStamped
from numpy.typing import NDArray
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from exo4_description import params as declared
from exo4_description import topics
from exo4_description.config import RigConfig, SupportParams, load_rig

from .errors import DriversConfigError, SampleError
from .force_sensing import ForceCalibration, ForceSensorParams, SupportForceSensor, SupportMotion
from .supervisor import ChannelCheckParams, ChannelMonitor
from .trips import (
    LOWER_ARM_FORCE,
    SENSOR_FROZEN,
    SENSOR_OUT_OF_RANGE,
    SENSOR_STALE,
    UPPER_ARM_FORCE,
    Trip,
)

__all__ = ["NODE_NAME", "SUPPORTS", "SENSOR_CHECKS", "ForceSensorSettings",
           "SupportSensingSettings", "SupportSensingParams",
           "SupportSensing", "parameter_specs", "main"]

Vec = NDArray[np.float64]

NODE_NAME = "support_sensing"
# (parameter prefix, trip name, force topic); the channel order of topics.SUPPORT_CHANNELS.
SUPPORTS = (("upper_arm", UPPER_ARM_FORCE, topics.UPPER_ARM_FORCE),
            ("lower_arm", LOWER_ARM_FORCE, topics.LOWER_ARM_FORCE))
# The sensor checks that can be turned off (non-finite volts are always refused).
SENSOR_CHECKS = (SENSOR_OUT_OF_RANGE, SENSOR_FROZEN, SENSOR_STALE)


@dataclass(frozen=True)
class ForceSensorSettings:
    """One support's force sensors, declared once for both: the parameters are
    `upper_arm.<name>` and `lower_arm.<name>`, their defaults rig.yaml
    supports.<support>.<name> (`specs_of(..., prefix=key)`)."""

    force_gain: Vec = param(shape=3, unit="N/V", rig="supports.*.force_gain",
                            bounds=(1e-6, 1.0e4), description=(
                                "force sensors x, y, z: f = gain (v - offset); a "
                                "calibration, so read-only (a step would jolt the arm)"))
    force_offset: Vec = param(shape=3, unit="V", rig="supports.*.force_offset",
                              bounds=(-10.0, 10.0), runtime=True, description=(
                                  "sensor outputs at zero force; set by ~/tare_<support>"))
    force_limit: float = param(unit="N", rig="supports.*.force_limit", bounds=(1.0, 1000.0),
                               runtime=True, description=(
                                   "protective stop above |f| (rig.yaml, ISO/TS 15066)"))

    def __post_init__(self) -> None:
        check_fields(self, DriversConfigError, "support_sensing")


@dataclass(frozen=True)
class SupportSensingSettings(NodeSettings):
    """support_sensing's parameters other than the supports' (ForceSensorSettings), with
    the shared node settings (t_s, diagnostics_period)."""

    filter_cutoff: float = param(unit="rad/s", default=0.0, bounds=(0.0, 1.0e5),
                                 runtime=True, description=(
                                     "first-order low-pass on the published forces; 0 = off "
                                     "(the limit check always uses the unfiltered force)"))
    limit_samples: int = param(int, unit="samples", default=1, bounds=(1, 1000), runtime=True,
                               description=(
                                   "consecutive samples above the limit before the "
                                   "protective stop; 1 = on the first sample over the limit "
                                   "(the issue: within one period of crossing it); a rig "
                                   "with electrical glitches may use 2-3"))
    checks: tuple[str, ...] = param(str, ANY_LENGTH, unit="-", default=SENSOR_CHECKS,
                                    choices=SENSOR_CHECKS, runtime=True, description=(
                                        "enabled sensor checks (trip names); non-finite "
                                        "volts are always refused"))
    frozen_samples: int = param(int, unit="samples", rig="drivers.frozen_samples",
                                bounds=(0, 100_000), runtime=True, description=(
                                    "sensor_frozen: a force channel bit-identical for this "
                                    "many samples while another changes; 0 = off"))
    analog_range: float = param(unit="V", rig="drivers.analog_range", bounds=(0.1, 100.0),
                                runtime=True, description=(
                                    "sensor_out_of_range: force-sensor volts at or beyond "
                                    "+/- this"))
    stale_periods: int = param(int, unit="periods", default=20, bounds=(1, 100_000),
                               runtime=True, description=(
                                   "sensor_stale: joint_states running more than this many "
                                   "periods ahead of the newest hw/support_raw sample"))
    tare_window: int = param(int, unit="samples", default=100, bounds=(1, 100_000),
                             runtime=True, description="raw samples averaged by a tare")
    trip_republish_periods: int = param(int, unit="samples", default=50, bounds=(1, 100_000),
                                        runtime=True, description=(
                                            "repeat the protective stop this often while the "
                                            "force stays over the limit (keep it under "
                                            "drive_io's protective_hold_periods)"))
    settle_speed: float = param(unit="m/s", rig="drivers.settle_speed", bounds=(0.0, 10.0),
                                runtime=True, description=(
                                    "hold ~/enable back (enable_interlock) while a support "
                                    "deflects faster than this; 0 = off"))
    settle_window: int = param(int, unit="samples", rig="drivers.settle_window",
                               bounds=(1, 1000), description=(
                                   "samples over which a support's deflection speed is taken"))

    def __post_init__(self) -> None:
        check_fields(self, DriversConfigError, "support_sensing")


def parameter_specs(rig: RigConfig | None = None) -> tuple[ParamSpec, ...]:
    """support_sensing's parameters (declared on SupportSensingSettings and, per support,
    ForceSensorSettings); defaults from rig.yaml."""
    rig = rig if rig is not None else load_rig()
    per_support = tuple(spec for key, _, _ in SUPPORTS
                        for spec in specs_of(ForceSensorSettings, rig, prefix=key))
    return specs_of(SupportSensingSettings, rig) + per_support


@dataclass(frozen=True)
class SupportSensingParams:
    """support_sensing's parameters as frozen objects for the cores."""

    t_s: float
    upper_arm: ForceSensorParams
    lower_arm: ForceSensorParams
    trip_republish_periods: int
    diagnostics_period: float
    channel_checks: ChannelCheckParams
    stale_periods: int          # 0 = the sensor_stale check is off
    settle_speed: float         # m/s, 0 = no enable interlock
    settle_window: int          # samples

    @classmethod
    def from_values(cls, values: Mapping[str, ParamValue]) -> SupportSensingParams:
        s = declared.from_values(SupportSensingSettings, values)

        def sensor(key: str, name: str) -> ForceSensorParams:
            f = declared.from_values(ForceSensorSettings, values, prefix=f"{key}.")
            return ForceSensorParams(
                name=name, calibration=ForceCalibration(gain=f.force_gain,
                                                        offset=f.force_offset),
                limit=f.force_limit, limit_samples=s.limit_samples, cutoff=s.filter_cutoff,
                tare_window=s.tare_window)
        channel_checks = ChannelCheckParams(
            names=topics.SUPPORT_CHANNELS,
            frozen_samples=s.frozen_samples if SENSOR_FROZEN in s.checks else 0,
            analog_range=s.analog_range if SENSOR_OUT_OF_RANGE in s.checks else math.inf)
        return cls(t_s=s.t_s,
                   upper_arm=sensor("upper_arm", UPPER_ARM_FORCE),
                   lower_arm=sensor("lower_arm", LOWER_ARM_FORCE),
                   trip_republish_periods=s.trip_republish_periods,
                   diagnostics_period=s.diagnostics_period,
                   channel_checks=channel_checks,
                   stale_periods=s.stale_periods if SENSOR_STALE in s.checks else 0,
                   settle_speed=s.settle_speed, settle_window=s.settle_window)


def cross_rules(values: Mapping[str, ParamValue]) -> str | None:
    """A protective stop must act within 0.1 s of the force crossing its limit."""
    delay = integer(values, "limit_samples") * number(values, "t_s")
    if delay > 0.1:
        return (f"limit_samples * t_s = {delay:g} s: a protective stop must act within "
                f"0.1 s of the force crossing its limit")
    return None


class _Channel:
    """One support's sensor, its pre-built message and publisher."""

    def __init__(self, node: Node, key: str, topic: str, params: ForceSensorParams,
                 support: SupportParams, motion: tuple[int, float]) -> None:
        self.key = key
        self.sensor = SupportForceSensor(params)
        self.motion = SupportMotion(support, window=motion[0], t_s=motion[1])
        self.last_interlock_k: int | None = None
        self.msg = WrenchStamped()
        self.msg.header.frame_id = support.frame
        self.pub = node.create_publisher(WrenchStamped, topic, WRITER_QOS)
        self.last_trip_k: int | None = None
        self.trips_sent = 0


class SupportSensing(Node):
    """The support_sensing node (see the module docstring)."""

    def __init__(self, *, rig: RigConfig | None = None, hosted: bool = False,
                 **node_kwargs: Any) -> None:
        """hosted: run in drive_io's chain (`hosted_update`, support_sensing_plugin): no
        hw/support_raw or joint_states subscription; outputs go out in `publish_outputs`."""
        super().__init__(NODE_NAME, **node_kwargs)
        self.hosted = hosted
        self._queued: list[tuple[Any, String]] = []   # hosted: stops of this tick
        self.stop_request: Trip | None = None          # hosted: the tick's first stop
        self._forces_ready = False
        self._rig = rig if rig is not None else load_rig()
        self._pset = ParameterSet(self, parameter_specs(self._rig),
                                  build=SupportSensingParams.from_values, check=cross_rules,
                                  on_change=self._swap_params)
        p = self._p = self._pset.value
        motion = (p.settle_window, p.t_s)
        self._channels = (
            _Channel(self, "upper_arm", topics.UPPER_ARM_FORCE, p.upper_arm,
                     self._rig.upper_arm, motion),
            _Channel(self, "lower_arm", topics.LOWER_ARM_FORCE, p.lower_arm,
                     self._rig.lower_arm, motion))
        self._names = list(topics.SUPPORT_CHANNELS)
        self._monitor = ChannelMonitor(p.channel_checks)
        self._t_s_ns = int(round(p.t_s * 1e9))
        self._k = -1                      # samples with a new stamp (good or not)
        self._last_ns: int | None = None
        self._js_ref_ns: int | None = None  # first joint_states stamp (no support sample yet)
        self._fault: Trip | None = None   # the latest sample's sensor fault, if any
        self._fault_k: int | None = None  # sample of the last protective stop for it
        self._stale_k: int | None = None  # joint_states count of the last stale stop
        self._js_count = 0
        self.bad_samples = 0
        self.bad_stamps = 0
        self.non_finite_samples = 0
        self.invalid_samples = 0
        self.sensor_stops_sent = 0
        self._stop_msg = String()
        self._stop_pub = self.create_publisher(String, topics.PROTECTIVE_STOP, STOP_EVENT_QOS)
        self._interlock_msg = String()
        self._interlock_pub = self.create_publisher(String, topics.ENABLE_INTERLOCK,
                                                    STOP_EVENT_QOS)
        self.interlocks_sent = 0
        self._inputs = {} if hosted else {
            topics.SUPPORT_RAW: self.create_subscription(
                JointState, topics.SUPPORT_RAW, self._on_raw, LOOP_QOS),
            topics.JOINT_STATES: self.create_subscription(
                JointState, topics.JOINT_STATES, self._on_joint_state, LOOP_QOS)}
        for ch in self._channels:
            self.create_service(Trigger, f"~/tare_{ch.key}", partial(self._srv_tare, ch))
        self._diag = DiagnosticsPublisher(self, self._health, period=p.diagnostics_period)
        self.get_logger().info(
            f"support_sensing up: limits {p.upper_arm.limit:g} N / {p.lower_arm.limit:g} N, "
            f"filter {p.upper_arm.cutoff:g} rad/s")

    @property
    def params(self) -> SupportSensingParams:
        return self._p

    def sensor(self, key: str) -> SupportForceSensor:
        """The core of support `key` ("upper_arm" or "lower_arm")."""
        return next(ch.sensor for ch in self._channels if ch.key == key)

    def _swap_params(self, old: SupportSensingParams, new: SupportSensingParams) -> None:
        self._p = new
        self._channels[0].sensor.params = new.upper_arm
        self._channels[1].sensor.params = new.lower_arm
        self._monitor.params = new.channel_checks

    # --- the 1 kHz path ------------------------------------------------------------
    def _on_raw(self, msg: JointState) -> None:
        if len(msg.effort) != 6 or (msg.name and list(msg.name) != self._names):
            self.bad_samples += 1
            return
        self._sample(to_nanoseconds(msg.header.stamp), np.array(msg.effort, dtype=np.float64))

    def _sample(self, ns: int, volts: Vec) -> tuple[Vec, Vec] | None:
        """One support sample (6,) V stamped `ns`: its filtered forces (f_ua, f_la) N, or
        None when its stamp or a sensor check refuses it (withheld, never published)."""
        last_ns = self._last_ns
        dt = None if last_ns is None else (ns - last_ns) * 1e-9
        if last_ns is not None and dt is not None and dt <= 0:
            self.bad_stamps += 1
            if self._p.stale_periods > 0:
                self._sensor_fault(Trip(
                    SENSOR_STALE, (last_ns - ns) / self._t_s_ns, "periods",
                    detail=f"support_sensing: hw/support_raw stamp {ns} ns does not "
                           f"advance past {self._last_ns} ns"), ns)
            return None
        k = self._k = self._k + 1
        self._last_ns = ns
        fault = self._monitor.update(volts)
        if fault is not None:
            # Never published: a wrong force would poison the planner; the missing
            # sample is what it sees (lockstep: it waits, free-running: it holds).
            self.invalid_samples += 1
            if not np.all(np.isfinite(volts)):
                self.non_finite_samples += 1
            self._sensor_fault(Trip(fault.name, fault.value, fault.unit, fault.index,
                                    sample=k, detail=f"support_sensing {fault.detail}"), ns)
            return None
        self._fault = None
        self._fault_k = None
        try:
            forces = (self._channels[0].sensor.update(volts[:3], dt),
                      self._channels[1].sensor.update(volts[3:], dt))
        except SampleError:    # pragma: no cover - the monitor refused non-finite volts
            self.non_finite_samples += 1
            return None
        # Each support's protective stop goes out before its force: whoever waits for the
        # force of sample k (a lockstep plant) knows the stop of sample k is out.
        for ch, f in zip(self._channels, forces, strict=True):
            trip = ch.sensor.limit_trip(k)
            if trip is None:
                ch.last_trip_k = None
            elif ch.last_trip_k is None or k - ch.last_trip_k >= self._p.trip_republish_periods:
                if ch.last_trip_k is None:
                    self.get_logger().error(f"protective stop: {trip.describe()}")
                ch.last_trip_k = k
                ch.trips_sent += 1
                self._send_stop(trip, ns)
            self._settle(ch, k, ns)
            m = ch.msg
            set_stamp_ns(m.header.stamp, ns)
            m.wrench.force.x, m.wrench.force.y, m.wrench.force.z = f.tolist()
            if not self.hosted:
                ch.pub.publish(m)
        return forces

    def _send(self, pub: Any, msg: String) -> None:
        """Publish now, or (hosted) after drive_io's write, in `publish_outputs`."""
        if self.hosted:
            copy = String()
            copy.data = msg.data
            self._queued.append((pub, copy))
        else:
            pub.publish(msg)

    def _send_stop(self, trip: Trip, stamp_ns: int) -> None:
        """protective_stop: "<name>: <value> <unit> ... [sample stamp <ns> ns]"; hosted,
        the tick's first stop is also asked of drive_io at once (`stop_request`)."""
        self._stop_msg.data = f"{trip.describe()} [sample stamp {stamp_ns} ns]"
        self._send(self._stop_pub, self._stop_msg)
        if self.hosted and self.stop_request is None:
            self.stop_request = trip

    # --- hosted in drive_io's chain (exo4_drivers.support_sensing_plugin) -------------
    def hosted_update(self, ns: int, v_s: Vec, age: int, f_ua: Vec, f_la: Vec) -> None:
        """One chained tick: the supports' volts v_s (6,) V of the joint sample `ns`, or
        none of that instant (`age` > 0 periods: the forces hold, the lag is checked as
        sensor_stale).  Writes f_ua, f_la (3,) N; NaN when the sample is refused."""
        self.stop_request = None
        self._forces_ready = False
        self._check_lag(ns, age)
        if age > 0:
            return
        forces = self._sample(ns, v_s)
        if forces is None:
            f_ua.fill(np.nan)
            f_la.fill(np.nan)
            return
        np.copyto(f_ua, forces[0])
        np.copyto(f_la, forces[1])
        self._forces_ready = True

    def publish_outputs(self) -> None:
        """Hosted, after drive_io's write: this tick's stops, interlocks and forces."""
        for pub, msg in self._queued:
            pub.publish(msg)
        self._queued.clear()
        if self._forces_ready:
            for ch in self._channels:
                ch.pub.publish(ch.msg)

    def _settle(self, ch: _Channel, k: int, ns: int) -> None:
        """enable_interlock while the support deflects faster than settle_speed."""
        speed = ch.motion.update(ch.sensor.f_raw)
        limit = self._p.settle_speed
        if limit <= 0 or not limit < speed < math.inf:
            ch.last_interlock_k = None
            return
        if ch.last_interlock_k is not None and \
                k - ch.last_interlock_k < self._p.trip_republish_periods:
            return
        ch.last_interlock_k = k
        self.interlocks_sent += 1
        self._interlock_msg.data = (f"{ch.key}_support_moving: {speed:.3g} m/s (settle_speed "
                                    f"{limit:g} m/s) [sample stamp {ns} ns]")
        self._send(self._interlock_pub, self._interlock_msg)

    def _sensor_fault(self, trip: Trip, stamp_ns: int) -> None:
        """Publish a sensor fault on protective_stop: at once, then every
        trip_republish_periods samples while it lasts."""
        k = self._k
        first = self._fault is None or self._fault.name != trip.name
        self._fault = trip
        if not first and self._fault_k is not None and \
                k - self._fault_k < self._p.trip_republish_periods:
            return
        self._fault_k = k
        self._publish_stop(trip, stamp_ns, log=first)

    def _publish_stop(self, trip: Trip, stamp_ns: int, *, log: bool) -> None:
        """protective_stop: "<name>: <value> <unit> ... [sample stamp <ns> ns]"."""
        self.sensor_stops_sent += 1
        self._send_stop(trip, stamp_ns)
        if log:
            self.get_logger().error(f"protective stop: {trip.describe()}")

    def _on_joint_state(self, msg: JointState) -> None:
        """sensor_stale: the support samples lag behind the joint samples."""
        if self._p.stale_periods <= 0:
            return
        ns = to_nanoseconds(msg.header.stamp)
        ref = self._last_ns
        if ref is None:
            if self._js_ref_ns is None:
                self._js_ref_ns = ns
            ref = self._js_ref_ns
        self._check_lag(ns, (ns - ref) / self._t_s_ns)

    def _check_lag(self, ns: int, lag: float) -> None:
        """sensor_stale when the newest support sample is more than stale_periods behind
        the joint sample stamped `ns`."""
        stale = self._p.stale_periods
        if stale <= 0:
            return
        self._js_count += 1
        if lag <= stale:
            self._stale_k = None
            return
        if self._stale_k is not None and \
                self._js_count - self._stale_k < self._p.trip_republish_periods:
            return
        first = self._stale_k is None
        self._stale_k = self._js_count
        self._publish_stop(Trip(SENSOR_STALE, lag, "periods",
                                detail=f"support_sensing: hw/support_raw is {lag:g} periods "
                                       f"behind joint_states (limit {stale})"), ns, log=first)

    # --- services and diagnostics --------------------------------------------------
    def _srv_tare(self, ch: _Channel, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        try:
            cal = ch.sensor.tare()
        except SampleError as exc:
            response.success = False
            response.message = str(exc)
            return response
        result = self.set_parameters([Parameter(f"{ch.key}.force_offset",
                                                Parameter.Type.DOUBLE_ARRAY,
                                                cal.offset.tolist())])[0]
        response.success = bool(result.successful)
        response.message = (f"{ch.key} offsets now {np.round(cal.offset, 6).tolist()} V"
                            if result.successful else f"tare refused: {result.reason}")
        if result.successful:
            self.get_logger().info(f"~/tare_{ch.key}: {response.message}")
        return response

    def _health(self) -> list[tuple[str, Health]]:
        out = []
        for ch in self._channels:
            s = ch.sensor
            p = s.params
            if self._k < 0:
                level, message = Level.WARN, "no hw/support_raw sample yet"
            elif self._fault is not None:
                level, message = Level.ERROR, f"sensor fault: {self._fault.describe()}"
            elif s.limit_trip() is not None:
                level, message = Level.ERROR, f"|f| over the {p.limit:g} N limit"
            else:
                level, message = Level.OK, "ok"
            out.append((ch.key, Health(level, message, {
                "f_raw": s.f_raw, "abs_f": float(np.linalg.norm(s.f_raw)), "peak": s.peak,
                "limit": p.limit, "offset": p.calibration.offset, "gain": p.calibration.gain,
                "protective_stops_sent": ch.trips_sent, "samples": self._k + 1,
                "bad_samples": self.bad_samples, "bad_stamps": self.bad_stamps,
                "non_finite_samples": self.non_finite_samples,
                "invalid_samples": self.invalid_samples,
                "sensor_stops_sent": self.sensor_stops_sent,
                "deflection_speed": speed if (speed := ch.motion.speed) < math.inf else math.nan,
                "enable_interlocks_sent": self.interlocks_sent,
                # DDS matches as this node's readers see them (a writer can see its reader
                # before the reader sees it, and samples sent in between are lost).
                **{f"publishers {t}": sub.get_publisher_count()
                   for t, sub in self._inputs.items()},
                "hosted": self.hosted,
            })))
        return out


def main(args: list[str] | None = None) -> int:
    """Entry point of the `support_sensing` executable."""
    return run(lambda: SupportSensing(), args, name=NODE_NAME, description=__doc__ or "",
               parameters=parameter_specs)


if __name__ == "__main__":
    sys.exit(main())
