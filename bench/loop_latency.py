"""Benchmark 1: the 1 kHz loop across processes, beside the raw rclpy floor, in one run.

    .venv/bin/python bench/loop_latency.py [--duration 60] [--block 20]
        [--configs floor,separate,composed,inline] [--fifo] [--quick]

What runs: a timing plant (bench/timing_plant.py) free-running at 1 kHz on the wall
clock plays the rig's side of hw/* (exo4_description.topics) and times the answers.
What answers it is the configuration:

  floor      bench/echo.py: hw/joint_raw -> hw/drive_command at once.  The raw rclpy
             ping-pong between two processes with the nodes' executor (EventsExecutor),
             QoS (LOOP_QOS) and message sizes: the floor exo4 is compared with.
  separate   drive_io and current_loop as two processes (the default layout): raw ->
             drive_io -> joint_states -> current_loop -> current_command -> drive_io
             -> hw/drive_command.
  composed   the same two node classes in one process on one EventsExecutor
             (bench/composed.py).
  inline     composed, drive_io calling current_loop's callback directly and the
             loop's DDS publishes after hw/drive_command (composed.py --inline; a
             prototype of the ros2_control-like layout, not a product layout).
  standin    drive_io + bench/echo.py --role current_loop (no control law): what the
             extra hops and drive_io cost on their own.
  full       separate + support_sensing + planner (the timing plant also publishes
             hw/support_raw): the loop with the whole graph loading the machine.
  floor_single, floor_best_effort
             the floor with SingleThreadedExecutor / best-effort depth-1 QoS.
  udp        raw Python UDP ping-pong on localhost, no ROS (bench/udp_pingpong.py).

Variants, appended to a configuration's name (combinable, e.g. separate+fifo+gc):
"+fifo" every process at SCHED_FIFO 80 (only when this process may; otherwise skipped
with the reason); "+gc" every process with the GC policy "freeze" (realtime.py);
"+mlock" mlockall in every process; "+pin" the plant on CPU 0 and every responder on
CPU 1.  All through bench/node_runner.py, so the nodes run unchanged.  `--fifo` adds
the +fifo variant of each configuration asked for.

The measurement is split into blocks of `--block` s; every round runs one block of each
configuration (the order rotated per round), so the floor and exo4 see the same machine
state, and each configuration totals `--duration` s.  Every block starts its processes
on a fresh ROS domain limited to localhost, waits for the first answer plus a warm-up,
measures, and stops everything (SIGINT, then SIGTERM, then SIGKILL).

Figures (latency_stats.py defines them): round trip median/p99/p99.9/max, late periods
(answer lost or more than one period after the sample), the ratio of each to the floor
(pooled, and the median of the per-round ratios), drive_io's joint_states spacing
(traced at its publish call), the hop split of the round trip (each process traces its
publish and receive instants on CLOCK_MONOTONIC, tracing.py), CPU use per process over
the window, GC passes.  The JSON goes to bench/results/loop_latency-<time>/summary.json
with the raw per-block data and process logs beside it.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import re
import socket
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from exo4_description.ros.process import Process
from exo4_description.ros.testing import (
    WaitTimeoutError,
    allocate_domain_id,
    format_param,
    release_domain_id,
)
from latency_stats import distribution, events_by_stamp, hop_medians, loop_stats, spacing_stats
from processes import BENCH_DIR, PYTHON, bench_process, runner_command
from realtime import fifo_permitted
from results import machine_state, new_run_dir, write_json
from tracing import PUBLISH, PUBLISH_CALL, RECEIVE

from exo4_description import topics

__all__ = ["CONFIGS", "Proc", "LoopConfig", "main"]

FIFO_PRIORITY = 80
NS = "/exo4"   # the robot namespace; each block runs in a private variant of it


def block_namespace(tag: str) -> str:
    """A namespace no other graph on the machine uses: a graph that happens to share the
    ROS domain (another engineer's test picking the same id) cannot reach this block."""
    return f"{NS}_bench_{os.getpid()}_{re.sub(r'[^A-Za-z0-9_]', '_', tag)}"


@dataclass(frozen=True)
class Proc:
    """One responder process: a module with main() or a bench script, with arguments."""

    label: str
    target: str
    args: tuple[str, ...] = ()
    params: tuple[tuple[str, Any], ...] = ()


@dataclass(frozen=True)
class LoopConfig:
    """What answers the timing plant, and the event chain a sample passes."""

    name: str
    description: str
    responders: tuple[Proc, ...]
    chain: tuple[tuple[str, str, int], ...]     # (process label, topic, PUBLISH/RECEIVE)
    plant_args: tuple[str, ...] = ()
    requires: tuple[str, ...] = ()              # modules that must exist
    udp: bool = False
    real_plant: bool = False                    # the exo4_sim plant node, free-running
    fifo: bool = False
    variants: tuple[str, ...] = ()              # of VARIANTS
    spacing_of: tuple[str, str] | None = None   # (process label, topic) publish spacing
    extra_params: dict[str, tuple[tuple[str, Any], ...]] = field(default_factory=dict)


_ECHO = str(BENCH_DIR / "echo.py")
_COMPOSED = str(BENCH_DIR / "composed.py")
_DRIVE_IO = "exo4_drivers.drive_io_node"
_CURRENT_LOOP = "exo4_control.current_loop_node"
_PLANNER = "exo4_control.planner_node"
_SUPPORT = "exo4_drivers.support_sensing_node"
_PLANT = "exo4_sim.plant_node"
_RECORDER = "exo4_drivers.recorder_node"
_HOSTED = (("controllers", ["current_loop"]),)   # drive_io runs the current loop itself
_CHAINED = (("controllers", ["support_sensing", "planner", "current_loop"]),)  # the rig's
_HOSTED_CHAIN = (("plant", topics.JOINT_RAW, PUBLISH), ("drive_io", topics.JOINT_RAW, RECEIVE),
                 ("drive_io", topics.DRIVE_COMMAND, PUBLISH),
                 ("plant", topics.DRIVE_COMMAND, RECEIVE))


def _exo4_chain(dio: str, cl: str) -> tuple[tuple[str, str, int], ...]:
    return (("plant", topics.JOINT_RAW, PUBLISH), (dio, topics.JOINT_RAW, RECEIVE),
            (dio, topics.JOINT_STATES, PUBLISH), (cl, topics.JOINT_STATES, RECEIVE),
            (cl, topics.CURRENT_COMMAND, PUBLISH), (dio, topics.CURRENT_COMMAND, RECEIVE),
            (dio, topics.DRIVE_COMMAND, PUBLISH), ("plant", topics.DRIVE_COMMAND, RECEIVE))


_FLOOR_CHAIN = (("plant", topics.JOINT_RAW, PUBLISH), ("echo", topics.JOINT_RAW, RECEIVE),
                ("echo", topics.DRIVE_COMMAND, PUBLISH),
                ("plant", topics.DRIVE_COMMAND, RECEIVE))

CONFIGS: dict[str, LoopConfig] = {
    "floor": LoopConfig(
        "floor", "raw rclpy ping-pong, 2 processes, EventsExecutor, LOOP_QOS",
        (Proc("echo", _ECHO, ("--role", "floor")),), _FLOOR_CHAIN),
    "floor_single": LoopConfig(
        "floor_single", "raw rclpy ping-pong, SingleThreadedExecutor, LOOP_QOS",
        (Proc("echo", _ECHO, ("--role", "floor", "--executor", "single")),), _FLOOR_CHAIN,
        plant_args=("--executor", "single")),
    "floor_best_effort": LoopConfig(
        "floor_best_effort", "raw rclpy ping-pong, EventsExecutor, best effort depth 1",
        (Proc("echo", _ECHO, ("--role", "floor", "--qos", "best_effort")),), _FLOOR_CHAIN,
        plant_args=("--qos", "best_effort")),
    "separate": LoopConfig(
        "separate", "drive_io and current_loop as separate processes (default layout)",
        (Proc("drive_io", _DRIVE_IO), Proc("current_loop", _CURRENT_LOOP)),
        _exo4_chain("drive_io", "current_loop"), requires=(_DRIVE_IO, _CURRENT_LOOP),
        spacing_of=("drive_io", topics.JOINT_STATES)),
    "composed": LoopConfig(
        "composed", "drive_io + current_loop in one process on one EventsExecutor",
        (Proc("composed", _COMPOSED),), _exo4_chain("composed", "composed"),
        requires=(_DRIVE_IO, _CURRENT_LOOP), spacing_of=("composed", topics.JOINT_STATES)),
    "inline": LoopConfig(
        "inline", "composed, drive_io calling current_loop directly (prototype, "
        "composed.py --inline): no DDS hop inside the loop",
        (Proc("composed", _COMPOSED, ("--inline",)),),
        (("plant", topics.JOINT_RAW, PUBLISH), ("composed", topics.JOINT_RAW, RECEIVE),
         ("composed", topics.DRIVE_COMMAND, PUBLISH), ("plant", topics.DRIVE_COMMAND, RECEIVE)),
        requires=(_DRIVE_IO, _CURRENT_LOOP), spacing_of=("composed", topics.JOINT_STATES)),
    "hosted": LoopConfig(
        "hosted", "drive_io running the current loop in its own thread (controllers:="
        "[current_loop]): read, law, write in one callback",
        # No planner here: the hosted law holds the start pose, which reference_stale
        # (docs/design/safety.md) would stop after 54 samples; the largest count it accepts.
        (Proc("drive_io", _DRIVE_IO, params=(*_HOSTED, ("reference_stale_ticks", 100000))),),
        _HOSTED_CHAIN,
        requires=(_DRIVE_IO, _CURRENT_LOOP), spacing_of=("drive_io", topics.JOINT_STATES)),
    "rig": LoopConfig(
        "rig", "the rig's layout: drive_io hosting the chain support_sensing -> planner -> "
        "current_loop, and trial_recorder (bench/soak.py)",
        (Proc("drive_io", _DRIVE_IO, params=_CHAINED), Proc("recorder", _RECORDER)),
        _HOSTED_CHAIN, plant_args=("--support", "--wall-end"),
        requires=(_DRIVE_IO, _CURRENT_LOOP, _PLANNER, _SUPPORT, _RECORDER),
        spacing_of=("drive_io", topics.JOINT_STATES)),
    "rig_topics": LoopConfig(
        "rig_topics", "the rig's layout before the chain: hosted + support_sensing + planner "
        "as processes of their own + trial_recorder",
        (Proc("drive_io", _DRIVE_IO, params=_HOSTED), Proc("support_sensing", _SUPPORT),
         Proc("planner", _PLANNER), Proc("recorder", _RECORDER)),
        _HOSTED_CHAIN, plant_args=("--support", "--wall-end"),
        requires=(_DRIVE_IO, _CURRENT_LOOP, _PLANNER, _SUPPORT, _RECORDER),
        spacing_of=("drive_io", topics.JOINT_STATES)),
    "standin": LoopConfig(
        "standin", "drive_io + a stand-in current_loop that answers at once (no law)",
        (Proc("drive_io", _DRIVE_IO), Proc("echo_cl", _ECHO, ("--role", "current_loop"))),
        _exo4_chain("drive_io", "echo_cl"), requires=(_DRIVE_IO,),
        spacing_of=("drive_io", topics.JOINT_STATES)),
    "full": LoopConfig(
        "full", "separate + support_sensing + planner (whole graph, free-running)",
        (Proc("drive_io", _DRIVE_IO), Proc("current_loop", _CURRENT_LOOP),
         Proc("support_sensing", _SUPPORT), Proc("planner", _PLANNER)),
        _exo4_chain("drive_io", "current_loop"), plant_args=("--support",),
        requires=(_DRIVE_IO, _CURRENT_LOOP, _PLANNER, _SUPPORT),
        spacing_of=("drive_io", topics.JOINT_STATES)),
    "real": LoopConfig(
        "real", "the real plant node free-running + drive_io, support_sensing, planner, "
        "current_loop (the whole graph on the wall clock)",
        # With physics behind it, one stop ends the block: the arm falls out of its range
        # and drive_io cannot be re-armed.  At this commit every run stops within 0.3 s:
        # a cold graph misses the 5-period watchdog in its first ticks, and the loop
        # itself drives the arm into the joint_torque (sample ~52 of the KUKA trial),
        # joint_velocity or support-force limits.  So this configuration measures the
        # loop's latency with the stops out of the way: drive_io with only the
        # non_finite_sensor check and watchdog_periods 100, support_sensing with force
        # limits of 1000 N and no sensor check (sensor_frozen with frozen_samples 0 = off;
        # sensor_stale trips when the overloaded graph lets hw/support_raw fall behind).
        # The cost of the checks left out is in compute_per_tick's `drivers` item; the
        # round trip is otherwise that of the real graph.
        (Proc("drive_io", _DRIVE_IO, params=(("checks", ["non_finite_sensor"]),
                                             ("watchdog_periods", 100))),
         Proc("current_loop", _CURRENT_LOOP),
         Proc("support_sensing", _SUPPORT, params=(
             ("upper_arm.force_limit", 1000.0), ("lower_arm.force_limit", 1000.0),
             ("checks", ["sensor_frozen"]), ("frozen_samples", 0))),
         Proc("planner", _PLANNER)),
        _exo4_chain("drive_io", "current_loop"), real_plant=True,
        requires=(_DRIVE_IO, _CURRENT_LOOP, _PLANNER, _SUPPORT, _PLANT),
        spacing_of=("drive_io", topics.JOINT_STATES)),
    "udp": LoopConfig("udp", "raw Python UDP ping-pong on localhost, no ROS", (), (),
                      udp=True),
}
DEFAULT_CONFIGS = ("floor", "separate", "hosted", "inline")
VARIANTS = ("fifo", "gc", "mlock", "pin")


def resolve_config(name: str) -> LoopConfig:
    base, *variants = name.split("+")
    if base not in CONFIGS or any(v not in VARIANTS for v in variants):
        raise SystemExit(f"loop_latency: unknown configuration {name!r}; choose from "
                         f"{sorted(CONFIGS)}, optionally with +{'/+'.join(VARIANTS)}")
    cfg = CONFIGS[base]
    return replace(cfg, name=name, fifo="fifo" in variants, variants=tuple(variants)) \
        if variants else cfg


def _rt_options(cfg: LoopConfig, role: str) -> list[str]:
    """node_runner options of one process ('plant' or a responder) for cfg's variants."""
    out: list[str] = []
    if cfg.fifo:
        out += ["--fifo", str(FIFO_PRIORITY)]
    if "gc" in cfg.variants:
        out += ["--gc", "freeze"]
    if "mlock" in cfg.variants:
        out += ["--mlock"]
    if "pin" in cfg.variants:
        out += ["--cpus", "0" if role == "plant" else "1"]
    return out


def unavailable(cfg: LoopConfig) -> str | None:
    """Why a configuration cannot run here, or None."""
    missing = [m for m in cfg.requires if importlib.util.find_spec(m) is None]
    if missing:
        return f"not available yet: {', '.join(missing)} missing"
    if cfg.fifo:
        ok, why = fifo_permitted(FIFO_PRIORITY)
        if not ok:
            return f"SCHED_FIFO {FIFO_PRIORITY} {why}"
    return None


# --- one block -----------------------------------------------------------------------
def _ros_args(params: tuple[tuple[str, Any], ...], ns: str) -> list[str]:
    out = ["--ros-args", "-r", f"__ns:={ns}"]
    for name, value in params:
        out += ["-p", f"{name}:={format_param(value)}"]
    return out


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _load_npz(path: Path) -> dict[str, Any] | None:
    if not path.exists():
        return None
    with np.load(path) as d:
        return {k: d[k] for k in d.files}


def _responder(p: Proc, *, out_dir: Path, rt: list[str], trace: bool, domain: int,
               user_params: dict[str, list[tuple[str, Any]]],
               traces: dict[str, Path], lifetime: float, ns: str) -> Process:
    traces[p.label] = out_dir / f"{p.label}.trace.npz"
    params = (*p.params, *user_params.get(p.label, ()))
    cmd = runner_command(p.target, [*p.args, *_ros_args(tuple(params), ns)], rt=rt,
                         trace=traces[p.label] if trace else None,
                         report=out_dir / f"{p.label}.report.json", lifetime=lifetime)
    return bench_process(p.label, cmd, log_path=out_dir / f"{p.label}.log",
                        domain_id=domain).start()


def _printed(proc: Process, text: str, timeout: float) -> bool:
    """Whether `proc` printed `text` within `timeout` s (False also when it exited)."""
    try:
        proc.wait_for_output(text, timeout)
    except WaitTimeoutError:
        return False
    return True


def run_block(cfg: LoopConfig, *, block_s: float, warmup_s: float, startup_timeout: float,
              out_dir: Path, tag: str, trace: bool,
              user_params: dict[str, list[tuple[str, Any]]],
              real_trial: str = "kuka") -> dict[str, Any]:
    """Run one block of `cfg`; its statistics and the raw arrays needed for pooling."""
    out_dir.mkdir(parents=True, exist_ok=False)
    rt = _rt_options(cfg, "responder")
    rt_plant = _rt_options(cfg, "plant")
    domain = allocate_domain_id()
    procs: list[Process] = []
    traces: dict[str, Path] = {}
    plant: Process | None = None
    ended: dict[str, str] = {}
    cpu0: dict[str, float | None] = {}
    cpu1: dict[str, float | None] = {}
    t_window = [0, 0]                    # CLOCK_MONOTONIC ns, the measured window
    start_marker, end_marker = "MEASURE_START", "MEASURE_END"
    # Backstop: no process of this block outlives it by much, whatever happens here.
    life = startup_timeout + warmup_s + block_s + 60.0
    ns = block_namespace(tag)
    try:
        if cfg.udp:
            port = _free_port()
            procs.append(bench_process("echo", runner_command(
                str(BENCH_DIR / "udp_pingpong.py"), ["--role", "echo", "--port", str(port),
                                                     "--idle", "5"], rt=rt,
                report=out_dir / "echo.report.json", lifetime=life),
                log_path=out_dir / "echo.log").start())
            _printed(procs[0], "ECHO_READY", 20.0)   # not up: the plant reports no echo
            plant = bench_process("plant", runner_command(
                str(BENCH_DIR / "udp_pingpong.py"), [
                    "--role", "probe", "--port", str(port), "--out",
                    str(out_dir / "plant.npz"), "--duration", str(block_s), "--warmup",
                    str(warmup_s)], rt=rt_plant, report=out_dir / "plant.report.json",
                lifetime=life),
                log_path=out_dir / "plant.log").start()
        elif cfg.real_plant:
            # The real plant node free-running; the round trip comes from its own trace.
            # A passive timing plant only re-arms drive_io after a watchdog trip.
            for p in cfg.responders:
                procs.append(_responder(p, out_dir=out_dir, rt=rt, trace=True, domain=domain,
                                        user_params=user_params, traces=traces,
                                        lifetime=life, ns=ns))
            total = warmup_s + block_s + 3.0
            procs.append(bench_process("rearm", runner_command(
                str(BENCH_DIR / "timing_plant.py"), [
                    "--out", str(out_dir / "rearm.npz"), "--passive",
                    str(startup_timeout + total + 10.0), "--rearm", "--expect-enable",
                    *_ros_args((), ns)], lifetime=life), log_path=out_dir / "rearm.log",
                domain_id=domain).start())
            plant_params = (("mode", "free_running"), ("trial", real_trial),
                            ("duration", float(total)), ("on_end", "exit"),
                            ("kuka_turns", float(np.ceil(total / (2 * np.pi)) + 1)),
                            ("autostart", True))
            plant = _responder(Proc("plant", _PLANT, params=plant_params), out_dir=out_dir,
                               rt=rt_plant, trace=True, domain=domain, user_params=user_params,
                               traces=traces, lifetime=life, ns=ns)
            start_marker, end_marker = "started: first sample published", ""
        else:
            for p in cfg.responders:
                procs.append(_responder(p, out_dir=out_dir, rt=rt, trace=trace, domain=domain,
                                        user_params=user_params, traces=traces,
                                        lifetime=life, ns=ns))
            traces["plant"] = out_dir / "plant.trace.npz"
            plant = bench_process("plant", runner_command(
                str(BENCH_DIR / "timing_plant.py"), [
                    "--out", str(out_dir / "plant.npz"), "--duration", str(block_s),
                    "--warmup", str(warmup_s), "--startup-timeout", str(startup_timeout),
                    *cfg.plant_args,
                    *(("--rearm", "--expect-enable") if cfg.spacing_of else ()),
                    *_ros_args((), ns)], rt=rt_plant, trace=traces["plant"] if trace else None,
                report=out_dir / "plant.report.json", lifetime=life),
                log_path=out_dir / "plant.log", domain_id=domain).start()
        everyone = [plant, *procs]
        if _printed(plant, start_marker, startup_timeout + warmup_s + 10.0):
            if cfg.real_plant:
                time.sleep(warmup_s)       # a fixed wait for the warm-up, not a condition
            t_window[0] = time.monotonic_ns()
            cpu0 = {p.label: p.cpu_seconds() for p in everyone}
            if cfg.real_plant:
                time.sleep(block_s)        # the window itself
                ok = plant.running
            else:
                ok = _printed(plant, end_marker, block_s + 10.0)
            if ok:
                t_window[1] = time.monotonic_ns()
                cpu1 = {p.label: p.cpu_seconds() for p in everyone}
        plant.wait(block_s + warmup_s + 20.0 if cfg.real_plant else 15.0)
    finally:
        if plant is not None and plant.running:
            plant.stop()
        for p in procs:
            p.stop()
        ended = {p.label: p.ended_by or "never started" for p in procs}
        release_domain_id(domain)
    block: dict[str, Any] = {"config": cfg.name, "tag": tag, "domain": domain,
                             "plant_status": None if plant is None else plant.returncode,
                             "ended_by": ended}
    if cfg.real_plant:
        tr = _load_npz(traces["plant"])
        run = None if tr is None or not t_window[1] else _run_from_plant_trace(
            tr, t_window[0], t_window[1], ns)
    else:
        run = _load_npz(out_dir / "plant.npz")
    if run is None or not bool(run.get("measured", False)):
        tail = "" if plant is None else plant.output()[-600:]
        block["error"] = f"the plant measured nothing; its log ends with: {tail}"
        return block
    wall = (t_window[1] - t_window[0]) / 1e9
    block["cpu_fraction"] = {k: (None if cpu0.get(k) is None or cpu1.get(k) is None or
                                 wall <= 0 else (cpu1[k] - cpu0[k]) / wall)  # type: ignore
                             for k in cpu0}
    block["stats"] = loop_stats(run)
    if cfg.real_plant:
        rearm = _load_npz(out_dir / "rearm.npz")
        run["rearms"] = 0 if rearm is None else rearm["rearms"]
    block["rearms"] = int(run["rearms"])
    block["trips"] = int(sum(1 for _t, on in run["enable_events"] if not on
                             and _t >= run["send_ns"][0]))
    period = int(run["period_ns"])
    rtt = (run["arrival_ns"] - run["send_ns"]) / 1e3
    good = (run["arrival_ns"] > 0) & run["nonzero"] & run["enabled_at_arrival"]
    block["_rtt_us"] = rtt[good]
    block["_late"] = int(block["stats"]["late"])
    if (trace or cfg.real_plant) and not cfg.udp:
        block.update(_trace_figures(cfg, run, traces, period, ns))
    return block


def _run_from_plant_trace(tr: dict[str, Any], t_lo: int, t_hi: int,
                          ns: str) -> dict[str, Any]:
    """The timing plant's record, rebuilt from the real plant node's trace over [t_lo, t_hi).

    Sample instants: entry of its hw/joint_raw publish call; answers: receipt of
    hw/drive_command with the same stamp; the enable state from hw/drive_enable receipts.
    """
    names = [str(n)[len(ns) + 1:] if str(n).startswith(ns + "/") else str(n)
             for n in tr["topics"]]

    def stream(topic: str, kind: int, window: bool = True) -> tuple[Any, Any]:
        if topic not in names:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        m = (tr["topic"] == names.index(topic)) & (tr["kind"] == kind)
        if window:
            m &= (tr["t_ns"] >= t_lo) & (tr["t_ns"] < t_hi)
        return events_by_stamp(tr["stamp_ns"][m], tr["t_ns"][m])

    stamps, send = stream(topics.JOINT_RAW, PUBLISH_CALL)
    order = np.argsort(send)
    stamps, send = stamps[order], send[order]
    if stamps.size < 2:
        return {"measured": False}
    a_stamps, a_t = stream(topics.DRIVE_COMMAND, RECEIVE, window=False)
    arrival = np.zeros(stamps.size, dtype=np.int64)
    _c, i_s, i_a = np.intersect1d(stamps, a_stamps, assume_unique=True, return_indices=True)
    arrival[i_s] = a_t[i_a]
    if "hw/drive_enable" in names:
        m = (tr["topic"] == names.index("hw/drive_enable")) & (tr["kind"] == RECEIVE)
        ev_t, ev_v = tr["t_ns"][m], tr["stamp_ns"][m].astype(bool)
    else:
        ev_t, ev_v = np.zeros(0, np.int64), np.zeros(0, bool)
    idx = np.searchsorted(ev_t, arrival, side="right") - 1
    enabled = np.where(idx >= 0, ev_v[np.clip(idx, 0, None)] if ev_v.size else True, True)
    period = int(np.median(np.diff(stamps)))
    answers = (arrival > 0).astype(np.int16)
    return {"measured": True, "k0": np.int64(0), "period_ns": np.int64(period),
            "epoch_ns": np.int64(stamps[0]), "stamps": stamps, "send_ns": send,
            "arrival_ns": arrival, "answers": answers, "nonzero": np.ones(stamps.size, bool),
            "enabled_at_arrival": enabled.astype(bool),
            "enable_events": np.stack([ev_t, ev_v.astype(np.int64)], axis=1),
            "rearms": np.int64(0)}


def _trace_figures(cfg: LoopConfig, run: dict[str, Any], traces: dict[str, Path],
                   period: int, ns: str) -> dict[str, Any]:
    t_lo, t_hi = int(run["send_ns"][0]), int(run["send_ns"][-1]) + period
    loaded = {label: _load_npz(path) for label, path in traces.items()}
    streams: dict[tuple[str, str, int], tuple[Any, Any]] = {}
    gc_info: dict[str, Any] = {}
    for label, tr in loaded.items():
        if tr is None:
            continue
        names = [str(n) for n in tr["topics"]]
        in_window = (tr["t_ns"] >= t_lo) & (tr["t_ns"] <= t_hi + 50 * period)
        for i, name in enumerate(names):
            for kind in (PUBLISH, RECEIVE):
                m = in_window & (tr["topic"] == i) & (tr["kind"] == kind)
                short = name[len(ns) + 1:] if name.startswith(ns + "/") else name
                streams[(label, short, kind)] = events_by_stamp(tr["stamp_ns"][m],
                                                                tr["t_ns"][m])
        g = (tr["gc_start_ns"] >= t_lo) & (tr["gc_start_ns"] <= t_hi)
        dur = tr["gc_duration_ns"][g] / 1e3
        gens = tr["gc_generation"][g]
        gc_info[label] = {"passes": int(g.sum()),
                          "max_us": float(dur.max()) if dur.size else 0.0,
                          "by_generation": {int(k): int((gens == k).sum())
                                            for k in np.unique(gens)},
                          "over_100us": int((dur > 100).sum())}
    stamps = run["stamps"] if "stamps" in run else \
        run["epoch_ns"] + (run["k0"] + np.arange(run["send_ns"].size)) * period
    # Hops only over samples the current loop answered (not drive_io's stop path).
    good = (run["arrival_ns"] > 0) & run["nonzero"] & run["enabled_at_arrival"]
    keep = stamps[good]
    chain: list[tuple[str, tuple[Any, Any]]] = [
        ("plant sample", (keep, run["send_ns"][good]))]
    missing = []
    for label, topic, kind in cfg.chain:
        key = (label, topic, kind)
        if key not in streams:
            missing.append(f"{label} {'pub' if kind == PUBLISH else 'recv'} {topic}")
            continue
        st, tt = streams[key]
        m = np.isin(st, keep)
        chain.append((f"{label} {'pub' if kind == PUBLISH else 'recv'} {topic}",
                      (st[m], tt[m])))
    out: dict[str, Any] = {"hops": hop_medians(chain), "gc": gc_info}
    if missing:
        out["hops_missing"] = missing
    if cfg.spacing_of is not None:
        key = (cfg.spacing_of[0], cfg.spacing_of[1], PUBLISH)
        if key in streams:
            out["joint_states_spacing"] = spacing_stats(streams[key][1], period)
    return out


# --- pooling and the report ----------------------------------------------------------
def pool(blocks: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [b for b in blocks if "stats" in b]
    if not ok:
        return {"blocks": len(blocks), "measured_blocks": 0,
                "errors": [b.get("error", "") for b in blocks]}
    rtt = np.concatenate([b["_rtt_us"] for b in ok])
    samples = sum(b["stats"]["samples"] for b in ok)
    late = sum(b["_late"] for b in ok)
    out: dict[str, Any] = {
        "blocks": len(blocks), "measured_blocks": len(ok), "samples": samples,
        "round_trip": distribution(rtt),
        "late": late, "late_fraction": late / samples if samples else None,
        "lost": sum(b["stats"]["lost"] for b in ok),
        "stop_path_answers": sum(b["stats"]["stop_path_answers"] for b in ok),
        "trips": sum(b.get("trips", 0) for b in ok),
        "block_medians_us": [b["stats"]["round_trip"]["p50_us"] for b in ok],
        "block_p99_us": [b["stats"]["round_trip"]["p99_us"] for b in ok],
        "plant_spacing_p99_us": [b["stats"]["plant_spacing"]["p99_us"] for b in ok],
    }
    cpu: dict[str, list[float]] = {}
    for b in ok:
        for k, v in b.get("cpu_fraction", {}).items():
            if v is not None:
                cpu.setdefault(k, []).append(v)
    out["cpu_fraction_median"] = {k: float(np.median(v)) for k, v in cpu.items()}
    spacings = [b["joint_states_spacing"] for b in ok if "joint_states_spacing" in b]
    if spacings:
        out["joint_states_spacing"] = {
            key: float(np.median([s[key] for s in spacings if s[key] is not None]))
            for key in ("p50_us", "std_us", "p99_us", "p99.9_us", "max_us", "gap_fraction")}
        out["joint_states_spacing"]["max_us"] = max(s["max_us"] for s in spacings)
    hops: dict[str, list[float]] = {}
    for b in ok:
        for h in b.get("hops", []):
            if h["p50_us"] is not None:
                hops.setdefault(h["hop"], []).append(h["p50_us"])
    if hops:
        out["hop_p50_us"] = {k: float(np.median(v)) for k, v in hops.items()}
    gcs: dict[str, dict[str, float]] = {}
    for b in ok:
        for label, g in b.get("gc", {}).items():
            acc = gcs.setdefault(label, {"passes": 0, "max_us": 0.0, "over_100us": 0})
            acc["passes"] += g["passes"]
            acc["max_us"] = max(acc["max_us"], g["max_us"])
            acc["over_100us"] += g["over_100us"]
    if gcs:
        out["gc"] = gcs
    return out


def floor_for(name: str, summary: dict[str, dict[str, Any]], floor: str) -> str:
    """The floor a configuration is compared with: the floor with the same variants
    (separate+fifo -> floor+fifo) when that was measured, else with fewer (the last
    dropped first), else `floor`."""
    _base, *variants = name.split("+")
    for i in range(len(variants), 0, -1):     # floor+fifo+gc, then floor+fifo, ...
        same = "+".join([floor.split("+")[0], *variants[:i]])
        rt = summary.get(same, {}).get("round_trip")
        if rt and rt.get("n"):
            return same
    return floor


def ratios(summary: dict[str, dict[str, Any]], rounds: list[dict[str, dict[str, Any]]],
           floor: str) -> dict[str, dict[str, Any]]:
    """Each configuration against its floor (`floor_for`): pooled ratios and the median
    of the per-round ratios (both measured in the same round)."""
    out: dict[str, dict[str, Any]] = {}
    for name, s in summary.items():
        ref = floor_for(name, summary, floor)
        fl = summary.get(ref, {}).get("round_trip")
        rt = s.get("round_trip")
        if name == ref or not rt or rt.get("n", 0) == 0 or not fl or fl.get("n", 0) == 0:
            continue
        per_round: dict[str, list[float]] = {"p50": [], "p99": []}
        for r in rounds:
            a, b = r.get(name), r.get(ref)
            if a and b and "stats" in a and "stats" in b:
                for p in ("p50", "p99"):
                    x, y = a["stats"]["round_trip"][f"{p}_us"], \
                        b["stats"]["round_trip"][f"{p}_us"]
                    if x is not None and y:
                        per_round[p].append(x / y)
        out[name] = {
            "floor": ref,
            "pooled_p50": rt["p50_us"] / fl["p50_us"],
            "pooled_p99": rt["p99_us"] / fl["p99_us"],
            "pooled_p99.9": rt["p99.9_us"] / fl["p99.9_us"],
            "per_round_p50": per_round["p50"], "per_round_p99": per_round["p99"],
            "median_round_p50": float(np.median(per_round["p50"])) if per_round["p50"]
            else None,
            "median_round_p99": float(np.median(per_round["p99"])) if per_round["p99"]
            else None,
        }
    return out


def _fmt(v: float | None, spec: str = ".0f") -> str:
    return "-" if v is None else format(v, spec)


def print_report(summary: dict[str, Any], rat: dict[str, Any], skipped: dict[str, str],
                 floor: str) -> None:
    print("\nloop_latency: round trip = sample taken -> matching hw/drive_command back "
          "at the timing plant (us)")
    head = (f"{'config':<22}{'n':>7}{'p50':>7}{'p99':>7}{'p99.9':>7}{'max':>8}"
            f"{'late %':>8}{'lost':>6}{'x p50':>7}{'x p99':>7}  CPU per process")
    print(head)
    print("-" * len(head))
    for name, s in summary.items():
        rt = s.get("round_trip")
        if not rt or not rt.get("n"):
            print(f"{name:<22} no data: {s.get('errors')}")
            continue
        r = rat.get(name, {})
        cpu = " ".join(f"{k} {100 * v:.0f}%" for k, v in s["cpu_fraction_median"].items())
        print(f"{name:<22}{rt['n']:>7}{_fmt(rt['p50_us']):>7}{_fmt(rt['p99_us']):>7}"
              f"{_fmt(rt['p99.9_us']):>7}{_fmt(rt['max_us']):>8}"
              f"{100 * s['late_fraction']:>8.3f}{s['lost']:>6}"
              f"{_fmt(r.get('median_round_p50'), '.2f'):>7}"
              f"{_fmt(r.get('median_round_p99'), '.2f'):>7}  {cpu}")
    print(f"(x p50, x p99: median over rounds of the ratio to the floor with the same "
          f"variants, else {floor}, in the same round)")
    for name, reason in skipped.items():
        print(f"{name:<22} skipped: {reason}")
    for name, s in summary.items():
        if "joint_states_spacing" in s:
            sp = s["joint_states_spacing"]
            print(f"{name}: drive_io joint_states spacing p50 {sp['p50_us']:.0f} us, std "
                  f"{sp['std_us']:.0f} us, p99 {sp['p99_us']:.0f} us, max {sp['max_us']:.0f}"
                  f" us, gaps > 1.5 T {100 * sp['gap_fraction']:.3f} %")
        if "hop_p50_us" in s:
            print(f"{name}: hop medians (us): " + "; ".join(
                f"{k.split(' -> ')[1]} +{v:.0f}" for k, v in s["hop_p50_us"].items()))
        if s.get("trips"):
            print(f"{name}: drive_io tripped {s['trips']} times (watchdog; re-armed by the "
                  f"timing plant), {s['stop_path_answers']} stop-path answers excluded")


def _parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="loop_latency", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--duration", type=float, default=60.0,
                   help="measured seconds per configuration (default 60)")
    p.add_argument("--block", type=float, default=20.0, help="seconds per block (20)")
    p.add_argument("--warmup", type=float, default=2.0, help="s after the first answer")
    p.add_argument("--startup-timeout", type=float, default=40.0, help="s")
    p.add_argument("--configs", default=",".join(DEFAULT_CONFIGS),
                   help=f"comma-separated, from {sorted(CONFIGS)}, each optionally with "
                        f"variants +{'/+'.join(VARIANTS)}")
    p.add_argument("--fifo", action="store_true", help="add the +fifo variant of each")
    p.add_argument("--floor", default="floor", help="the configuration ratios refer to")
    p.add_argument("--no-trace", action="store_true", help="no in-process tracing")
    p.add_argument("--param", action="append", default=[], metavar="LABEL:NAME=VALUE",
                   help="extra ROS parameter for a responder, e.g. drive_io:watchdog_periods=5 "
                        "(VALUE is JSON)")
    p.add_argument("--real-trial", default="kuka",
                   help="the plant node's trial in the 'real' configuration (kuka, none, ...)")
    p.add_argument("--quick", action="store_true", help="2 s blocks, 4 s per config")
    p.add_argument("--out", default=None, help="results folder (must not exist)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = _parse(argv)
    if args.quick:
        args.duration, args.block, args.warmup = 4.0, 2.0, 1.0
    names = [n for n in args.configs.split(",") if n]
    if args.fifo:
        names += [f"{n}+fifo" for n in names if "fifo" not in n.split("+")]
    configs = [resolve_config(n) for n in names]
    skipped = {c.name: why for c in configs if (why := unavailable(c)) is not None}
    runnable = [c for c in configs if c.name not in skipped]
    user_params: dict[str, list[tuple[str, Any]]] = {}
    for item in args.param:
        label, _, rest = item.partition(":")
        name, _, value = rest.partition("=")
        user_params.setdefault(label, []).append((name, json.loads(value)))
    if args.out:
        run_dir = Path(args.out)
        run_dir.mkdir(parents=True, exist_ok=False)
    else:
        run_dir = new_run_dir("loop_latency")
    n_rounds = max(1, int(np.ceil(args.duration / args.block)))
    block_s = args.duration / n_rounds
    print(f"loop_latency: {len(runnable)} configurations x {n_rounds} rounds of {block_s:g} s"
          f" -> {run_dir}", file=sys.stderr)
    for name, why in skipped.items():
        print(f"  {name}: skipped ({why})", file=sys.stderr)
    state_before = machine_state()
    blocks: dict[str, list[dict[str, Any]]] = {c.name: [] for c in runnable}
    rounds: list[dict[str, dict[str, Any]]] = []
    t0 = time.monotonic()
    for r in range(n_rounds):
        order = runnable[r % len(runnable):] + runnable[:r % len(runnable)] if runnable \
            else []
        this_round: dict[str, dict[str, Any]] = {}
        for cfg in order:
            tag = f"r{r}-{cfg.name.replace('+', '_')}"
            b = run_block(cfg, block_s=block_s, warmup_s=args.warmup,
                          startup_timeout=args.startup_timeout, out_dir=run_dir / tag,
                          tag=tag, trace=not args.no_trace, user_params=user_params,
                          real_trial=args.real_trial)
            blocks[cfg.name].append(b)
            this_round[cfg.name] = b
            st = b.get("stats")
            msg = b.get("error", "")[:200] if st is None else (
                f"p50 {_fmt(st['round_trip']['p50_us'])} us, p99 "
                f"{_fmt(st['round_trip']['p99_us'])} us, late {st['late']}/{st['samples']}")
            print(f"  [{time.monotonic() - t0:6.0f} s] round {r + 1}/{n_rounds} "
                  f"{cfg.name}: {msg}", file=sys.stderr, flush=True)
        rounds.append(this_round)
    summary = {name: pool(bl) for name, bl in blocks.items()}
    rat = ratios(summary, rounds, args.floor)
    for bl in blocks.values():
        for b in bl:
            b.pop("_rtt_us", None)
            b.pop("_late", None)
    result = {"benchmark": "loop_latency", "command": [PYTHON, *sys.argv],
              "settings": {"duration_s": args.duration, "block_s": block_s,
                           "rounds": n_rounds, "warmup_s": args.warmup,
                           "trace": not args.no_trace, "params": user_params},
              "machine_before": state_before, "machine_after": machine_state(),
              "configs": {c.name: c.description for c in configs}, "skipped": skipped,
              "summary": summary, "ratio_to_floor": rat, "floor": args.floor,
              "blocks": blocks}
    write_json(run_dir / "summary.json", result)
    print_report(summary, rat, skipped, args.floor)
    print(f"\nwritten: {run_dir / 'summary.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
