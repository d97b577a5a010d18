"""Benchmark: the rig's chained layout soaked over CAN, with its limits measured beside it.

    .venv/bin/python bench/soak_can.py [--minutes 10] [--ref-seconds 60] [--quick]

One run, each DDS graph on a fresh ROS domain (localhost only):

1. `bare` and `floor` (bench/soak.py), `--ref-seconds`/2 s each;
2. `can` for `--minutes`: can_devices (the simulated CiA 402 drives and CiA 401 module
   around the plant of the KUKA trial, in a process of their own) and drive_io (backend
   canopen, free-running: its own thread sends SYNC every t_s; hosting the chain
   support_sensing -> planner -> current_loop) on two exo4_udp buses, and
   trial_recorder recording every loop topic.  The drives start disabled; this script
   enables them once drive_io has booted the devices, and again after each stop;
3. `floor` and `bare` again.

Figures: SYNC -> answer, from SYNC n leaving drive_io to drive_io sending its RPDOs for
sample n (the backend's histogram, 10 us bins: the TPDOs' trip to drive_io, the chain
and the write), beside the floor's round trip; unanswered cycles (SYNC n+1 sent before
the answer to n: the drives kept their previous target for a period); windows with a
TPDO missing; late SYNCs; the chain's overruns; trips by name (drive_io's log); messages
lost in the bag; CPU per process.  JSON to bench/results/soak_can-<time>/summary.json.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from exo4_description.ros.domains import allocate_domain_id, release_domain_id
from exo4_description.ros.qos import LATCHED_QOS
from exo4_description.ros.testing import InProcessRos
from exo4_sim.bringup import package_share
from exo4_sim.can_rig.compose import write_udp_config
from loop_latency import resolve_config, run_block
from processes import PYTHON, bench_process, runner_command
from results import machine_state, new_run_dir, write_json
from soak import bag_figures, bare_loop, floor_pool, trips_by_name
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from exo4_description import graph, topics

__all__ = ["main"]

NS = "/exo4"
T_S_NS = 1_000_000
_CAN_KEYS = ("can_cycles", "can_late_syncs", "can_missing_windows", "can_unanswered_cycles",
             "can_answered", "can_answer_p50_us", "can_answer_p99_us", "can_answer_max_us",
             "controller_overruns", "controller_held_periods", "controller_max_ms",
             "trip_count")


def _files() -> list[str]:
    return [str(package_share(f.package).joinpath(*f.path))
            for f in (graph.DRIVERS_YAML, graph.CONTROL_YAML)]


def run_can(seconds: float, out: Path, *, boot_timeout: float) -> dict[str, Any]:
    """The CAN graph for `seconds` after the first enable; its figures."""
    out.mkdir(parents=True)
    cfg = write_udp_config(out / "canopen_udp.yaml", timing={
        "sdo_timeout": 5.0, "boot_timeout": 30.0})     # SDO between loaded processes
    bag = out / "bag"
    domain = allocate_domain_id()
    life = boot_timeout + seconds + 60.0
    devices = bench_process("can_devices", [
        str(Path(PYTHON).parent / "can_devices"), "--canopen-config", str(cfg),
        "--trial", "kuka"], log_path=out / "can_devices.log")
    ros_args = ["--ros-args", "-r", f"__ns:={NS}", *[a for f in _files()
                                                     for a in ("--params-file", f)],
                "-p", "backend:=canopen", "-p", f"canopen_config:={cfg}",
                "-p", f"controllers:=[{','.join(graph.CHAIN)}]", "-p", "auto_enable:=false",
                "-p", "sample_timeout:=0.01", "-p", "command_timeout:=0.05"]
    drive = bench_process("drive_io", runner_command(
        "exo4_drivers.drive_io_node", ros_args, lifetime=life),
        log_path=out / "drive_io.log", domain_id=domain)
    recorder = bench_process("recorder", runner_command(
        "exo4_drivers.recorder_node", ["--ros-args", "-r", f"__ns:={NS}",
                                       "-p", f"output:={bag}"], lifetime=life),
        log_path=out / "recorder.log", domain_id=domain)
    procs = [recorder, devices, drive]
    result: dict[str, Any] = {"bag": str(bag)}
    try:
        for p in procs:
            p.start()
        with InProcessRos(domain_id=domain) as ros:
            probe = ros.node("soak_can")
            state: dict[str, Any] = {"on": None, "rearms": 0, "refused": 0}
            probe.create_subscription(Bool, topics.DRIVE_ENABLE,
                                      lambda m: state.update(on=bool(m.data)), LATCHED_QOS)
            enable = probe.create_client(Trigger, "drive_io/enable")
            ros.wait_for(lambda: "drive_io up" in drive.output() or not drive.running,
                         boot_timeout, "drive_io to boot the CAN devices")
            if not drive.running:
                raise RuntimeError(f"drive_io exited:\n{drive.output()[-2000:]}")
            ros.wait_for(enable.service_is_ready, 30.0, "drive_io/enable")
            t0 = None
            cpu0: dict[str, float | None] = {}
            end = time.monotonic() + boot_timeout
            pending = None
            while True:
                ros.spin_some(1, timeout_sec=0.01)
                now = time.monotonic()
                if pending is not None and pending.done():
                    ok = pending.result().success
                    state["refused" if not ok else "rearms"] += 1
                    pending = None
                if pending is None and state["on"] is not True:
                    pending = enable.call_async(Trigger.Request())
                if t0 is None and state["on"] is True:
                    t0, end = now, now + seconds
                    cpu0 = {p.label: p.cpu_seconds() for p in procs}
                    print(f"  can: drives enabled, soaking {seconds:g} s", file=sys.stderr,
                          flush=True)
                if now > end or not all(p.running for p in procs):
                    break
            if t0 is None:
                raise RuntimeError("the drives were never enabled")
            wall = time.monotonic() - t0
            cpu1 = {p.label: p.cpu_seconds() for p in procs}
        result.update(soaked_s=wall, rearms=state["rearms"] - 1, refused=state["refused"],
                      exited=[p.label for p in procs if not p.running],
                      cpu_fraction={k: None if cpu0.get(k) is None or cpu1[k] is None
                                    else (cpu1[k] - cpu0[k]) / wall for k in cpu1})
    finally:
        for p in procs:
            p.stop()
        release_domain_id(domain)
    result["trips_by_name"] = trips_by_name(out / "drive_io.log")
    result["bag_figures"] = bag_figures(bag, NS, T_S_NS)
    diag = result["bag_figures"].get("drive_io_diagnostics", {})
    result["drive_io"] = {k: diag.get(k) for k in _CAN_KEYS}
    return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="soak_can", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--minutes", type=float, default=10.0, help="soak length (10)")
    p.add_argument("--ref-seconds", type=float, default=60.0,
                   help="seconds of the floor and of the bare loop each, half before and "
                        "half after the soak (60)")
    p.add_argument("--boot-timeout", type=float, default=90.0, help="s")
    p.add_argument("--quick", action="store_true", help="20 s soak, 4 s references")
    p.add_argument("--out", default=None, help="results folder (must not exist)")
    args = p.parse_args(argv)
    if args.quick:
        args.minutes, args.ref_seconds = 20 / 60, 4.0
    run_dir = Path(args.out) if args.out else new_run_dir("soak_can")
    if args.out:
        run_dir.mkdir(parents=True, exist_ok=False)
    half = args.ref_seconds / 2
    floor_cfg = resolve_config("floor")
    common = {"warmup_s": 1.0, "startup_timeout": 60.0, "trace": True, "user_params": {}}
    before = machine_state()
    bare = [bare_loop(half)]
    floors = [run_block(floor_cfg, block_s=half, out_dir=run_dir / "floor-1", tag="floor1",
                        **common)]
    can = run_can(args.minutes * 60.0, run_dir / "can", boot_timeout=args.boot_timeout)
    floors.append(run_block(floor_cfg, block_s=half, out_dir=run_dir / "floor-2",
                            tag="floor2", **common))
    bare.append(bare_loop(half))
    floor = floor_pool(floors)
    d = {k: float(v) if v not in (None, "") else None for k, v in can["drive_io"].items()}
    cycles = int(d["can_cycles"] or 0)
    unanswered = int(d["can_unanswered_cycles"] or 0)
    figures = {
        "answer_us": {k: d[f"can_answer_{k}_us"] for k in ("p50", "p99", "max")},
        "floor_round_trip_us": {k: floor["round_trip"][f"{k}_us"]
                                for k in ("p50", "p99", "max")},
        "cycles": cycles, "unanswered_cycles": unanswered,
        "unanswered_fraction": unanswered / cycles if cycles else None,
        "floor_late_fraction": floor["late_fraction"],
        "bare_late_fraction": sum(b["late_fraction"] for b in bare) / len(bare),
        "missing_windows": d["can_missing_windows"], "late_syncs": d["can_late_syncs"],
        "chain_overruns": d["controller_overruns"], "chain_max_ms": d["controller_max_ms"],
        "trips_by_name": can["trips_by_name"], "rearms": can["rearms"],
        "lost_in_bag": can["bag_figures"].get("lost_total"),
        "cpu_fraction": can["cpu_fraction"]}
    result = {"benchmark": "soak_can", "command": [sys.executable, *sys.argv],
              "settings": vars(args), "machine_before": before,
              "machine_after": machine_state(), "bare": bare, "floor": floor,
              "can": can, "figures": figures}
    write_json(run_dir / "summary.json", result)
    for k, v in figures.items():
        print(f"{k:22s} {v}")
    print(f"written: {run_dir / 'summary.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
