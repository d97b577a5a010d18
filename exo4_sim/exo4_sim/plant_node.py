"""plant: the virtual rig, a ROS node around the numpy plant (exo4_sim.plant.Plant).

It publishes what the rig's I/O would deliver, stamped with the plant's time t_k = k t_s
(sample k, from 0): hw/joint_raw (encoder counts, torque-sensor V), hw/support_raw
(force-sensor V), trial/human_position (the true x_h_la, sim only), /clock and
trial/done; it consumes hw/drive_command (i_r in V) and hw/drive_enable (the amplifiers
start disabled).  Types and meanings: exo4_description.topics.

Modes (`mode`, read-only):

- lockstep: the plant publishes sample k, then waits until every `barrier_topics` topic
  has delivered the message stamped t_k (by default hw/drive_command, whose i_r it
  applies, the planner's joint_reference - the reference of tick k is then in before
  sample k+1 exists - and current_command, so that the current loop cannot fall behind
  while drive_io answers a stopped drive without it);
  then it advances one t_s with that i_r held and publishes sample k+1.  The graph then
  computes exactly what the in-process runner (exo4_sim.experiments) computes, and the
  simulation runs as fast as the graph answers.  If a barrier has not completed after
  `lockstep_timeout` wall seconds it advances anyway with the command it has for t_k or
  zero (a warning is logged; `timeouts` counts them), so a dead graph cannot hang it.
- free_running: a steady-clock timer at t_s advances with the latest command (held,
  like the amplifier's analog input).  Samples are still stamped with plant time.

Start: the first sample is published only once the graph is connected (each of its
outputs has a matched subscriber, each barrier topic a matched publisher, and
hw/drive_enable has been received), either when `~/start` (std_srvs/Trigger) is called
(it answers with what is missing) or, with `autostart`, `start_delay` s after the graph
first looked connected (time for the hops the plant cannot see to match too).

End: after `duration` s of plant time (0 = the trial's own length; trial none runs until
stopped) and once the last sample's barrier is complete, it publishes trial/done, logs the
counts and the real-time factor, and holds (`on_end` hold) or exits (exit).

Run-time parameters: k_s_la, k_s_ua (the supports' true stiffness, N/m per axis) are
blended linearly to a new value over `stiffness_blend_time` (a spring stiffness step
with the spring deflected would jolt the arm).  Everything else is read-only.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from functools import partial
from typing import Any, Self

import numpy as np
from exo4_description.model import ExoModel
from exo4_description.params import ANY_LENGTH, check_fields, param
from exo4_description.ros.diagnostics import DiagnosticsPublisher, Health, Level
from exo4_description.ros.params import (
    NodeSettings,
    ParameterSet,
    ParamSpec,
    ParamValue,
    number,
    specs_of,
    t_s_reason,
    texts,
)
from exo4_description.ros.qos import CLOCK_QOS, LATCHED_QOS, LOOP_QOS, WRITER_QOS
from exo4_description.ros.spin import run
from exo4_description.ros.stamps import set_stamp_ns, to_nanoseconds
from geometry_msgs.msg import PointStamped, WrenchStamped
from numpy.typing import NDArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from exo4_description import params as declared
from exo4_description import topics
from exo4_description.config import N_JOINTS, RigConfig, load_rig

from .errors import SimError
from .perturbation import PlantPerturbation
from .plant import Plant, RawSensors
from .trials import Trial, idle_trial, kuka_trial, step_trial

__all__ = ["NODE_NAME", "MODES", "TRIALS", "BARRIER_TYPES", "DEFAULT_BARRIER", "TRIAL_DONE",
           "PlantNodeParams", "PlantNode", "parameter_specs", "make_trial", "main"]

NODE_NAME = "plant"
MODES = ("lockstep", "free_running")
TRIALS = ("kuka", "step_q1", "step_q2", "step_q3", "step_q4", "step_all", "none")
PERTURBATIONS = ("default", "nominal")
TRIAL_DONE = topics.TRIAL_DONE
# Topics the lockstep plant can wait for, with their types; each carries the stamp of
# the sample it answers in its header.
BARRIER_TYPES: Mapping[str, type] = {
    topics.DRIVE_COMMAND: JointState,
    topics.JOINT_REFERENCE: JointTrajectory,
    topics.CURRENT_COMMAND: JointState,
    # support_sensing's forces: not in the default barrier (the planner's reference comes
    # after them); a graph without a planner waits for them so that a force stop of
    # sample k (published before that sample's force) is out before sample k + 1 exists.
    # A force sample support_sensing withholds (a sensor fault) then costs a timeout.
    topics.UPPER_ARM_FORCE: WrenchStamped,
    topics.LOWER_ARM_FORCE: WrenchStamped,
}
# Every node of the loop answers each sample before the next one exists, so none can lag
# behind and lose samples from its (keep-last) queue: with the drives stopped drive_io
# answers at once, and only current_command keeps the current loop in step.
DEFAULT_BARRIER = (topics.DRIVE_COMMAND, topics.JOINT_REFERENCE, topics.CURRENT_COMMAND)
_CHECK_PERIOD = 0.02   # s, steady clock: lockstep timeout and autostart checks
_WARN_EVERY = 2.0      # s, at most one timeout warning per this wall time

Vec = NDArray[np.float64]


@dataclass(frozen=True)
class PlantNodeParams(NodeSettings):
    """The plant node's parameters, each declared once, with the shared node settings
    (t_s: one plant step; diagnostics_period)."""

    mode: str = param(str, unit="-", default="lockstep", choices=MODES, description=(
        "lockstep: advance once the barrier topics answered the sample (deterministic, as "
        "fast as the graph); free_running: a steady-clock timer at t_s with the latest "
        "command"))
    trial: str = param(str, unit="-", default="kuka", choices=TRIALS, description=(
        "the coupling trial: kuka (Sec. 7 circle), step_q1..step_q4, step_all (Sec. 5 20 "
        "deg human joint steps), none (nothing attached)"))
    duration: float = param(unit="s", default=0.0, bounds=(0.0, 1.0e6), description=(
        "plant time after which the trial ends; 0 = the trial's own length (kuka: 0.5 s + "
        "ramp + turns 2 pi / 1 rad/s; steps: 3 s; none: never)"))
    kuka_turns: float = param(unit="-", default=2.0, bounds=(0.01, 1000.0), description=(
        "kuka trial: revolutions of the circle after the 1 s ramp"))
    k_s_la: Vec = param(shape=3, unit="N/m", rig="supports.lower_arm.k_s", rule="> 0",
                        bounds=(1.0, 1.0e6), runtime=True, description=(
                            "true stiffness K_s_la of the lower-arm support springs, per "
                            "axis of lower_arm_support"))
    k_s_ua: Vec = param(shape=3, unit="N/m", rig="supports.upper_arm.k_s", rule="> 0",
                        bounds=(1.0, 1.0e6), runtime=True, description=(
                            "true stiffness K_s_ua of the upper-arm support springs, per "
                            "axis of upper_arm_support"))
    stiffness_blend_time: float = param(unit="s", default=0.5, bounds=(0.0, 60.0),
                                        runtime=True, description=(
                                            "a k_s change is blended in linearly over this "
                                            "plant time; 0 = step"))
    perturbation: str = param(str, unit="-", default="default", choices=PERTURBATIONS,
                              description=("plant mismatch against rig.yaml: default (the "
                                           "documented modest mismatch of "
                                           "PlantPerturbation.default) or nominal"))
    seed: int = param(int, unit="-", default=0, bounds=(0, 2 ** 31 - 1),
                      description="seed of the sensor-noise generator")
    noise: bool = param(bool, unit="bool", default=True,
                        description="add the rig.yaml sensor noise (seeded)")
    substeps: int = param(int, unit="-", default=4, bounds=(1, 100),
                          description="integration sub-steps per control period")
    barrier_topics: tuple[str, ...] = param(
        str, ANY_LENGTH, unit="-", default=DEFAULT_BARRIER, choices=tuple(BARRIER_TYPES),
        runtime=True, description=(
            "lockstep: topics whose message stamped t_k must be in before the plant leaves "
            "sample k; hw/drive_command supplies i_r and should be one; at run time it may "
            "shrink to a subset of the start-up set (drop a node that died, instead of "
            "waiting lockstep_timeout for it every sample)"))
    lockstep_timeout: float = param(unit="s", default=2.0, bounds=(0.01, 600.0),
                                    runtime=True, description=(
                                        "lockstep: wall time a sample may wait for its "
                                        "barrier before the plant advances with zero (or "
                                        "the command it has)"))
    hold_at_start: bool = param(bool, unit="bool", default=False, description=(
        "start with the amplifiers already holding the arm still (Plant.reset(hold=True), "
        "as the drives take the load over from the brakes); false: zero current at t = 0, "
        "the arm sags until the loop acts"))
    autostart: bool = param(bool, unit="bool", default=True, description=(
        "start by itself start_delay after the graph looks connected; false: wait for "
        "~/start"))
    start_delay: float = param(unit="s", default=1.0, bounds=(0.0, 60.0), description=(
        "autostart: wall time between the graph looking connected and the first sample"))
    clock_every: int = param(int, unit="samples", default=10, bounds=(1, 1000), description=(
        "publish /clock with every n-th sample (the nodes on use_sim_time only stamp "
        "diagnostics and logs with it; every /clock message is a callback in each of them)"))
    on_end: str = param(str, unit="-", default="hold", choices=("hold", "exit"), description=(
        "at the end of the trial: hold (stay up, idle) or exit"))

    def __post_init__(self) -> None:
        check_fields(self, SimError, "plant")
        if len(set(self.barrier_topics)) != len(self.barrier_topics):
            raise SimError(f"plant.barrier_topics: duplicates in {list(self.barrier_topics)}")

    @classmethod
    def from_values(cls, values: Mapping[str, ParamValue]) -> Self:
        return declared.from_values(cls, values)


def parameter_specs(rig: RigConfig | None = None, *,
                    params_type: type[PlantNodeParams] = PlantNodeParams
                    ) -> tuple[ParamSpec, ...]:
    """The plant node's parameters (declared on PlantNodeParams); defaults from rig.yaml."""
    return specs_of(params_type, rig if rig is not None else load_rig())


