"""planner: the impedance + null-space reference planner of Fig. 4 (eq. 24) as a ROS node.

From joint_states (q rad, dq rad/s) and the two support forces (f^e_h in N, in the
support frames) the `Planner` core gives joint_reference (q_r, dq_r, ddq_r; the joint
state's stamp) and human_position_estimate (x_hat_h_la of eq. 22, in base).  Gain
changes are blended in over `blend_time`.  Synchronisation, restarts and parameters:
docs/design/planner_node.md.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from exo4_description.model import ExoModel
from exo4_description.params import check_fields, param
from exo4_description.ros.diagnostics import DiagnosticsPublisher, Health, Level
from exo4_description.ros.params import (
    ParameterSet,
    ParamSpec,
    ParamValue,
    SyncedNodeSettings,
    specs_of,
    t_s_reason,
)
from exo4_description.ros.qos import LOOP_QOS, STOP_EVENT_QOS, WRITER_QOS
from exo4_description.ros.restart import RestartTriggers
from exo4_description.ros.spin import run
from exo4_description.ros.stamps import set_stamp_ns, to_nanoseconds
from geometry_msgs.msg import PointStamped, WrenchStamped
from numpy.typing import NDArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from exo4_description import params as declared
from exo4_description import topics
from exo4_description.config import N_JOINTS, RigConfig, load_rig

from .current_loop_node import lockstep_from
from .errors import ControlInputError, ParameterError
from .impedance import min_joint_bandwidth
from .params import PlannerParams
from .planner import Planner, PlannerOutput

__all__ = ["NODE_NAME", "PlannerNodeParams", "PlannerNode", "parameter_specs", "main"]

NODE_NAME = "planner"
_KEEP = 32                 # lockstep: incomplete ticks kept by stamp
_CHECK_PERIOD = 0.02       # s, steady clock: the input_timeout check (not the 1 kHz path)
_NAN3 = np.full(3, np.nan)
_NAN3.setflags(write=False)

Vec = NDArray[np.float64]


@dataclass(frozen=True)
class PlannerNodeParams(SyncedNodeSettings):
    """The planner's parameters: the shared node settings (t_s, diagnostics_period,
    sync), the ROS-side ones declared here and the core's `PlannerParams` (`core`, whose
    fields are declared there)."""

    core: PlannerParams = field(kw_only=True)
    b_vd_per_m_vd: float = param(unit="1/s", rig="planner.b_vd_per_m_vd", bounds=(0.0, 1e4),
                                 runtime=True, description="desired damping as B_vd = "
                                 "b_vd_per_m_vd M_vd (Sec. 5); 0 = use the b_vd array")
    input_timeout: float = param(unit="s", default=1.0, bounds=(0.001, 60.0), runtime=True,
                                 description="lockstep: a joint state whose forces have not "
                                 "come after this wall time (and no sensor fault was "
                                 "announced) is answered holding the last reference")
    blend_time: float = param(unit="s", default=0.5, bounds=(0.0, 60.0), runtime=True,
                              description="a gain change is blended in linearly over this "
                              "time (0 = at once)")

    def __post_init__(self) -> None:
        check_fields(self, ParameterError, "planner")

    @classmethod
    def from_values(cls, values: Mapping[str, ParamValue], *, t_s: float,
                    core_type: type[PlannerParams] = PlannerParams) -> PlannerNodeParams:
        v = dict(values)
        ratio = float(np.asarray(v["b_vd_per_m_vd"]))
        if ratio > 0:
            v["b_vd"] = tuple(ratio * np.array(v["m_vd"], dtype=np.float64))
        core = declared.from_values(core_type, v)
        core.validate_for(t_s)
        out = declared.from_values(cls, v, core=core)
        reason = t_s_reason(out.t_s, t_s)
        if reason is not None:
            raise ParameterError(reason)
        return out


def parameter_specs(rig: RigConfig | None = None, *,
                    core_type: type[PlannerParams] = PlannerParams) -> tuple[ParamSpec, ...]:
    """The planner's parameters (declared on PlannerNodeParams and PlannerParams)."""
    rig = rig if rig is not None else load_rig()
    return specs_of(PlannerNodeParams, rig) + specs_of(core_type, rig)


def _force(msg: WrenchStamped) -> Vec:
    f = msg.wrench.force
    return np.array((f.x, f.y, f.z), dtype=np.float64)


