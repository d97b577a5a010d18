"""The timing plant: a free-running 1 kHz stand-in for the virtual rig that times the loop.

It plays the plant's side of the hw/* contract (exo4_description.topics) with the
plant's message sizes, and no physics, so the loop under test is only what answers it:

- every period (a steady-clock timer at `--rate`) it publishes hw/joint_raw (names
  q1..q4, position = encoder counts of a slow 0.5 Hz, 0.05 rad sine about mid-range,
  effort = the torque sensors' zero-torque volts), optionally hw/support_raw (6 channels,
  zero-force volts, `--support`, for the full graph with support_sensing + planner);
  the stamp is the sample time (epoch + k * period, integer ns) and the send instant
  t_send[k] is CLOCK_MONOTONIC just before publishing;
- it takes hw/drive_command (the answer, matched by stamp), noting the first arrival
  per sample, duplicates, and whether i_r was non-zero (proof that the current loop,
  not drive_io's stop path, answered);
- with `--expect-enable` it watches hw/drive_enable (latched): answers count only while
  it is True (drive_io publishes False on a trip, and answers with zeros then); with
  `--rearm` it calls drive_io/enable once the trip is seen and counts the re-arms
  (`--passive S`: only this, for S seconds, beside the real plant node).

The same process times the floor (bench/echo.py answers instead of the graph), so the
floor and exo4 differ only in what answers.  It measures once the first answer has come
plus `--warmup` s, for `--duration` s, then waits `--grace` s for stragglers, writes
an .npz (see `_save`) and exits on its own; with no answer after `--startup-timeout` s
it exits with status 3.  Markers on stdout (MEASURE_START, MEASURE_END) let the
orchestrator sample the other processes' CPU time over the same window.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from exo4_description.ros.qos import LATCHED_QOS
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger
from transport_options import EXECUTORS, QOS_CHOICES, make_executor, qos_profile, spin_executor

from exo4_description import topics
from exo4_description.config import load_rig

__all__ = ["TimingPlant", "main"]

_TABLE = 2000          # samples of the sine table (one 0.5 Hz period at 1 kHz)


class TimingPlant(Node):
    """See the module docstring."""

    def __init__(self, args: argparse.Namespace) -> None:
        super().__init__("timing_plant")
        rig = load_rig()
        self.period_ns = int(round(1e9 / args.rate))
        self.args = args
        capacity = int((args.startup_timeout + args.warmup + args.duration + 5) * args.rate)
        self.send_ns = np.zeros(capacity, dtype=np.int64)
        self.arrival_ns = np.zeros(capacity, dtype=np.int64)      # 0 = not (yet) answered
        self.answers = np.zeros(capacity, dtype=np.int16)
        self.nonzero = np.zeros(capacity, dtype=np.bool_)
        self.enabled_at_arrival = np.zeros(capacity, dtype=np.bool_)
        self.capacity = capacity
        self.k = -1
        self.k_start = -1            # first sample of the window
        self.k_end = -1              # one past the last sample of the window
        self.first_answer_ns = 0
        self.t_start_ns = 0
        self.unmatched = 0
        # Without drive_io (the floor) nothing publishes hw/drive_enable: count as on.
        self.enabled = not args.expect_enable
        self.enable_events: list[tuple[int, bool]] = []
        self.rearms = 0
        self.last_rearm_answer = ""
        self.done = False
        self.status = 0
        self.epoch_ns = (time.time_ns() // 1_000_000_000) * 1_000_000_000
        # Counts of a slow sine about mid-range (eq. 1: q_m = q - q_0).
        mid = 0.5 * (rig.joints.q_min + rig.joints.q_max)
        phase = 2 * math.pi * np.arange(_TABLE) / _TABLE
        q = mid[None, :] + 0.05 * np.sin(phase)[:, None]
        counts = np.floor((q - rig.q_0[None, :]) * rig.joints.counts_per_rad[None, :])
        self.table = [row.tolist() for row in counts]
        qos = qos_profile(args.qos)
        self.raw = JointState()
        self.raw.name = list(rig.joints.name)
        self.raw.position = self.table[0]
        self.raw.effort = [float(v) for v in rig.torque_sensors.offset]
        self.raw_pub = self.create_publisher(JointState, topics.JOINT_RAW, qos)
        self.support = None
        if args.support:
            self.support = JointState()
            self.support.name = list(topics.SUPPORT_CHANNELS)
            self.support.effort = [float(v) for v in (*rig.upper_arm.force_offset,
                                                      *rig.lower_arm.force_offset)]
            self.support_pub = self.create_publisher(JointState, topics.SUPPORT_RAW, qos)
        self.create_subscription(JointState, topics.DRIVE_COMMAND, self._on_command, qos)
        self.create_subscription(Bool, topics.DRIVE_ENABLE, self._on_enable, LATCHED_QOS)
        self.enable_client = None
        self.was_enabled = False
        if args.rearm:
            self.enable_client = self.create_client(Trigger, "drive_io/enable")
            self.create_timer(0.2, self._rearm, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.t_begin_ns = time.monotonic_ns()
        if args.passive > 0:
            # Only the re-arm service: the real plant node publishes the samples.
            self.timer = self.create_timer(args.passive, self._finish_passive,
                                           clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self.timer = self.create_timer(1.0 / args.rate, self._tick,
                                           clock=Clock(clock_type=ClockType.STEADY_TIME))

    # --- the 1 kHz path ------------------------------------------------------------
    def _tick(self) -> None:
        k = self.k + 1
        if self.args.wall_end and self.k_end >= 0 and \
                time.monotonic_ns() - self.t_start_ns >= self.args.duration * 1e9:
            self.k_end = k       # --wall-end: the window is `duration` s of wall clock
        if k >= self.capacity or (self.k_end >= 0 and k >= self.k_end):
            self._finish()
            return
        self.k = k
        stamp_ns = self.epoch_ns + k * self.period_ns
        raw = self.raw
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        raw.header.stamp.sec = sec
        raw.header.stamp.nanosec = nanosec
        raw.position = self.table[k % _TABLE]
        self.send_ns[k] = time.monotonic_ns()
        self.raw_pub.publish(raw)
        if self.support is not None:
            self.support.header.stamp.sec = sec
            self.support.header.stamp.nanosec = nanosec
            self.support_pub.publish(self.support)
        if self.k_start < 0 and self.first_answer_ns:
            if self.send_ns[k] - self.first_answer_ns >= self.args.warmup * 1e9:
                self.k_start = k
                self.k_end = k + int(round(self.args.duration * self.args.rate))
                self.t_start_ns = int(self.send_ns[k])
                print(f"MEASURE_START {k} {self.t_start_ns}", flush=True)
        elif not self.first_answer_ns and \
                self.send_ns[k] - self.t_begin_ns > self.args.startup_timeout * 1e9:
            print(f"timing_plant: no hw/drive_command within {self.args.startup_timeout} s",
                  file=sys.stderr, flush=True)
            self.status = 3
            self._finish()

    def _on_command(self, msg: JointState) -> None:
        t = time.monotonic_ns()
        stamp = msg.header.stamp
        k = (stamp.sec * 1_000_000_000 + stamp.nanosec - self.epoch_ns) // self.period_ns
        if not 0 <= k <= self.k:
            self.unmatched += 1
            return
        if self.answers[k] == 0:
            self.arrival_ns[k] = t
            self.nonzero[k] = any(msg.effort)
            self.enabled_at_arrival[k] = self.enabled
            if not self.first_answer_ns:
                self.first_answer_ns = t
        self.answers[k] += 1

    # --- enable state --------------------------------------------------------------
    def _on_enable(self, msg: Bool) -> None:
        on = bool(msg.data)
        self.enable_events.append((time.monotonic_ns(), on))
        self.enabled = on
        self.was_enabled |= on

    def _rearm(self) -> None:
        """Every 0.2 s: after a trip (enabled once, now off), ask drive_io to re-arm."""
        if self.enabled or not self.was_enabled or self.enable_client is None or self.done:
            return
        if self.enable_client.service_is_ready():
            future = self.enable_client.call_async(Trigger.Request())
            future.add_done_callback(self._rearm_answer)
            self.rearms += 1

    def _rearm_answer(self, future: Any) -> None:
        response = future.result()
        if response is not None and response.message != self.last_rearm_answer:
            self.last_rearm_answer = response.message
            print(f"timing_plant: drive_io/enable -> success={response.success}: "
                  f"{response.message}", file=sys.stderr, flush=True)

    def _finish_passive(self) -> None:
        self.done = True
        self.timer.cancel()
        self._save(Path(self.args.out))
        self.context.try_shutdown()

    # --- the end -------------------------------------------------------------------
    def _finish(self) -> None:
        if self.done:
            return
        self.done = True
        self.timer.cancel()
        if self.k_end >= 0:
            print(f"MEASURE_END {self.k_end} {time.monotonic_ns()}", flush=True)
        self.create_timer(self.args.grace, self._save_and_stop)

    def _save_and_stop(self) -> None:
        self._save(Path(self.args.out))
        self.context.try_shutdown()

    def _save(self, path: Path) -> None:
        """npz: window [k_start, k_end) of send/arrival instants (CLOCK_MONOTONIC, ns),
        answer counts, the non-zero flag, the enable state at arrival, and counters."""
        a, b = max(self.k_start, 0), (self.k_end if self.k_end >= 0 else self.k + 1)
        b = min(b, self.k + 1)
        events = np.array(self.enable_events, dtype=np.int64).reshape(-1, 2)
        np.savez(path, k0=np.int64(a), period_ns=np.int64(self.period_ns),
                 epoch_ns=np.int64(self.epoch_ns), send_ns=self.send_ns[a:b],
                 arrival_ns=self.arrival_ns[a:b], answers=self.answers[a:b],
                 nonzero=self.nonzero[a:b], enabled_at_arrival=self.enabled_at_arrival[a:b],
                 enable_events=events, unmatched=np.int64(self.unmatched),
                 rearms=np.int64(self.rearms), status=np.int64(self.status),
                 measured=np.bool_(self.k_start >= 0), cpu_s=np.float64(time.process_time()),
                 samples_sent=np.int64(self.k + 1),
                 window_wall_ns=np.int64(time.monotonic_ns() - self.t_start_ns
                                         if self.t_start_ns else 0))


def _parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="timing_plant", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help=".npz to write")
    p.add_argument("--duration", type=float, default=10.0, help="measured s")
    p.add_argument("--warmup", type=float, default=2.0, help="s after the first answer")
    p.add_argument("--startup-timeout", type=float, default=30.0, help="s")
    p.add_argument("--grace", type=float, default=0.05, help="s to wait for stragglers")
    p.add_argument("--wall-end", action="store_true",
                   help="end the window after --duration s of wall clock, not after "
                        "duration x rate samples (a loaded machine delays the timer; "
                        "the periods it skipped show in the sample spacing)")
    p.add_argument("--rate", type=float, default=1000.0, help="Hz")
    p.add_argument("--executor", choices=EXECUTORS, default="events")
    p.add_argument("--qos", choices=QOS_CHOICES, default="loop")
    p.add_argument("--support", action="store_true", help="also publish hw/support_raw")
    p.add_argument("--rearm", action="store_true", help="call drive_io/enable after a trip")
    p.add_argument("--passive", type=float, default=0.0, metavar="SECONDS",
                   help="publish nothing: only watch hw/drive_enable and re-arm (with "
                        "--rearm) for SECONDS, for runs with the real plant node")
    p.add_argument("--expect-enable", action="store_true",
                   help="answers count only while hw/drive_enable is True (drive_io)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    from rclpy.utilities import remove_ros_args
    full = list(sys.argv if argv is None else argv)
    args = _parse(remove_ros_args(full)[1:])
    rclpy.init(args=full)
    node = TimingPlant(args)
    executor = make_executor(args.executor, context=node.context)
    executor.add_node(node)
    try:
        spin_executor(executor, node.context.ok)
    except KeyboardInterrupt:
        node.status = node.status or 130
        node._save(Path(args.out))
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return node.status


if __name__ == "__main__":
    sys.exit(main())
