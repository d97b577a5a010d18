"""can_rig: drive_io with the canopen backend and the simulated CAN rig in one process.

python-can's `virtual` bus works inside one process only, so this executable holds two
nodes on one executor:

- `plant` (CanRigNode): the plant of exo4_sim (the same parameters as the `plant`
  executable; lockstep only) inside the simulated CiA 402 drives and CiA 401 module
  (exo4_sim.can_rig.devices); it publishes what the rig's hw/* topics do not carry:
  /clock, trial/human_position, trial/done, /diagnostics (sim_time, done);
- `drive_io` (exo4_drivers' node, its own parameters) with a `CanopenBackend` in
  lockstep mode on the virtual buses: the samples come from the TPDOs, i_r goes out as
  RPDOs, hw/support_raw is published from the CiA 401 TPDOs (by this node, the one that
  owns the bus in this process).

Lockstep: SYNC n+1 - the step of the plant - goes out once drive_io has answered sample
n and the barrier topics of the plant (the planner's joint_reference and current_command,
stamped t_n) are in, so the graph computes what the topic backend's graph computes, with
the bus's quantisation (torque set value 1/1000 of rated torque, analog inputs 1 mV and
10 V / 32768) in between.  `~/start` sends SYNC 0 once the graph is connected.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import rclpy
from exo4_description.model import ExoModel
from exo4_description.params import param
from exo4_description.ros.diagnostics import DiagnosticsPublisher, Health, Level
from exo4_description.ros.params import ParameterSet, ParamSpec, format_help
from exo4_description.ros.qos import CLOCK_QOS, LATCHED_QOS, LOOP_QOS, WRITER_QOS
from exo4_description.ros.spin import help_requested, make_executor, spin
from exo4_description.ros.stacks import enable_stack_dump, teardown_watchdog
from exo4_description.ros.stamps import set_stamp_ns, to_nanoseconds
from exo4_drivers.canopen import load_canopen_config
from exo4_drivers.canopen.ros import make_canopen_backend
from exo4_drivers.drive_io_node import DriveIo
from geometry_msgs.msg import PointStamped
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from exo4_description import topics
from exo4_description.config import RigConfig, load_rig

from ..errors import SimError
from ..perturbation import PlantPerturbation
from ..plant import Plant
from ..plant_node import BARRIER_TYPES, TRIAL_DONE, PlantNodeParams, make_trial
from ..plant_node import parameter_specs as plant_specs
from .compose import sim_rig_for, virtual_config

__all__ = ["CanRigParams", "CanRigNode", "parameter_specs", "main"]

NODE_NAME = "plant"


@dataclass(frozen=True)
class CanRigParams(PlantNodeParams):
    """The plant's parameters, plus the canopen configuration of the rig's buses."""

    canopen_config: str = param(str, unit="path", default="", description=(
        "drive_io's canopen.yaml, its buses moved to python-can's virtual interface; '' = "
        "the installed one"))


def parameter_specs(rig: RigConfig | None = None) -> tuple[ParamSpec, ...]:
    """The plant's parameters, plus the canopen configuration of the rig's buses."""
    return plant_specs(rig, params_type=CanRigParams)


class CanRigNode(Node):
    """The simulated CAN rig and the lockstep SYNC gate (module docstring)."""

    def __init__(self, *, rig: RigConfig | None = None, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self._rig = rig if rig is not None else load_rig()
        self._pset = ParameterSet(self, parameter_specs(self._rig),
                                  build=CanRigParams.from_values)
        p = self._p = self._pset.value
        if p.mode != "lockstep":
            raise SimError("can_rig: only mode lockstep is implemented (the SYNC paces the "
                           "plant)")
        self._t_s_ns = int(round(p.t_s * 1e9))
        self.trial = make_trial(p.trial, model=ExoModel(self._rig), kuka_turns=p.kuka_turns)
        perturbation = (PlantPerturbation.default() if p.perturbation == "default"
                        else PlantPerturbation.nominal())
        self.plant = Plant(self._rig, trial=self.trial, k_s_la=p.k_s_la, k_s_ua=p.k_s_ua,
                           perturbation=perturbation, seed=p.seed, noise=p.noise,
                           substeps=p.substeps, drive_enabled=False)
        duration = p.duration if p.duration > 0 else self.trial.duration
        self.n_steps = int(round(duration / p.t_s))
        self.duration = duration
        path = p.canopen_config or None
        names = tuple(self._rig.joints.name)
        self.cfg = virtual_config(load_canopen_config(path, joint_names=names))
        self.sim = sim_rig_for(self.cfg, self.plant)
        self._started = False
        self._done = False
        self._wall_start = 0.0
        self._barrier = {t: -1 for t in p.barrier_topics if t != topics.DRIVE_COMMAND}
        for t in self._barrier:
            self.create_subscription(BARRIER_TYPES[t], t, partial(self._on_barrier, t),
                                     LOOP_QOS)
        self._clock_pub = self.create_publisher(ClockMsg, topics.CLOCK, CLOCK_QOS)
        self._human_pub = self.create_publisher(PointStamped, topics.TRUE_HUMAN_POSITION,
                                                WRITER_QOS)
        self._done_pub = self.create_publisher(Bool, TRIAL_DONE, LATCHED_QOS)
        self._done_msg = Bool()
        self._done_pub.publish(self._done_msg)
        self._clock_msg = ClockMsg()
        self._human = PointStamped()
        self._human.header.frame_id = "base"
        self.backend = make_canopen_backend(self, names, t_s=p.t_s, config=self.cfg,
                                            mode="lockstep", sync_gate=self._gate,
                                            before_sample=self._before_sample)
        self.create_service(Trigger, "~/start", self._srv_start)
        self._diag = DiagnosticsPublisher(self, self._health, period=p.diagnostics_period)
        self.get_logger().info(
            f"can_rig up: trial {self.trial.name} ({duration:g} s), buses "
            f"{[b.channel for b in self.cfg.buses]}, barrier {list(self._barrier)}")

    # --- lockstep ------------------------------------------------------------------
    def _gate(self, n: int) -> bool:
        """May SYNC n+1 go out (n = -1: the first)?"""
        if not self._started or self._done:
            return False
        if n >= self.n_steps:
            self._finish()
            return False
        ns = n * self._t_s_ns
        return n < 0 or all(stamp == ns for stamp in self._barrier.values())

    def _on_barrier(self, topic: str, msg: Any) -> None:
        self._barrier[topic] = to_nanoseconds(msg.header.stamp)
        self.backend.try_advance()

    def _before_sample(self, stamp_ns: int) -> None:
        """The clock first, so a use_sim_time node has t_n when the data comes."""
        set_stamp_ns(self._clock_msg.clock, stamp_ns)
        self._clock_pub.publish(self._clock_msg)
        if self.trial.attach_la:
            x = self.sim.sample.truth.x_h_la
            hp = self._human
            set_stamp_ns(hp.header.stamp, stamp_ns)
            hp.point.x, hp.point.y, hp.point.z = float(x[0]), float(x[1]), float(x[2])
            self._human_pub.publish(hp)

    def _srv_start(self, request: Trigger.Request, response: Trigger.Response
                   ) -> Trigger.Response:
        if not self._started:
            self._started = True
            self._wall_start = time.monotonic()
            self.backend.try_advance()
        response.success, response.message = True, "started"
        return response

    def _finish(self) -> None:
        if self._done:
            return
        self._done = True
        wall = time.monotonic() - self._wall_start
        be = self.backend
        self.get_logger().info(
            f"trial done: {self.plant.t:.3f} s plant time in {wall:.2f} s wall, "
            f"{self.sim.steps} steps, {be.cycles} SYNC cycles, {be.missing_cycles} missing, "
            f"{be.duplicate_frames} duplicate frames")
        self._done_msg.data = True
        self._done_pub.publish(self._done_msg)

    def _health(self) -> Health:
        wall = max(time.monotonic() - self._wall_start, 1e-9) if self._started else math.inf
        return Health(Level.OK if self._started else Level.WARN,
                      "trial done" if self._done else ("running" if self._started else
                                                       "waiting to start"), {
            "mode": "lockstep", "trial": self.trial.name, "sim_time": self.plant.t,
            "duration": self.duration, "real_time_factor": self.plant.t / wall,
            "steps": self.sim.steps, "done": self._done,
            "drives_enabled": self.plant.drive_enabled,
            "sync_cycles": self.backend.cycles, "missing_cycles": self.backend.missing_cycles,
            "drive_states": ",".join(self.backend.drive_states)})

    def destroy_node(self) -> None:
        try:
            self.backend.close()
        finally:
            self.sim.close()
            super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the `can_rig` executable (--help: this text and the parameters)."""
    wants_help, extra = help_requested(args)
    if wants_help:
        try:
            print(format_help(NODE_NAME, __doc__ or "", parameter_specs()), flush=True)
        except BrokenPipeError:     # `can_rig --help | head`: the reader left
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    if extra:
        print(f"can_rig: unknown arguments {extra}; parameters go after --ros-args",
              file=sys.stderr)
        return 2
    enable_stack_dump()   # SIGUSR1: the stacks in the log (exo4_description.ros.stacks)
    rclpy.init(args=None if args is None else list(args))
    nodes: list[Node] = []
    status = 0
    try:
        rig_node = CanRigNode()
        nodes.append(rig_node)
        drive_io = DriveIo(backend=rig_node.backend)
        nodes.insert(0, drive_io)
        executor = make_executor()
        for n in nodes:
            executor.add_node(n)
        spin(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # noqa: BLE001 - one line for a start-up failure
        print(f"can_rig: {exc}", file=sys.stderr)
        status = 1
    finally:
        with teardown_watchdog():   # a DDS teardown that deadlocks ends (ros.stacks)
            for n in nodes:
                n.destroy_node()
            rclpy.try_shutdown()
    return status


if __name__ == "__main__":
    sys.exit(main())