def _cross_rules(rig: RigConfig, values: Mapping[str, ParamValue]) -> str | None:
    return t_s_reason(number(values, "t_s"), rig.t_s)


def make_trial(name: str, *, model: ExoModel, kuka_turns: float = 2.0) -> Trial:
    """The trial the `trial` parameter names (contacts registered with the nominal model)."""
    if name == "kuka":
        return kuka_trial(model=model, turns=kuka_turns)
    if name == "step_all":
        return step_trial(None, model=model)
    if name.startswith("step_q") and name[6:] in ("1", "2", "3", "4"):
        return step_trial(int(name[6:]) - 1, model=model)
    if name == "none":
        return idle_trial(model=model)
    raise SimError(f"plant: unknown trial {name!r}, expected one of {TRIALS}")


class PlantNode(Node):
    """The virtual rig (see the module docstring)."""

    # The parameters' type (a test may extend it with a throwaway parameter).
    params_type: type[PlantNodeParams] = PlantNodeParams

    def __init__(self, *, rig: RigConfig | None = None, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self._rig = rig if rig is not None else load_rig()
        self._barrier_start: frozenset[str] | None = None   # set once the subs exist
        self._pset = ParameterSet(self, parameter_specs(self._rig,
                                                        params_type=self.params_type),
                                  build=self.params_type.from_values,
                                  check=self._check_values,
                                  on_change=self._swap_params)
        p = self._p = self._pset.value
        self._lockstep = p.mode == "lockstep"
        model = ExoModel(self._rig)
        self.trial = make_trial(p.trial, model=model, kuka_turns=p.kuka_turns)
        perturbation = (PlantPerturbation.default() if p.perturbation == "default"
                        else PlantPerturbation.nominal())
        self.plant = Plant(self._rig, trial=self.trial, k_s_la=p.k_s_la, k_s_ua=p.k_s_ua,
                           perturbation=perturbation, seed=p.seed, noise=p.noise,
                           substeps=p.substeps, drive_enabled=False)
        self._t_s_ns = int(round(p.t_s * 1e9))
        self._clock_every = p.clock_every
        duration = p.duration if p.duration > 0 else (
            math.inf if p.trial == "none" else self.trial.duration)
        self.duration = duration
        self.n_steps = (math.inf if math.isinf(duration)
                        else int(round(duration / p.t_s)))   # samples 0..n_steps
        # Stiffness blending: (start, end, t0 [s plant time], T [s]) per support.
        self._k_now = {"la": np.array(p.k_s_la), "ua": np.array(p.k_s_ua)}
        self._blend: dict[str, tuple[Vec, Vec, float, float]] = {}
        # State of the loop.
        self._k = -1                      # index of the last sample published
        self._sample_ns = -1
        self._started = False
        self._done = False
        self._enable_seen = False
        self._cmd = np.zeros(N_JOINTS)    # latest valid i_r (V)
        self._cmd_ns = -1
        self._barrier_ns = {t: -1 for t in p.barrier_topics}
        self._barrier_start = frozenset(p.barrier_topics)
        self._sent_at = 0.0               # monotonic time sample k was published
        self._wall_start = 0.0
        self._wall_end = 0.0
        self._ready_since: float | None = None
        self._last_warn = -math.inf
        self.failure: str | None = None
        self.timeouts = 0
        self.bad_commands = 0
        self.samples_published = 0
        self.steps = 0
        self.commands = 0
        # Pre-built messages: the 1 kHz path fills numbers and stamps only.
        self._joint_raw = JointState()
        self._joint_raw.name = list(self._rig.joints.name)
        self._support_raw = JointState()
        self._support_raw.name = list(topics.SUPPORT_CHANNELS)
        self._human = PointStamped()
        self._human.header.frame_id = "base"
        self._clock_msg = ClockMsg()
        self._joint_pub = self.create_publisher(JointState, topics.JOINT_RAW, WRITER_QOS)
        self._support_pub = self.create_publisher(JointState, topics.SUPPORT_RAW, WRITER_QOS)
        self._human_pub = self.create_publisher(PointStamped, topics.TRUE_HUMAN_POSITION,
                                                WRITER_QOS)
        self._clock_pub = self.create_publisher(ClockMsg, topics.CLOCK, CLOCK_QOS)
        self._done_pub = self.create_publisher(Bool, TRIAL_DONE, LATCHED_QOS)
        self._subs = {}
        self._subs[topics.DRIVE_COMMAND] = self.create_subscription(
            JointState, topics.DRIVE_COMMAND, self._on_drive_command, LOOP_QOS)
        for topic in p.barrier_topics:
            if topic != topics.DRIVE_COMMAND:
                self._subs[topic] = self.create_subscription(
                    BARRIER_TYPES[topic], topic, partial(self._on_barrier, topic), LOOP_QOS)
        self._enable_sub = self.create_subscription(Bool, topics.DRIVE_ENABLE, self._on_enable,
                                                    LATCHED_QOS)
        self.create_service(Trigger, "~/start", self._srv_start)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(_CHECK_PERIOD, self._check, clock=steady)
        self._step_timer = None
        if not self._lockstep:
            self._step_timer = self.create_timer(p.t_s, self._free_tick, clock=steady,
                                                 autostart=False)
        self._done_msg = Bool()
        self._done_msg.data = False
        self._done_pub.publish(self._done_msg)
        self._diag = DiagnosticsPublisher(self, self._health, period=p.diagnostics_period)
        self.get_logger().info(
            f"plant up: {p.mode}, trial {self.trial.name} ({duration:g} s), k_s_la "
            f"{p.k_s_la.tolist()} N/m, perturbation {p.perturbation}, seed {p.seed}, noise "
            f"{p.noise}, barrier {list(p.barrier_topics) if self._lockstep else '-'}; "
            + ("starts by itself once connected" if p.autostart else "waiting for ~/start"))

    # --- parameters ----------------------------------------------------------------
    @property
    def params(self) -> PlantNodeParams:
        return self._p

    def _check_values(self, values: Mapping[str, ParamValue]) -> str | None:
        reason = _cross_rules(self._rig, values)
        if reason is None and self._barrier_start is not None:
            extra = set(texts(values, "barrier_topics")) - self._barrier_start
            if extra:
                reason = (f"barrier_topics may only shrink at run time (to a subset of "
                          f"{sorted(self._barrier_start)}); not subscribed: {sorted(extra)}")
        return reason

    def _swap_params(self, old: PlantNodeParams, new: PlantNodeParams) -> None:
        self._p = new
        if new.barrier_topics != old.barrier_topics:
            self._barrier_ns = {t: self._barrier_ns.get(t, -1) for t in new.barrier_topics}
            self.get_logger().info(f"barrier -> {list(new.barrier_topics)}")
            if self._lockstep:
                self._try_advance()
        t = self.plant.t
        for tag in ("la", "ua"):
            target = getattr(new, f"k_s_{tag}")
            if not np.array_equal(target, getattr(old, f"k_s_{tag}")):
                self._blend[tag] = (self._k_now[tag].copy(), np.array(target), t,
                                    new.stiffness_blend_time)
                self.get_logger().info(f"k_s_{tag} -> {target.tolist()} N/m over "
                                       f"{new.stiffness_blend_time:g} s")
                if new.stiffness_blend_time == 0.0:
                    self._apply_blend(t)

    def _apply_blend(self, t: float) -> None:
        """Move each blending support stiffness to its value at plant time t."""
        for tag, (start, end, t0, T) in list(self._blend.items()):
            alpha = 1.0 if T <= 0.0 else min(max((t - t0) / T, 0.0), 1.0)
            k = start + alpha * (end - start)
            self._k_now[tag] = k
            self.plant.set_stiffness(**{f"k_s_{tag}": k})
            if alpha >= 1.0:
                del self._blend[tag]

    # --- start ---------------------------------------------------------------------
    def missing(self) -> list[str]:
        """What the graph still lacks before the first sample (empty: ready)."""
        out = []
        for name, pub in (("subscriber of " + topics.JOINT_RAW, self._joint_pub),
                          ("subscriber of " + topics.SUPPORT_RAW, self._support_pub)):
            if pub.get_subscription_count() < 1:
                out.append(name)
        for topic, sub in self._subs.items():
            if sub.get_publisher_count() < 1:
                out.append("publisher of " + topic)
        if not self._enable_seen:
            out.append(topics.DRIVE_ENABLE + " message")
        return out

    def start(self) -> tuple[bool, str]:
        """Publish the first sample if the graph is connected; (started, reason)."""
        if self._started:
            return True, "already started"
        missing = self.missing()
        if missing:
            return False, "not connected yet, missing: " + ", ".join(missing)
        self._started = True
        self._wall_start = time.monotonic()
        # Sample 0 as the in-process runner takes it: reset() re-seeds the noise, and
        # with hold_at_start it needs the drives enabled (hw/drive_enable is in by now).
        self._publish(self.plant.reset(hold=self._p.hold_at_start))
        if self._step_timer is not None:
            self._step_timer.reset()
        self.get_logger().info(f"started: first sample published ({self._p.mode})")
        return True, "started"

    def _srv_start(self, request: Trigger.Request, response: Trigger.Response
                   ) -> Trigger.Response:
        response.success, response.message = self.start()
        return response

    # --- the loop ------------------------------------------------------------------
    def _publish(self, raw: RawSensors) -> None:
        self._k += 1
        ns = self._sample_ns = self._k * self._t_s_ns
        js = self._joint_raw
        set_stamp_ns(js.header.stamp, ns)
        js.position = raw.encoder_counts.astype(np.float64).tolist()
        js.effort = raw.torque_v.tolist()
        sr = self._support_raw
        set_stamp_ns(sr.header.stamp, ns)
        sr.effort = raw.support_v.tolist()
        if self._k % self._clock_every == 0:
            set_stamp_ns(self._clock_msg.clock, ns)
            # The clock first: a use_sim_time node then has t_k when the data comes.
            self._clock_pub.publish(self._clock_msg)
        x_h = raw.truth.x_h_la
        if self.trial.attach_la:
            hp = self._human
            set_stamp_ns(hp.header.stamp, ns)
            hp.point.x, hp.point.y, hp.point.z = float(x_h[0]), float(x_h[1]), float(x_h[2])
            self._human_pub.publish(hp)
        self._support_pub.publish(sr)
        self._joint_pub.publish(js)
        self.samples_published += 1
        self._sent_at = time.monotonic()

    def _advance(self, i_r: Vec) -> None:
        """Leave sample k: step one t_s with i_r held and publish sample k + 1 (or end)."""
        if self._k >= self.n_steps:
            self._finish()
            return
        if self._blend:
            self._apply_blend(self.plant.t)
        try:
            raw = self.plant.step(i_r)
        except SimError as exc:
            # A diverged plant cannot go on: say so and end with an error status.
            self.failure = f"plant step at t = {self.plant.t:.3f} s failed: {exc}"
            self.get_logger().error(self.failure)
            self.context.try_shutdown()
            return
        self.steps += 1
        self._publish(raw)

    def _finish(self) -> None:
        if self._done:
            return
        self._done = True
        self._wall_end = time.monotonic()
        if self._step_timer is not None:
            self._step_timer.cancel()
        wall = self._wall_end - self._wall_start
        # Logged before trial/done goes out: whoever waits for it may stop us at once.
        self.get_logger().info(
            f"trial done: {self.plant.t:.3f} s plant time in {wall:.2f} s wall "
            f"(real-time factor {self.real_time_factor:.3f}), {self.steps} steps, "
            f"{self.samples_published} samples published, {self.commands} commands, "
            f"{self.timeouts} lockstep timeouts")
        self._done_msg.data = True
        self._done_pub.publish(self._done_msg)
        if self._p.on_end == "exit":
            self.context.try_shutdown()

    @property
    def real_time_factor(self) -> float:
        """Plant time per wall time since the first sample (0 before it)."""
        if not self._started:
            return 0.0
        end = self._wall_end if self._done else time.monotonic()
        return self.plant.t / max(end - self._wall_start, 1e-9)

    def _on_drive_command(self, msg: JointState) -> None:
        effort = msg.effort
        if len(effort) != N_JOINTS:
            self.bad_commands += 1
            return
        cmd = np.array(effort, dtype=np.float64)
        if not np.all(np.isfinite(cmd)):
            self.bad_commands += 1     # drive_io never sends one; hold the last good i_r
            return
        self._cmd = cmd
        self._cmd_ns = to_nanoseconds(msg.header.stamp)
        self.commands += 1
        if self._lockstep and topics.DRIVE_COMMAND in self._barrier_ns:
            self._barrier_ns[topics.DRIVE_COMMAND] = self._cmd_ns
            self._try_advance()

    def _on_barrier(self, topic: str, msg: Any) -> None:
        if topic not in self._barrier_ns:
            return                            # dropped from the barrier at run time
        self._barrier_ns[topic] = to_nanoseconds(msg.header.stamp)
        if self._lockstep:
            self._try_advance()

    def _try_advance(self) -> None:
        if not self._started or self._done:
            return
        ns = self._sample_ns
        for stamp in self._barrier_ns.values():
            if stamp != ns:
                return
        self._advance(self._cmd if self._cmd_ns == ns else np.zeros(N_JOINTS))

    def _free_tick(self) -> None:
        if self._started and not self._done:
            self._advance(self._cmd)

    def _on_enable(self, msg: Bool) -> None:
        self._enable_seen = True
        on = bool(msg.data)
        if on != self.plant.drive_enabled:
            self.plant.drive_enabled = on
            self.get_logger().info(f"drives {'enabled' if on else 'disabled'}")

    def _check(self) -> None:
        now = time.monotonic()
        p = self._p
        if not self._started:
            if p.autostart:
                if self.missing():
                    self._ready_since = None
                elif self._ready_since is None:
                    self._ready_since = now
                elif now - self._ready_since >= p.start_delay:
                    self.start()
            return
        if not self._lockstep or self._done or now - self._sent_at <= p.lockstep_timeout:
            return
        self.timeouts += 1
        waiting = [t for t, s in self._barrier_ns.items() if s != self._sample_ns]
        if now - self._last_warn >= _WARN_EVERY:
            self._last_warn = now
            self.get_logger().warning(
                f"lockstep timeout at t = {self.plant.t:.3f} s: no answer on {waiting} "
                f"within {p.lockstep_timeout:g} s; advancing with "
                + ("the command received" if self._cmd_ns == self._sample_ns
                   else "zero i_r") + f" ({self.timeouts} timeouts so far)")
        self._advance(self._cmd if self._cmd_ns == self._sample_ns else np.zeros(N_JOINTS))

    # --- diagnostics ---------------------------------------------------------------
    def _health(self) -> Health:
        if not self._started:
            level, message = Level.WARN, "waiting to start: " + (
                ", ".join(self.missing()) or "ready")
        elif self._done:
            level, message = Level.OK, "trial done"
        elif self.timeouts:
            level, message = Level.WARN, f"running, {self.timeouts} lockstep timeouts"
        else:
            level, message = Level.OK, "running"
        return Health(level, message, {
            "mode": self._p.mode, "trial": self.trial.name,
            "sim_time": self.plant.t, "duration": self.duration,
            "real_time_factor": self.real_time_factor,
            "samples_published": self.samples_published, "steps": self.steps,
            "commands": self.commands, "bad_commands": self.bad_commands,
            "timeouts": self.timeouts, "drives_enabled": self.plant.drive_enabled,
            "k_s_la": self._k_now["la"], "k_s_ua": self._k_now["ua"],
            "done": self._done, **self.matched(),
        })

    def matched(self) -> dict[str, int]:
        """DDS matches per topic: 'subscribers <topic>' of each output, 'publishers
        <topic>' of each input (bringup waits for them before ~/start)."""
        out = {f"subscribers {topic}": pub.get_subscription_count()
               for topic, pub in ((topics.JOINT_RAW, self._joint_pub),
                                  (topics.SUPPORT_RAW, self._support_pub),
                                  (topics.TRUE_HUMAN_POSITION, self._human_pub))}
        for topic, sub in self._subs.items():
            out[f"publishers {topic}"] = sub.get_publisher_count()
        out[f"publishers {topics.DRIVE_ENABLE}"] = self._enable_sub.get_publisher_count()
        return out


def main(args: list[str] | None = None) -> int:
    """Entry point of the `plant` executable (exit status 1 when the plant failed)."""
    made: list[PlantNode] = []

    def factory() -> PlantNode:
        made.append(PlantNode())
        return made[-1]
    status = run(factory, args, name=NODE_NAME, description=__doc__ or "",
                 parameters=lambda: parameter_specs(params_type=PlantNode.params_type))
    if made and made[0].failure is not None:
        print(f"{NODE_NAME}: {made[0].failure}", file=sys.stderr)
        return 1
    return status


if __name__ == "__main__":
    sys.exit(main())
