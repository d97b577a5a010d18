"""drive_io: encoders, joint torque sensors and the drive supervisor of the four CCDC drives.

On every raw joint sample it publishes joint_states (q rad, D-H, eq. 1; dq rad/s; tau_L
Nm) with the sample's stamp; on every current_command (i_r in V) it runs the supervisor
and writes hw/drive_command with that stamp.  With `controllers` set it hosts that
chain in its own thread (exo4_drivers.loop_host).  Stops latch until ~/enable.  Checks,
stops, watchdog: docs/design/drive_io_node.md and docs/design/safety.md.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import numpy as np
from exo4_description.controller import HOST_STATE, SUPPORT_STATE, ChainableController
from exo4_description.ros.diagnostics import DiagnosticsPublisher, Health, Level
from exo4_description.ros.params import ParameterSet
from exo4_description.ros.qos import LATCHED_QOS, LOOP_QOS, STOP_EVENT_QOS, WRITER_QOS
from exo4_description.ros.spin import run
from exo4_description.ros.stamps import set_stamp_ns, to_nanoseconds
from numpy.typing import NDArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, String
from std_srvs.srv import Trigger

from exo4_description import topics
from exo4_description.config import N_JOINTS, RigConfig, load_rig

from . import kernels
from .backend import DaqBackend, HardwareBackend, RawJointSample
from .drive_io_params import (
    BACKEND_NAMES,
    WATCHDOG_MAX,
    DriveIoParams,
    DriveIoSettings,
    cross_rules,
    parameter_specs,
)
from .encoders import JointEncoders
from .errors import DriversConfigError
from .loop_host import ChainHost, frozen_after_start
from .supervisor import (
    ChannelMonitor,
    DriveState,
    Supervisor,
)
from .topic_backend import TopicBackend
from .torque_sensing import tau_from_volts
from .trips import (
    ENCODER_INVALID,
    NON_FINITE_SENSOR,
    SENSOR_STALE,
    WATCHDOG,
    Trip,
    parse_protective_stop,
)

__all__ = ["NODE_NAME", "BACKENDS", "DriveIoParams", "DriveIoSettings", "DriveIo",
           "parameter_specs", "cross_rules", "main"]

NODE_NAME = "drive_io"
Vec = NDArray[np.float64]

# Backends by the `backend` parameter (its choices: drive_io_params.BACKEND_NAMES).  A real
# one takes the node (for timers/logging).
BACKENDS: dict[str, Callable[[Node, tuple[str, ...]], HardwareBackend]] = {
    "topic": lambda node, names: TopicBackend(node, joint_names=names),
    "daq": lambda node, names: DaqBackend(),
    "canopen": lambda node, names: _canopen_backend(node, names),
}
assert tuple(BACKENDS) == BACKEND_NAMES, "drive_io_params.BACKEND_NAMES names every backend"


def _canopen_backend(node: Node, names: tuple[str, ...]) -> HardwareBackend:
    """The CANopen backend (free-running SYNC) configured by the canopen_config file."""
    from .canopen.ros import make_canopen_backend  # python-canopen only when asked for
    if not isinstance(node, DriveIo):
        raise DriversConfigError("the canopen backend is built by drive_io's node")
    p = node.params
    return make_canopen_backend(node, names, t_s=p.t_s, config=p.canopen_config or None)


_BACKSTOP_PERIOD = 0.02  # s, steady clock: the wall-clock checks, outside the 1 kHz path
_NAN = np.full(N_JOINTS, np.nan)
_NAN.setflags(write=False)
_ZERO = np.zeros(N_JOINTS)
_ZERO.setflags(write=False)
_RING = 2 * WATCHDOG_MAX   # recent sample stamps kept to match commands


class DriveIo(Node):
    """The drive_io node (docs/design/drive_io_node.md)."""

    def __init__(self, *, rig: RigConfig | None = None, backend: HardwareBackend | None = None,
                 controllers: Sequence[ChainableController] | None = None,
                 **node_kwargs: Any) -> None:
        """controllers: a chain to host instead of the one the `controllers` parameter
        names (tests)."""
        super().__init__(NODE_NAME, **node_kwargs)
        self._rig = rig if rig is not None else load_rig()
        self._names = tuple(self._rig.joints.name)
        self._pset = ParameterSet(self, parameter_specs(self._rig),
                                  build=partial(DriveIoParams.from_values, rig=self._rig),
                                  check=cross_rules, on_change=self._swap_params)
        p = self._p = self._pset.value
        self._encoders = JointEncoders(p.encoders)
        self._est = (np.zeros(N_JOINTS), np.zeros(N_JOINTS))   # q, dq, filled per sample
        self._i_r_out = np.zeros(N_JOINTS)  # the checked command, filled per command
        self._tau_L = np.zeros(N_JOINTS)    # tau_L, filled per sample
        self._torque_monitor = ChannelMonitor(p.torque_checks)
        self._sup = Supervisor(p.supervisor, enabled=p.auto_enable)
        self._ring = [-1] * _RING          # stamp (ns) of sample k at k % _RING
        self._k = -1
        self._last_ns: int | None = None
        self._answered_k = -1              # newest sample answered on hw/drive_command
        self._arrival = 0.0                # monotonic time the newest sample arrived
        self._first_sample_seen = False
        self._backend_estop = False
        self.bad_stamps = 0
        self.bad_commands = 0
        self.late_commands = 0
        self.ignored_commands = 0
        self.non_finite_samples = 0
        self.invalid_samples = 0           # failed a raw-signal check: not published
        self.settle_ignored = 0            # commands for samples of the enable's settling
        self._settle_until = -1            # samples <= this are answered with zero
        # Pre-built output: the 1 kHz path only fills numbers and the stamp.
        self._js = JointState()
        self._js.name = list(self._names)
        self._js.position = [0.0] * N_JOINTS
        self._js.velocity = [0.0] * N_JOINTS
        self._js.effort = [0.0] * N_JOINTS
        self._js_pub = self.create_publisher(JointState, topics.JOINT_STATES, WRITER_QOS)
        self._backend = backend if backend is not None else \
            BACKENDS[p.backend](self, self._names)
        self._host = self._chain(p, controllers)
        self.hosted_nodes = self._host.nodes if self._host else ()
        self._cmd_sub = None if self._host else self.create_subscription(
            JointState, topics.CURRENT_COMMAND, self._on_command, LOOP_QOS)
        self.create_subscription(Bool, topics.EMERGENCY_STOP, self._on_estop, LATCHED_QOS)
        self.create_subscription(String, topics.PROTECTIVE_STOP, self._on_protective,
                                 STOP_EVENT_QOS)
        self.create_subscription(String, topics.ENABLE_INTERLOCK, self._on_interlock,
                                 STOP_EVENT_QOS)
        self.create_service(Trigger, "~/enable", self._srv_enable)
        self.create_service(Trigger, "~/disable", self._srv_disable)
        self.create_service(Trigger, "~/emergency_stop", self._srv_estop)
        self._backend.start(self._on_sample, supports=self._host is not None and any(
            "v_s" in c.interfaces.state for c in self._host.controllers))
        if self._sup.enabled:
            self._backend.enable()
        else:
            self._backend.disable()
        self.create_timer(_BACKSTOP_PERIOD, self._backstop,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._diag = DiagnosticsPublisher(self, self._health, period=p.diagnostics_period)
        self.get_logger().info(
            f"drive_io up: backend {self._backend.name}, state {self._sup.state.value}, "
            f"watchdog {p.supervisor.watchdog_periods} periods, t_s {p.t_s:g} s")

    # --- parameters ----------------------------------------------------------------
    def _chain(self, p: DriveIoParams, controllers: Sequence[ChainableController] | None
               ) -> ChainHost | None:
        """The hosted chain, checked against what this backend provides; None if none."""
        provided = HOST_STATE + (SUPPORT_STATE if self._backend.reads_supports else ())
        log = self.get_logger().error
        deadlines = not bool(self.get_parameter("use_sim_time").value)   # lockstep: none
        try:
            if controllers is not None:
                return ChainHost(controllers, p.host, provided=provided, log_error=log,
                                 deadlines=deadlines)
            if not p.host.controllers:
                return None
            return ChainHost.load(p.host, context=self.context,
                                  namespace=self.get_namespace(), rig=self._rig,
                                  provided=provided, log_error=log, deadlines=deadlines)
        except BaseException:
            self._backend.close()          # nothing is powered by a chain that is refused
            raise

    @property
    def params(self) -> DriveIoParams:
        return self._p

    @property
    def chain(self) -> ChainHost | None:
        """The hosted controller chain, or None (commands on current_command)."""
        return self._host

    @property
    def supervisor(self) -> Supervisor:
        return self._sup

    def _swap_params(self, old: DriveIoParams, new: DriveIoParams) -> None:
        self._p = new
        self._encoders.params = new.encoders
        self._sup.params = new.supervisor
        self._torque_monitor.params = new.torque_checks

    # --- the 1 kHz path ------------------------------------------------------------
    def _on_sample(self) -> None:
        sample = self._backend.read()
        if sample is None:
            return
        ns = sample.stamp_ns
        last_ns = self._last_ns
        dt = None if last_ns is None else (ns - last_ns) * 1e-9
        if last_ns is not None and dt is not None and dt <= 0:
            # Repeated or out of order: not a new sample, never published.
            self.bad_stamps += 1
            if SENSOR_STALE in self._p.supervisor.checks:
                periods = (last_ns - ns) / (self._p.t_s * 1e9)
                if self._sup.sensor_fault(Trip(
                        SENSOR_STALE, periods, "periods", sample=self._k,
                        detail=f"hw/joint_raw stamp {ns} ns does not advance past "
                               f"{self._last_ns} ns")):
                    self._stopped(self._sup.trip)
            return
        k = self._k = self._k + 1
        self._last_ns = ns
        self._ring[k % _RING] = ns
        self._arrival = time.monotonic()
        self._first_sample_seen = True
        raw = self._check_counts(sample.counts)
        counts_ok = raw is None
        volts_cause = self._torque_monitor.update(sample.volts)
        raw = raw or volts_cause
        if counts_ok:
            q, dq = self._encoders.update(sample.counts, dt, out=self._est)
        else:
            self._encoders.reset()
            q = dq = _NAN
        tau_L = tau_from_volts(sample.volts, self._p.torque, out=self._tau_L,
                               compiled=kernels.COMPILED) \
            if volts_cause is None or volts_cause.name != NON_FINITE_SENSOR else _NAN
        if raw is not None:
            self.invalid_samples += 1
            if raw.name == NON_FINITE_SENSOR:
                self.non_finite_samples += 1
        trip = self._sup.on_sample(k, q, dq, tau_L, raw_cause=raw)
        estop = self._backend.estop_active()
        if estop != self._backend_estop:
            self._backend_estop = estop
            if self._sup.emergency_stop("backend", estop):
                trip = self._sup.trip
        trip = self._poll_backend_fault() or trip
        host, i_r = self._host, None       # the hosted chain (loop_host)
        chain = host if host is not None and (raw is None or sample.support is not None) \
            else None
        if chain is not None:
            i_r, chain_trip = self._run_chain(chain, k, sample, q, dq, tau_L,
                                              joints=raw is None)
            trip = trip or chain_trip
            written = _ZERO
            if i_r is not None and trip is None and k > self._settle_until:
                written = self._apply_command(i_r, 0, ns)  # checks + write, then publish
            if raw is None:
                chain.written(written)
        if raw is None:
            js = self._js
            set_stamp_ns(js.header.stamp, ns)
            js.position = q.tolist()
            js.velocity = dq.tolist()
            js.effort = tau_L.tolist()
            self._js_pub.publish(js)
        if chain is not None:
            chain.publish(ns)
        if trip is not None:
            self._stopped(trip)
        elif not self._sup.enabled or k <= self._settle_until:
            self._answer_zero()
        self._backend.after_sample()

    def _run_chain(self, host: ChainHost, k: int, sample: RawJointSample, q: Vec, dq: Vec,
                   tau_L: Vec, *, joints: bool) -> tuple[Vec | None, Trip | None]:
        """Fill the chain's state values from this sample and run it (every sample,
        whatever the drives' state: the observers see every tick); joints False: the
        joint half was refused, only support sensing runs."""
        v = host.values
        if joints:
            np.copyto(v["q"], q)
            np.copyto(v["dq"], dq)
            np.copyto(v["tau_L"], tau_L)
        if sample.support is not None:
            np.copyto(v["v_s"], sample.support)
        v["support_age"][0] = sample.support_age
        return host.update(self._sup, k, sample.stamp_ns, joints=joints)

    def _poll_backend_fault(self) -> Trip | None:
        """A fault the backend found itself (e.g. a CANopen EMCY), latched as a trip."""
        fault = self._backend.fault()
        if fault is not None and self._sup.trip_now(fault):
            return self._sup.trip
        return None

    def _check_counts(self, counts: Vec) -> Trip | None:
        """Non-finite (always) or non-integer (encoder_invalid) encoder counts."""
        bad = self._encoders.check_counts(
            counts, integers=ENCODER_INVALID in self._p.supervisor.checks)
        if bad is None:
            return None
        name, j = bad
        return Trip(name, float(counts[j]), "counts", j, detail=f"encoder {self._names[j]}"
                    + (": counts must be integers" if name == ENCODER_INVALID else ""))

    def _on_command(self, msg: JointState) -> None:
        if len(msg.effort) != N_JOINTS or (msg.name and list(msg.name) != list(self._names)):
            self.bad_commands += 1
            return
        if not self._sup.enabled:
            self.ignored_commands += 1    # stopped: every sample was answered with zero
            return
        ns = to_nanoseconds(msg.header.stamp)
        age = None
        window = min(self._p.supervisor.watchdog_periods, self._k + 1)
        for a in range(window):
            if self._ring[(self._k - a) % _RING] == ns:
                age = a
                break
        if age is not None and self._k - age <= self._settle_until:
            self.settle_ignored += 1      # may predate the controller seeing the enable
            return
        if age is not None and self._k - age <= self._answered_k:
            self.late_commands += 1       # that sample has been answered already
            return
        self._apply_command(np.array(msg.effort, dtype=np.float64), age, ns)

    def _apply_command(self, i_r: Vec, age: int | None, ns: int) -> Vec:
        """Supervise and write i_r for the sample `age` periods old; what was written
        (zero: nothing)."""
        was_enabled = self._sup.enabled
        out = self._sup.on_command(i_r, age, out=self._i_r_out)
        if out is None or age is None:
            return _ZERO
        self._backend.write(out, ns)
        self._answered_k = self._k - age
        if was_enabled and self._sup.state is DriveState.TRIPPED and self._sup.trip:
            self._stopped(self._sup.trip)
        return out

    # --- stops and enable ----------------------------------------------------------
    def _answer_zero(self) -> None:
        if self._k > self._answered_k:
            self._backend.write(_ZERO, self._ring[self._k % _RING])
            self._answered_k = self._k

    def _stopped(self, trip: Trip | None) -> None:
        """The supervisor stopped the drives because of `trip` (its latched one)."""
        self._backend.disable()
        self._answer_zero()
        if self._host is not None:
            self._host.deactivate()
        if trip is None:        # cannot happen: a stop always latches its cause
            self.get_logger().error("drives stopped; call ~/enable to re-arm")
            return
        self.get_logger().error(f"drives stopped: {trip.describe()} (sample {trip.sample}, "
                                f"stamp {self.trip_stamp_ns(trip)} ns); call ~/enable to "
                                f"re-arm once the cause is gone")

    def trip_stamp_ns(self, trip: Trip | None = None) -> int:
        """Stamp (ns) of the newest raw sample when `trip` (default: the latched one)
        latched; -1 if none."""
        trip = trip if trip is not None else self._sup.trip
        if trip is None or trip.sample < 0 or trip.sample <= self._k - _RING:
            return -1
        return self._ring[trip.sample % _RING]

    def _trip(self, trip: Trip) -> None:
        if self._sup.trip_now(trip):
            self._stopped(self._sup.trip or trip)

    def _on_estop(self, msg: Bool) -> None:
        if self._sup.emergency_stop("topic", bool(msg.data)):
            self._stopped(self._sup.trip)

    def _on_protective(self, msg: String) -> None:
        name, rest = parse_protective_stop(msg.data)
        try:
            value = float(rest.split()[0]) if rest else math.nan
        except ValueError:
            value = math.nan
        if self._sup.protective_stop(name, value, detail=msg.data):
            self._stopped(self._sup.trip)

    def _on_interlock(self, msg: String) -> None:
        self._sup.enable_interlock(msg.data)

    def _srv_enable(self, request: Trigger.Request, response: Trigger.Response
                    ) -> Trigger.Response:
        was = self._sup.enabled
        ok, reason = self._sup.enable()
        if ok and not was:
            self._settle_until = self._k + self._p.enable_settle_periods
            self._backend.enable()
            if self._host is not None:
                self._host.activate()
            if self._last_ns is not None:
                reason = f"{reason} [sample stamp {self._last_ns} ns]"
            self.get_logger().info(f"~/enable: {reason}")
        response.success = ok
        response.message = reason
        return response

    def _srv_disable(self, request: Trigger.Request, response: Trigger.Response
                     ) -> Trigger.Response:
        self._sup.disable()
        self._backend.disable()
        self._answer_zero()
        if self._host is not None:
            self._host.deactivate()
        response.success = True
        response.message = f"state {self._sup.state.value}"
        return response

    def _srv_estop(self, request: Trigger.Request, response: Trigger.Response
                   ) -> Trigger.Response:
        if self._sup.emergency_stop("service", True, hold=False):
            self._stopped(self._sup.trip)
        response.success = True
        response.message = f"emergency stop latched; state {self._sup.state.value}"
        return response

    def _backstop(self) -> None:
        p = self._p
        trip = self._poll_backend_fault()   # also when no sample comes (a dead device)
        if trip is not None:
            self._stopped(trip)
        now = time.monotonic()
        if self._host is not None and self._first_sample_seen:
            self._host.between_ticks()   # the young generations' GC (loop_host)
        if (p.command_timeout > 0 and self._sup.running and self._k > self._answered_k
                and now - self._arrival > p.command_timeout):
            self._trip(Trip(WATCHDOG, now - self._arrival, "s",
                            detail=f"wall clock: sample {self._k} waited more than "
                                   f"{p.command_timeout:g} s for its command"))
        if (p.sample_timeout > 0 and self._sup.enabled and self._first_sample_seen
                and now - self._arrival > p.sample_timeout):
            self._trip(Trip(SENSOR_STALE, now - self._arrival, "s",
                            detail=f"no raw sample for more than {p.sample_timeout:g} s"))

    # --- diagnostics ---------------------------------------------------------------
    def _health(self) -> Health:
        sup = self._sup
        duty = sup.take_window_saturation_duty()
        wall = sup.take_window_soft_wall_duty()
        state = sup.state
        if state is DriveState.TRIPPED:
            level, message = Level.ERROR, f"stopped: {sup.trip.describe() if sup.trip else '?'}"
        elif state is DriveState.DISABLED:
            level, message = Level.WARN, "drives disabled (call ~/enable)"
        elif state is DriveState.WAITING:
            level, message = Level.OK, "enabled, waiting for the first current_command"
        elif duty.any():
            level, message = Level.WARN, "running, i_r saturated at v_c_max"
        elif wall.any():
            level, message = Level.WARN, "running, a soft wall limits i_r near a range end"
        else:
            level, message = Level.OK, "running"
        backend_bad = getattr(self._backend, "bad_samples", 0)
        return Health(level, message, {
            "state": state.value,
            "trip": sup.trip.describe() if sup.trip else "",
            "cause_now": sup.cause.describe() if sup.cause else "",
            "trip_stamp_ns": self.trip_stamp_ns(),
            "trip_count": sup.trip_count,
            "samples": self._k + 1,
            "commands": sup.commands,
            "stale_commands": sup.stale_commands,
            "late_commands": self.late_commands,
            "settle_ignored": self.settle_ignored,
            "ignored_commands": self.ignored_commands,
            "bad_commands": self.bad_commands,
            "non_finite_commands": sup.non_finite_commands,
            "bad_samples": backend_bad,
            "bad_stamps": self.bad_stamps,
            "non_finite_samples": self.non_finite_samples,
            "invalid_samples": self.invalid_samples,
            "saturation_duty": duty,
            "saturation_duty_total": sup.saturation_duty(),
            "soft_wall_duty": wall,
            "soft_wall_duty_total": sup.soft_wall_duty(),
            "watchdog_periods": self._p.supervisor.watchdog_periods,
            "backend": self._backend.name,
            # DDS matches as this node's readers see them (a writer can see its reader
            # before the reader sees it, and best-effort samples sent in between are lost).
            **({f"publishers {topics.CURRENT_COMMAND}": self._cmd_sub.get_publisher_count()}
               if self._cmd_sub is not None else {}),
            **(self._host.health() if self._host is not None else {}),
            **self._backend.health(),
            **({f"publishers {topics.JOINT_RAW}": raw} if (raw := getattr(
                self._backend, "publisher_count", None)) is not None else {}),
        })

    def destroy_node(self) -> None:
        # Leave the drives disabled whatever ended the node (SIGINT, SIGTERM, the parent-
        # death SIGTERM of exo4_description.ros.process: run() keeps the context up here).
        try:
            self._backend.disable()
            self._backend.close()
        except Exception as exc:  # noqa: BLE001 - shutting down: report, do not mask
            print(f"drive_io: backend close failed: {exc}", file=sys.stderr)
        else:
            print("drive_io: drives disabled (the node is stopping)", file=sys.stderr,
                  flush=True)
        if self._host is not None:
            self._host.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point of the `drive_io` executable."""
    return run(lambda: frozen_after_start(DriveIo()), args, name=NODE_NAME,
               description=__doc__ or "", parameters=parameter_specs)


if __name__ == "__main__":
    sys.exit(main())
