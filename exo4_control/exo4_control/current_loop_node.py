"""current_loop: the per-joint DOB-based DLTC current loop (eq. 25) as a ROS node.

Every joint_states (q rad, dq rad/s, tau_L Nm) yields at once one current_command
(effort = i_r in V, the joint state's stamp) from the `CurrentLoop` core, with the
compensator of `mode` (dob_dltc | sltc | none) and the planner's joint_reference q_r
(lockstep: the one stamped t_k - t_s).  Synchronisation, restarts and run-time
parameters: docs/design/current_loop_node.md.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from exo4_description.controller import REFERENCE_STALE, ControllerStop
from exo4_description.model import ExoModel
from exo4_description.params import check_fields, param
from exo4_description.ros.diagnostics import DiagnosticsPublisher, Health, Level
from exo4_description.ros.params import (
    SYNC_MODES,
    ParameterSet,
    ParamSpec,
    ParamValue,
    SyncedNodeSettings,
    specs_of,
    t_s_reason,
)
from exo4_description.ros.qos import LOOP_QOS, WRITER_QOS
from exo4_description.ros.restart import RestartTriggers
from exo4_description.ros.spin import run
from exo4_description.ros.stamps import copy_stamp, set_stamp_ns, to_nanoseconds
from numpy.typing import NDArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from exo4_description import params as declared
from exo4_description import topics
from exo4_description.config import N_JOINTS, RigConfig, load_rig

from .current_loop import CurrentLoop
from .drive_model import DriveModel
from .errors import ControlInputError, ParameterError
from .params import CurrentLoopParams
from .reference_age import ReferenceAge

__all__ = ["NODE_NAME", "SYNC_MODES", "CurrentLoopNodeParams", "CurrentLoopNode",
           "parameter_specs", "lockstep_from", "main"]

NODE_NAME = "current_loop"
_REF_KEEP = 64          # references kept by stamp (lockstep needs only the last one or two)

Vec = NDArray[np.float64]


def lockstep_from(sync: str, use_sim_time: bool) -> bool:
    """Whether `sync` means lockstep: auto follows use_sim_time (the lockstep plant's clock)."""
    if sync not in SYNC_MODES:
        raise ParameterError(f"sync: expected one of {SYNC_MODES}, got {sync!r}")
    return use_sim_time if sync == "auto" else sync == "lockstep"


@dataclass(frozen=True)
class CurrentLoopNodeParams(SyncedNodeSettings):
    """current_loop's parameters: the shared node settings (t_s, diagnostics_period,
    sync), the ROS-side ones declared here and the core's `CurrentLoopParams` (`core`,
    whose fields are declared there)."""

    core: CurrentLoopParams = field(kw_only=True)
    reference_max_age: int = param(int, unit="control periods",
                                   rig="current_loop.reference_max_age", bounds=(1, 1000),
                                   description="hosted: a planner reference older than this "
                                   "(its stamp against the sample's) counts as stale")
    reference_stale_ticks: int = param(int, unit="ticks",
                                       rig="current_loop.reference_stale_ticks",
                                       bounds=(0, 100000), description="hosted: more than "
                                       "this many ticks in a row on a stale planner reference "
                                       "trip reference_stale")

    def __post_init__(self) -> None:
        check_fields(self, ParameterError, "current_loop")

    @classmethod
    def from_values(cls, values: Mapping[str, ParamValue], *, t_s: float,
                    omega_n: Vec) -> CurrentLoopNodeParams:
        core = declared.from_values(CurrentLoopParams, values)
        core.validate_for(t_s, omega_n)       # raises ParameterError: the change is refused
        out = declared.from_values(cls, values, core=core)
        reason = t_s_reason(out.t_s, t_s)
        if reason is not None:
            raise ParameterError(reason)
        return out


def parameter_specs(rig: RigConfig | None = None) -> tuple[ParamSpec, ...]:
    """current_loop's parameters (declared on CurrentLoopNodeParams and CurrentLoopParams);
    the core's ROS ranges are the ones verified stable at rig.yaml's t_s (`VALID`)."""
    rig = rig if rig is not None else load_rig()
    core = tuple(s.with_bounds(CurrentLoopParams.valid_range(s.name, rig.t_s))
                 if s.name in CurrentLoopParams.VALID else s
                 for s in specs_of(CurrentLoopParams, rig))
    return specs_of(CurrentLoopNodeParams, rig) + core


class CurrentLoopNode(Node):
    """The current_loop node (docs/design/current_loop_node.md)."""

    def __init__(self, *, rig: RigConfig | None = None, hosted: bool = False,
                 **node_kwargs: Any) -> None:
        """hosted: the law runs in drive_io's thread (`hosted_update`, exo4_control.
        current_loop_plugin); no joint_states subscription, free-running references."""
        super().__init__(NODE_NAME, **node_kwargs)
        self.hosted = hosted
        self._rig = rig if rig is not None else load_rig()
        t_s = self._rig.t_s
        omega_n = np.array([DriveModel.from_params(d, t_s=t_s).omega_n
                            for d in self._rig.drives])
        self._pset = ParameterSet(
            self, parameter_specs(self._rig),
            build=lambda values: CurrentLoopNodeParams.from_values(values, t_s=t_s,
                                                                   omega_n=omega_n),
            on_change=self._swap_params)
        p = self._p = self._pset.value
        self.lockstep = not hosted and lockstep_from(
            p.sync, bool(self.get_parameter("use_sim_time").value))
        self.core = CurrentLoop(self._rig.drives, p.core, t_s=t_s,
                                soft_start_time=self._rig.planner.soft_start_time)
        self._model = ExoModel(self._rig)      # g(q): the torque a (re)start holds
        self._names = list(self._rig.joints.name)
        # Tick state.
        self._prev_ns: int | None = None       # stamp of the previous joint state
        self._t_s_ns = int(round(t_s * 1e9))
        self._reset_ns = -1                    # references older than this are not used
        self._reset_pending = True
        self._q_hold = np.zeros(N_JOINTS)
        self._refs: dict[int, Vec] = {}        # stamp (ns) -> q_r
        self._latest_ref_ns = -1
        self._pending: tuple[JointState, int] | None = None   # (joint state, needed stamp)
        # Counters (diagnostics).
        self.ticks = 0
        self.held_ticks = 0
        self.buffered = 0
        self.dropped = 0
        self.duplicates = 0
        self.bad_inputs = 0
        self.saturated_ticks = 0
        self.resets = 0
        self._window_ticks = 0
        self._window_sat = 0
        self._last_i = np.zeros(N_JOINTS)
        self.ref_age = [0] * 4                 # ticks whose reference was 0, 1, 2, >=3 t_s old
        self._staleness = ReferenceAge(t_s_ns=self._t_s_ns, max_age=p.reference_max_age,
                                       stale_ticks=p.reference_stale_ticks)
        # Pre-built output.
        self._cmd = JointState()
        self._cmd.name = list(self._names)
        self._cmd.effort = [0.0] * N_JOINTS
        self._pub = self.create_publisher(JointState, topics.CURRENT_COMMAND, WRITER_QOS)
        self._restart = RestartTriggers(self, self.request_reset, follow_enable=not hosted)
        self._inputs = {
            topics.JOINT_REFERENCE: self.create_subscription(
                JointTrajectory, topics.JOINT_REFERENCE, self._on_reference, LOOP_QOS),
            topics.DRIVE_ENABLE: self._restart.subscription}
        if not hosted:
            self._inputs[topics.JOINT_STATES] = self.create_subscription(
                JointState, topics.JOINT_STATES, self._on_joint_state, LOOP_QOS)
        self._diag = DiagnosticsPublisher(self, self._health, period=p.diagnostics_period)
        self.get_logger().info(
            f"current_loop up: mode {p.core.mode}, "
            f"{'lockstep' if self.lockstep else 'free-running'}, t_s {t_s:g} s")

    # --- parameters ----------------------------------------------------------------
    @property
    def params(self) -> CurrentLoopNodeParams:
        return self._p

    def _swap_params(self, old: CurrentLoopNodeParams, new: CurrentLoopNodeParams) -> None:
        self._p = new
        design_old = _design(old.core)
        design_new = _design(new.core)
        if design_new != design_old:
            self.core.set_params(new.core)            # keeps the new mode too
        elif new.core.mode != old.core.mode:
            self.core.set_mode(new.core.mode)
        self.get_logger().info(f"parameters changed: mode {new.core.mode}, "
                               f"{', '.join(f'{k} {_show(v)}' for k, v in design_new.items())}")

    # --- the 1 kHz path --------------------------------------------------------------
    def _on_joint_state(self, msg: JointState) -> None:
        ns = to_nanoseconds(msg.header.stamp)
        if self._prev_ns is not None and ns <= self._prev_ns:
            self.duplicates += 1              # a repeated or older sample: answered already
            return
        if self._pending is not None:
            self.dropped += 1                 # the plant moved on without the reference
            self._pending = None
        first = self._prev_ns is None
        self._prev_ns = ns
        # Lockstep samples are t_k = k t_s: the reference of the previous tick is stamped
        # one period earlier (not "the previous joint state", which a lost one would shift).
        need = None if first else ns - self._t_s_ns
        if self._reset_pending:
            self._answer(msg, ns, None)
            return
        if self.lockstep:
            if need is None or need < self._reset_ns:
                self._answer(msg, ns, None)
                return
            q_r = self._refs.get(need)
            if q_r is None:
                self._pending = (msg, need)
                self.buffered += 1
                return
            self._answer(msg, ns, q_r)
            return
        self._answer(msg, ns, self._latest_ref(ns))

    def _latest_ref(self, ns: int) -> Vec | None:
        """Free-running: the newest reference since the last (re)start, or None."""
        ref_ns = self._latest_ref_ns
        if ref_ns < self._reset_ns or ref_ns not in self._refs:
            return None
        age = (ns - ref_ns) // self._t_s_ns
        self.ref_age[min(max(age, 0), 3)] += 1
        return self._refs[ref_ns]

    def _answer(self, msg: JointState, ns: int, q_r: Vec | None) -> None:
        """Compute and publish i_r for one joint state; q_r None = hold the reset q."""
        if len(msg.position) != N_JOINTS or len(msg.velocity) != N_JOINTS or \
                len(msg.effort) != N_JOINTS or (msg.name and list(msg.name) != self._names):
            self.bad_inputs += 1
            return
        q = np.array(msg.position, dtype=np.float64)
        i_r = self._compute(ns, q, np.array(msg.velocity, dtype=np.float64),
                            np.array(msg.effort, dtype=np.float64), q_r)
        if i_r is None:
            return
        cmd = self._cmd
        copy_stamp(cmd.header.stamp, msg.header.stamp)
        cmd.effort = i_r.tolist()
        self._pub.publish(cmd)

    def _compute(self, ns: int, q: Vec, dq: Vec, tau_L: Vec, q_r: Vec | None
                 ) -> Vec | None:
        """i_r (4,) V of one tick (None: a (re)start with a non-finite q)."""
        if self._reset_pending:
            if not np.all(np.isfinite(q)):
                self.bad_inputs += 1
                return None
            # Every reset after the first is a restart after a stop: a soft start.
            self.core.reset(q, self._model.gravity_torque(q), soft=self.resets > 0)
            np.copyto(self._q_hold, q)
            self._reset_ns = ns
            self._reset_pending = False
            self.resets += 1
        if q_r is None:
            q_r = self._q_hold
            self.held_ticks += 1
        i_r = self.core.step(tau_L, dq, q_r, q)
        self.ticks += 1
        self._window_ticks += 1
        self._last_i = i_r
        if self.core.saturated.any():
            self.saturated_ticks += 1
            self._window_sat += 1
        return i_r

    # --- hosted in drive_io's thread (exo4_control.current_loop_plugin) ----------------
    def hosted_update(self, ns: int, q: Vec, dq: Vec, tau_L: Vec, out: Vec,
                      q_r: Vec | None = None) -> None:
        """i_r (4,) V into `out` for a sample drive_io has checked (finite q, dq, tau_L).
        q_r: the planner's reference of this very tick (chained), else the latest one
        received on joint_reference.  Raises ControllerStop(reference_stale) after
        writing `out` when the topic's reference has been too old for too long."""
        if self._prev_ns is not None and ns <= self._prev_ns:
            raise ControlInputError(f"current_loop: sample stamp {ns} ns does not advance "
                                    f"past {self._prev_ns} ns")
        self._prev_ns = ns
        restart = self._reset_pending
        chained = q_r is not None
        if chained:
            self.ref_age[0] += 1
        elif not restart:
            q_r = self._latest_ref(ns)
        i_r = self._compute(ns, q, dq, tau_L, q_r)
        if i_r is None:
            raise ControlInputError("current_loop: cannot (re)start from a non-finite q")
        np.copyto(out, i_r)
        if chained:
            return
        staleness = self._staleness
        if restart:
            staleness.restart()
        ref_ns = self._reset_ns if q_r is None else self._latest_ref_ns
        if staleness.update(ns, ref_ns):
            raise ControllerStop(REFERENCE_STALE, float(staleness.age), "periods", (
                f"{staleness.run} ticks in a row on a planner reference more than "
                f"{staleness.max_age} periods old (joint_reference stamped {ref_ns} ns"
                f"{', none since the (re)start' if q_r is None else ''}): is the planner "
                f"running?"))

    def chain(self) -> None:
        """Chained mode: the reference comes with each tick; joint_reference is off."""
        sub = self._inputs.pop(topics.JOINT_REFERENCE, None)
        if sub is not None:
            self.destroy_subscription(sub)

    def publish_command(self, ns: int, i_r: Vec) -> None:
        """The observers' copy of the command drive_io wrote, stamped `ns`."""
        cmd = self._cmd
        set_stamp_ns(cmd.header.stamp, ns)
        cmd.effort = i_r.tolist()
        self._pub.publish(cmd)

    def _on_reference(self, msg: JointTrajectory) -> None:
        if len(msg.points) != 1 or len(msg.points[0].positions) != N_JOINTS:
            self.bad_inputs += 1
            return
        ns = to_nanoseconds(msg.header.stamp)
        self._refs[ns] = np.array(msg.points[0].positions, dtype=np.float64)
        if ns > self._latest_ref_ns:
            self._latest_ref_ns = ns
        if len(self._refs) > _REF_KEEP:
            del self._refs[min(self._refs)]
        pending = self._pending
        if pending is not None and pending[1] == ns:
            self._pending = None
            self._answer(pending[0], to_nanoseconds(pending[0].header.stamp), self._refs[ns])

    # --- (re)start -------------------------------------------------------------------
    def request_reset(self) -> None:
        """Re-initialise from the next measured state (hold its q until a newer reference)."""
        self._reset_pending = True
        self._pending = None

    # --- diagnostics -------------------------------------------------------------------
    def _health(self) -> Health:
        window, sat = self._window_ticks, self._window_sat
        self._window_ticks = self._window_sat = 0
        duty = sat / window if window else 0.0
        if self.ticks == 0:
            level, message = Level.OK, "waiting for joint_states"
        elif self._pending is not None:
            level, message = Level.WARN, "waiting for the previous tick's joint_reference"
        elif duty > 0:
            level, message = Level.WARN, f"running, i_r saturated {100 * duty:.0f} % of ticks"
        else:
            level, message = Level.OK, "running"
        return Health(level, message, {
            "mode": self.core.mode, "sync": "lockstep" if self.lockstep else "free_running",
            "ticks": self.ticks, "held_ticks": self.held_ticks, "buffered": self.buffered,
            "dropped": self.dropped, "duplicates": self.duplicates,
            "bad_inputs": self.bad_inputs, "resets": self.resets,
            "hosted": self.hosted, "reference_age_ticks_0_1_2_3plus": list(self.ref_age),
            "reference_stale_run": self._staleness.run,
            "saturation_duty": duty, "saturated_ticks": self.saturated_ticks,
            "i_r": self._last_i, "omega_oc": self.core.omega_oc,
            # DDS matches per topic (bringup waits for them before starting the plant).
            **{f"publishers {t}": s.get_publisher_count() for t, s in self._inputs.items()},
            f"subscribers {topics.CURRENT_COMMAND}": self._pub.get_subscription_count(),
        })


def _show(value: float | tuple[float, ...]) -> str:
    if isinstance(value, tuple):
        return "[" + ", ".join(f"{x:g}" for x in value) + "]"
    return f"{value:g}"


def _design(core: CurrentLoopParams) -> dict[str, Any]:
    return {"omega_c": core.omega_c, "omega_oc_per_omega_n": core.omega_oc_per_omega_n,
            "position_bandwidth": core.position_bandwidth,
            "position_phase_margin_deg": core.position_phase_margin_deg,
            "position_load_inertia": core.position_load_inertia,
            "position_rolloff": core.position_rolloff,
            "mode_transfer_time": core.mode_transfer_time}


def main(args: list[str] | None = None) -> int:
    """Entry point of the `current_loop` executable."""
    return run(lambda: CurrentLoopNode(), args, name=NODE_NAME, description=__doc__ or "",
               parameters=parameter_specs)


if __name__ == "__main__":
    sys.exit(main())