class PlannerNode(Node):
    """The planner node (docs/design/planner_node.md)."""

    # The core's parameter type (a test may extend it with a throwaway parameter).
    core_type: type[PlannerParams] = PlannerParams

    def __init__(self, *, rig: RigConfig | None = None, hosted: bool = False,
                 **node_kwargs: Any) -> None:
        """hosted: the planner runs in drive_io's chain (`hosted_update`, exo4_control.
        planner_plugin): no joint_states subscription, free-running, restarted by the host."""
        super().__init__(NODE_NAME, **node_kwargs)
        self.hosted = hosted
        self._rig = rig if rig is not None else load_rig()
        t_s, core_type = self._rig.t_s, self.core_type
        self._pset = ParameterSet(
            self, parameter_specs(self._rig, core_type=core_type),
            build=lambda values: PlannerNodeParams.from_values(values, t_s=t_s,
                                                               core_type=core_type),
            on_change=self._swap_params)
        p = self._p = self._pset.value
        self.lockstep = not hosted and lockstep_from(
            p.sync, bool(self.get_parameter("use_sim_time").value))
        self.core = Planner(ExoModel(self._rig), p.core, t_s=t_s,
                            restart_time=self._rig.planner.restart_time,
                            soft_start_mass=self._rig.planner.soft_start_mass,
                            soft_start_time=self._rig.planner.soft_start_time)
        self._names = list(self._rig.joints.name)
        # Lockstep: stamp -> [joint state, f_ua, f_la] until complete.
        self._slots: dict[int, list[Any]] = {}
        self._done_ns = -1                  # newest stamp computed
        self._f_ua: Vec | None = None       # free-running: the latest forces
        self._f_la: Vec | None = None
        self._reset_pending = True
        self._force_fault = False          # support_sensing said it withholds forces
        self._arrived: dict[int, float] = {}   # lockstep: stamp -> joint state arrival
        self.ticks = 0
        self.held_ticks = 0                # answered without forces (fault or timeout)
        self.invalid_ticks = 0
        self.damped_ticks = 0
        self.clamped_ticks = 0
        self.dropped = 0
        self.duplicates = 0
        self.bad_inputs = 0
        self.resets = 0
        self._last: PlannerOutput | None = None
        # Pre-built outputs.
        self._traj = JointTrajectory()
        self._traj.joint_names = list(self._names)
        self._point = JointTrajectoryPoint()
        self._traj.points = [self._point]
        self._est = PointStamped()
        self._est.header.frame_id = "base"
        self._traj_pub = self.create_publisher(JointTrajectory, topics.JOINT_REFERENCE,
                                               WRITER_QOS)
        self._est_pub = self.create_publisher(PointStamped, topics.HUMAN_POSITION_ESTIMATE,
                                              WRITER_QOS)
        self._restart = RestartTriggers(self, self.request_reset, follow_enable=not hosted)
        self._inputs = {
            **({} if hosted else {topics.JOINT_STATES: self.create_subscription(
                JointState, topics.JOINT_STATES, self._on_joint_state, LOOP_QOS)}),
            topics.UPPER_ARM_FORCE: self.create_subscription(
                WrenchStamped, topics.UPPER_ARM_FORCE, lambda m: self._on_force(1, m),
                LOOP_QOS),
            topics.LOWER_ARM_FORCE: self.create_subscription(
                WrenchStamped, topics.LOWER_ARM_FORCE, lambda m: self._on_force(2, m),
                LOOP_QOS),
            topics.DRIVE_ENABLE: self._restart.subscription}
        self._outputs = {topics.JOINT_REFERENCE: self._traj_pub,
                         topics.HUMAN_POSITION_ESTIMATE: self._est_pub}
        self.create_subscription(String, topics.PROTECTIVE_STOP, self._on_protective_stop,
                                 STOP_EVENT_QOS)
        if self.lockstep:
            self.create_timer(_CHECK_PERIOD, self._check_missing,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._diag = DiagnosticsPublisher(self, self._health, period=p.diagnostics_period)
        self.get_logger().info(
            f"planner up: m_vd {p.core.m_vd.tolist()} kg, b_vd {p.core.b_vd.tolist()} N s/m, "
            f"k_hat_s_la {p.core.k_hat_s_la.tolist()} N/m, "
            f"{'lockstep' if self.lockstep else 'free-running'}")
        self._check_bandwidth(p.core)

    # --- parameters ----------------------------------------------------------------
    @property
    def params(self) -> PlannerNodeParams:
        return self._p

    def _swap_params(self, old: PlannerNodeParams, new: PlannerNodeParams) -> None:
        self._p = new
        if not np.array_equal(old.core.pack(), new.core.pack()):
            self.core.set_params(new.core, blend_time=new.blend_time)
            self.get_logger().info(
                f"gains blended in over {new.blend_time:g} s: m_vd {new.core.m_vd.tolist()}, "
                f"b_vd {new.core.b_vd.tolist()}, k_vd {new.core.k_vd.tolist()}, k_hat_s_la "
                f"{new.core.k_hat_s_la.tolist()}, k_f {new.core.k_f.tolist()}")
            self._check_bandwidth(new.core)

    def _check_bandwidth(self, core: PlannerParams) -> None:
        """Warn when the gains need a faster joint position loop than rig.yaml's c(s)
        crossover (impedance.min_joint_bandwidth, joint-loop damping 0.7; k = k_hat_s_la
        + k_vd, the planner's own estimate of the stiffness it pushes against)."""
        need = min_joint_bandwidth(core.m_vd, core.b_vd, core.k_hat_s_la + core.k_vd)
        self.min_joint_bandwidth = need
        have = self._rig.current_loop.position_bandwidth
        if need > have:
            self.get_logger().warning(
                f"these gains need a joint position loop faster than {need:.0f} rad/s to be "
                f"stable in position form (b_vd/(2 z m_vd) + 2 z k/b_vd, z = 0.7); rig.yaml's "
                f"position_bandwidth is {have:g} rad/s: raise m_vd, or use softer supports "
                f"(k_s_la and k_hat_s_la)")

    # --- the 1 kHz path --------------------------------------------------------------
    def _on_joint_state(self, msg: JointState) -> None:
        if len(msg.position) != N_JOINTS or len(msg.velocity) != N_JOINTS or \
                (msg.name and list(msg.name) != self._names):
            self.bad_inputs += 1
            return
        if not self.lockstep:
            ns = to_nanoseconds(msg.header.stamp)
            if ns <= self._done_ns:
                self.duplicates += 1
                return
            if self._f_ua is not None and self._f_la is not None:
                self._tick(msg, self._f_ua, self._f_la)
            return
        self._slot(0, msg)

    def _on_force(self, index: int, msg: WrenchStamped) -> None:
        if self.lockstep:
            if self._force_fault:
                # support_sensing publishes again: the fault is over.  (The tick that was
                # already held meanwhile stays held; the drives are stopped by then.)
                self._force_fault = False
                self.get_logger().info("support forces are back: ticks use them again")
            self._slot(index, msg)
        elif index == 1:
            self._f_ua = _force(msg)
        else:
            self._f_la = _force(msg)

    def _slot(self, index: int, msg: Any) -> None:
        ns = to_nanoseconds(msg.header.stamp)
        if ns <= self._done_ns:
            self.duplicates += 1
            return
        slot = self._slots.get(ns)
        if slot is None:
            slot = self._slots[ns] = [None, None, None]
            if len(self._slots) > _KEEP:
                oldest = min(self._slots)
                del self._slots[oldest]
                self._arrived.pop(oldest, None)
                self.dropped += 1
        slot[index] = msg
        if index == 0:
            self._arrived[ns] = time.monotonic()
        if slot[0] is None or slot[1] is None or slot[2] is None:
            if slot[0] is not None and self._force_fault:
                self._complete(ns, held=True)
            return
        self._complete(ns, held=False)

    def _complete(self, ns: int, *, held: bool) -> None:
        """Compute tick `ns` (its joint state is in); held: without forces."""
        slot = self._slots.pop(ns)
        self._arrived.pop(ns, None)
        for old in [s for s in self._slots if s < ns]:
            del self._slots[old]         # older ticks that never completed
            self._arrived.pop(old, None)
            self.dropped += 1
        if held:
            self.held_ticks += 1
            self._tick(slot[0], _NAN3, _NAN3)
        else:
            self._tick(slot[0], _force(slot[1]), _force(slot[2]))

    def _on_protective_stop(self, msg: String) -> None:
        if "support_sensing" not in msg.data or self._force_fault:
            return
        self._force_fault = True
        self.get_logger().warning(f"support_sensing withholds forces ({msg.data}): ticks "
                                  f"without them hold the last reference")
        for ns in sorted(s for s, slot in self._slots.items() if slot[0] is not None):
            if ns in self._slots:
                self._complete(ns, held=True)

    def _check_missing(self) -> None:
        now = time.monotonic()
        late = [ns for ns, t in self._arrived.items() if now - t > self._p.input_timeout]
        for ns in sorted(late):
            if ns not in self._slots:
                continue
            self.get_logger().warning(
                f"tick {ns * 1e-9:.3f} s: no support forces after "
                f"{self._p.input_timeout:g} s; holding the last reference",
                throttle_duration_sec=2.0)
            self._complete(ns, held=True)

    def _tick(self, js: JointState, f_ua: Vec, f_la: Vec) -> None:
        ns = to_nanoseconds(js.header.stamp)
        out = self._step(ns, np.array(js.position, dtype=np.float64),
                         np.array(js.velocity, dtype=np.float64), f_ua, f_la)
        if out is not None:
            self.publish_outputs(ns)

    def _step(self, ns: int, q: Vec, dq: Vec, f_ua: Vec, f_la: Vec,
              limited: Vec | None = None) -> PlannerOutput | None:
        """One tick of the core (None: a (re)start from a non-finite state)."""
        if self._reset_pending:
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
                self.bad_inputs += 1
                return None
            # Every reset after the first is a restart after a stop: a soft start.
            self.core.reset(q, dq, soft=self.resets > 0)
            self._reset_pending = False
            self.resets += 1
        out = self.core.step(q, dq, f_ua, f_la, limited=limited)
        self._done_ns = ns
        self.ticks += 1
        if not out.valid:
            self.invalid_ticks += 1
        if out.damped:
            self.damped_ticks += 1
        if out.clamped.any():
            self.clamped_ticks += 1
        self._last = out
        return out

    def publish_outputs(self, ns: int) -> None:
        """joint_reference and human_position_estimate of the last tick, stamped `ns`."""
        out = self._last
        if out is None:
            return
        traj, point = self._traj, self._point
        set_stamp_ns(traj.header.stamp, ns)
        point.positions = out.q_r.tolist()
        point.velocities = out.dq_r.tolist()
        point.accelerations = out.ddq_r.tolist()
        self._traj_pub.publish(traj)
        est = self._est
        set_stamp_ns(est.header.stamp, ns)
        x = out.x_hat_h_la
        est.point.x, est.point.y, est.point.z = float(x[0]), float(x[1]), float(x[2])
        self._est_pub.publish(est)

    # --- hosted in drive_io's chain (exo4_control.planner_plugin) ----------------------
    def hosted_update(self, ns: int, q: Vec, dq: Vec, f_ua: Vec | None, f_la: Vec | None,
                      out: tuple[Vec, Vec, Vec, Vec], *, limited: Vec | None = None) -> None:
        """One tick on drive_io's checked state; f_ua, f_la: the forces of this very
        sample (chained) or None for the latest received on the force topics (NaN until
        both have come: the core holds); limited: per joint the direction the last
        command was limited in (the realizable reference).  Writes q_r, dq_r, ddq_r,
        x_hat_h_la into `out`."""
        if f_ua is None or f_la is None:
            f_ua = _NAN3 if self._f_ua is None else self._f_ua
            f_la = _NAN3 if self._f_la is None else self._f_la
        res = self._step(ns, q, dq, f_ua, f_la, limited)
        if res is None:
            raise ControlInputError("planner: cannot (re)start from a non-finite state")
        for dst, src in zip(out, (res.q_r, res.dq_r, res.ddq_r, res.x_hat_h_la), strict=True):
            np.copyto(dst, src)

    def chain(self) -> None:
        """Chained mode: the forces come with each tick; their topics are off."""
        for topic in (topics.UPPER_ARM_FORCE, topics.LOWER_ARM_FORCE):
            sub = self._inputs.pop(topic, None)
            if sub is not None:
                self.destroy_subscription(sub)

    # --- (re)start -------------------------------------------------------------------
    def request_reset(self) -> None:
        """Re-initialise the core from the next tick's measured state."""
        self._reset_pending = True

    # --- diagnostics -------------------------------------------------------------------
    def _health(self) -> Health:
        last = self._last
        if last is None:
            level, message = Level.OK, "waiting for joint_states and both support forces"
        elif not last.valid:
            level, message = Level.WARN, "holding the last reference: invalid input"
        elif self.core.blending:
            level, message = Level.OK, "running, blending new gains"
        else:
            level, message = Level.OK, "running"
        eff = self.core.effective_params
        values: dict[str, Any] = {
            "sync": "lockstep" if self.lockstep else "free_running", "ticks": self.ticks,
            "invalid_ticks": self.invalid_ticks, "held_ticks": self.held_ticks,
            "force_fault": self._force_fault, "damped_ticks": self.damped_ticks,
            "clamped_ticks": self.clamped_ticks, "dropped": self.dropped,
            "duplicates": self.duplicates, "bad_inputs": self.bad_inputs,
            "resets": self.resets, "m_vd": eff.m_vd, "b_vd": eff.b_vd, "k_vd": eff.k_vd,
            "k_hat_s_la": eff.k_hat_s_la, "k_f": eff.k_f,
            "min_joint_bandwidth": self.min_joint_bandwidth}
        if last is not None:
            values.update({"x_hat_h_la": last.x_hat_h_la, "f_h_la": last.f_h_la,
                           "sigma_min": last.sigma_min})
        # DDS matches per topic (bringup waits for them before starting the plant).
        values.update({f"publishers {t}": s.get_publisher_count()
                       for t, s in self._inputs.items()})
        values.update({f"subscribers {t}": p.get_subscription_count()
                       for t, p in self._outputs.items()})
        return Health(level, message, values)


def main(args: list[str] | None = None) -> int:
    """Entry point of the `planner` executable."""
    return run(lambda: PlannerNode(), args, name=NODE_NAME, description=__doc__ or "",
               parameters=lambda: parameter_specs(core_type=PlannerNode.core_type))


if __name__ == "__main__":
    sys.exit(main())
