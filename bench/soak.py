"""Benchmark: the free-running soak of the rig's layout, with its limits measured beside it.

    .venv/bin/python bench/soak.py [--minutes 10] [--ref-seconds 60] [--graph rig]
                                   [--fifo] [--quick] [--observer-every N]

One run, in this order (each DDS graph on a fresh ROS domain, localhost only):

1. `bare`: a bare Python 1 kHz loop, no ROS, no work (absolute deadlines on
   CLOCK_MONOTONIC, time.sleep): how late it wakes; late = more than 1 ms after its
   deadline.  `--ref-seconds`/2 s.
2. `floor`: the raw rclpy ping-pong (bench/loop_latency.py `floor`), `--ref-seconds`/2 s.
3. `--graph` (default `rig`) for `--minutes`: the timing plant (bench/timing_plant.py,
   the simulated hardware: hw/joint_raw and hw/support_raw at 1 kHz on the steady
   clock) answered by the rig's layout: drive_io hosting the chain support_sensing ->
   planner -> current_loop, and trial_recorder recording every loop topic
   (`rig_topics`: the layout before the chain, support_sensing and the planner as
   processes of their own).  The timing plant re-arms drive_io after a trip and counts
   the trips; their names are read from drive_io's log.
4. `floor` and `bare` again (`--ref-seconds`/2 s each), so the limits bracket the soak.

Figures: round trip (sample taken -> its hw/drive_command back at the plant) p50 /
p99 / max and its ratio to the floor (pooled over both floor blocks); period jitter =
the spacing of drive_io's joint_states publish calls (traced in drive_io) and of the
plant's samples; late periods (latency_stats: answer lost or after the next sample is
due - the drives held the previous command for that period); the in-thread law's own
overruns and held periods and drive_io's trips (its last /diagnostics in the bag);
messages lost in the bag (for each stamped loop topic: stamps expected between the
first and last recorded one, minus those recorded).  Targets (not asserted): <= 1.3x
the floor at p50 and p99, <= 0.1 % late periods, no trip, no message lost.  JSON to
bench/results/soak-<time>/summary.json.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from latency_stats import distribution
from loop_latency import CONFIGS, resolve_config, run_block, unavailable
from results import machine_state, new_run_dir, write_json

from exo4_description import topics

__all__ = ["bare_loop", "bag_figures", "floor_pool", "main", "trips_by_name"]

TARGET_RATIO = 1.3
TARGET_LATE = 0.001
_STAMPED = (topics.JOINT_RAW, topics.SUPPORT_RAW, topics.DRIVE_COMMAND, topics.JOINT_STATES,
            topics.UPPER_ARM_FORCE, topics.LOWER_ARM_FORCE, topics.JOINT_REFERENCE,
            topics.CURRENT_COMMAND)


def bare_loop(seconds: float, *, period_ns: int = 1_000_000) -> dict[str, Any]:
    """A 1 kHz loop doing nothing: lateness of each wake-up after its deadline."""
    n = max(1, int(seconds * 1e9 / period_ns))
    late = np.zeros(n, dtype=np.int64)
    mono, sleep = time.monotonic_ns, time.sleep
    t0 = mono() + period_ns
    for k in range(n):
        deadline = t0 + k * period_ns
        now = mono()
        if deadline > now:
            sleep((deadline - now) / 1e9)
        late[k] = mono() - deadline
    us = late / 1e3
    return {"periods": n, "lateness": distribution(us),
            "late_over_1ms": int((late > period_ns).sum()),
            "late_fraction": float((late > period_ns).mean())}


def bag_figures(bag: Path, ns: str, period_ns: int) -> dict[str, Any]:
    """Per stamped topic: recorded, expected from the stamp range, lost; drive_io's last
    diagnostics (trips, the in-thread law's overruns)."""
    from rosbags.highlevel import AnyReader
    out: dict[str, Any] = {"path": str(bag), "topics": {}}
    if not bag.exists():
        out["error"] = "no bag written"
        return out
    wanted = {f"{ns}/{t}": t for t in _STAMPED}
    diag_topic = "/diagnostics"
    stamps: dict[str, list[int]] = {t: [] for t in _STAMPED}
    last_diag: dict[str, str] = {}
    last_cl: dict[str, str] = {}
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic in wanted or c.topic == diag_topic]
        for conn, _t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == diag_topic:
                for st in msg.status:
                    if st.hardware_id != ns:
                        continue
                    if st.name.startswith("drive_io:"):
                        last_diag = {kv.key: kv.value for kv in st.values}
                        last_diag["message"] = st.message
                    elif st.name.startswith("current_loop:"):
                        last_cl = {kv.key: kv.value for kv in st.values}
                continue
            s = msg.header.stamp
            stamps[wanted[conn.topic]].append(s.sec * 1_000_000_000 + s.nanosec)
    for topic, st in stamps.items():
        if not st:
            out["topics"][topic] = {"recorded": 0}
            continue
        a = np.unique(np.asarray(st, dtype=np.int64))
        expected = int(round((a[-1] - a[0]) / period_ns)) + 1
        out["topics"][topic] = {"recorded": len(st), "distinct_stamps": int(a.size),
                                "expected": expected, "lost": expected - int(a.size)}
    out["lost_total"] = sum(v.get("lost", 0) for v in out["topics"].values())
    out["drive_io_diagnostics"] = last_diag
    out["current_loop_diagnostics"] = last_cl
    return out


_STOPPED = re.compile(r"drives stopped: ([A-Za-z0-9_]+)")


def trips_by_name(log: Path) -> dict[str, int]:
    """{trip name: count} of drive_io's "drives stopped: <name>: ..." log lines."""
    if not log.exists():
        return {}
    return dict(Counter(_STOPPED.findall(log.read_text(errors="replace"))))


def floor_pool(blocks: list[dict[str, Any]]) -> dict[str, Any]:
    rtt = np.concatenate([b["_rtt_us"] for b in blocks if "_rtt_us" in b] or [np.zeros(0)])
    n = sum(b["stats"]["samples"] for b in blocks if "stats" in b)
    late = sum(b["stats"]["late"] for b in blocks if "stats" in b)
    return {"round_trip": distribution(rtt), "samples": n, "late": late,
            "late_fraction": late / n if n else None}


def _strip(b: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in b.items() if not k.startswith("_")}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="soak", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--minutes", type=float, default=10.0, help="soak length (10)")
    p.add_argument("--ref-seconds", type=float, default=60.0,
                   help="seconds of the floor and of the bare loop each, half before and "
                        "half after the soak (60)")
    p.add_argument("--fifo", action="store_true", help="SCHED_FIFO 80 in every process "
                   "of the floor and the graph (skipped with the reason if not permitted)")
    p.add_argument("--warmup", type=float, default=3.0, help="s after the first answer")
    p.add_argument("--startup-timeout", type=float, default=60.0, help="s")
    p.add_argument("--quick", action="store_true", help="20 s soak, 4 s references")
    p.add_argument("--graph", default="rig", choices=("rig", "rig_topics"),
                   help="the layout soaked (rig: the chained one)")
    p.add_argument("--observer-every", type=int, default=1, metavar="N",
                   help="drive_io's observer_every: the chained controllers publish every "
                   "N-th sample (1, what the rig's bags need; above 1 the bag's lost "
                   "counts include the samples thinned out)")
    p.add_argument("--out", default=None, help="results folder (must not exist)")
    args = p.parse_args(argv)
    if args.quick:
        args.minutes, args.ref_seconds, args.warmup = 20 / 60, 4.0, 1.0
    suffix = "+fifo" if args.fifo else ""
    floor_cfg = resolve_config("floor" + suffix)
    rig_cfg = resolve_config(args.graph + suffix)
    for cfg in (floor_cfg, rig_cfg):
        why = unavailable(cfg)
        if why is not None:
            print(f"soak: {cfg.name} cannot run: {why}", file=sys.stderr)
            return 2
    run_dir = Path(args.out) if args.out else new_run_dir("soak")
    if args.out:
        run_dir.mkdir(parents=True, exist_ok=False)
    half = args.ref_seconds / 2
    soak_s = args.minutes * 60.0
    print(f"soak: bare + floor {half:g} s, rig {soak_s:g} s, floor + bare {half:g} s -> "
          f"{run_dir}", file=sys.stderr, flush=True)
    state_before = machine_state()
    common = {"warmup_s": args.warmup, "startup_timeout": args.startup_timeout,
              "trace": True}
    bare = [bare_loop(half)]
    floors = [run_block(floor_cfg, block_s=half, out_dir=run_dir / "floor-1", tag="floor1",
                        user_params={}, **common)]
    print(f"  floor 1: {floors[0].get('stats', {}).get('round_trip')}", file=sys.stderr)
    bag = run_dir / "rig" / "bag"
    rig = run_block(rig_cfg, block_s=soak_s, out_dir=run_dir / "rig", tag="rig",
                    user_params={"recorder": [("output", str(bag))],
                                 "drive_io": [("observer_every", args.observer_every)]},
                    **common)
    print(f"  rig: {rig.get('stats', {}).get('round_trip')}", file=sys.stderr)
    floors.append(run_block(floor_cfg, block_s=half, out_dir=run_dir / "floor-2",
                            tag="floor2", user_params={}, **common))
    bare.append(bare_loop(half))
    state_after = machine_state()
    floor = floor_pool(floors)
    result: dict[str, Any] = {
        "benchmark": "soak", "command": [sys.executable, *sys.argv],
        "settings": {"minutes": args.minutes, "ref_seconds": args.ref_seconds,
                     "fifo": args.fifo, "graph": CONFIGS["rig"].description,
                     "observer_every": args.observer_every},
        "machine_before": state_before, "machine_after": state_after,
        "bare": bare, "floor": floor, "floor_blocks": [_strip(b) for b in floors],
        "rig_block": _strip(rig)}
    if "stats" not in rig:
        result["error"] = rig.get("error", "the soak measured nothing")
        write_json(run_dir / "summary.json", result)
        print(f"soak: {result['error']}", file=sys.stderr)
        return 1
    st = rig["stats"]
    period_ns = 1_000_000
    bagf = bag_figures(bag, rig["ns"] if "ns" in rig else _block_ns(rig), period_ns)
    rt, frt = st["round_trip"], floor["round_trip"]
    figures = {
        "round_trip_us": {k: rt[k] for k in ("p50_us", "p99_us", "p99.9_us", "max_us")},
        "floor_round_trip_us": {k: frt[k] for k in ("p50_us", "p99_us", "p99.9_us",
                                                    "max_us")},
        "ratio_p50": rt["p50_us"] / frt["p50_us"], "ratio_p99": rt["p99_us"] / frt["p99_us"],
        "late_periods": st["late"], "periods": st["samples"],
        "late_fraction": st["late_fraction"], "lost_answers": st["lost"],
        "trips": rig.get("trips", 0), "rearms": rig.get("rearms", 0),
        "trips_by_name": trips_by_name(run_dir / "rig" / "drive_io.log"),
        "drive_io_spacing_us": rig.get("joint_states_spacing"),
        "plant_spacing_us": st["plant_spacing"],
        "plant_samples_per_wall_period": _plant_rate(run_dir / "rig" / "plant.npz"),
        "bare_late_fraction": float(np.mean([b["late_fraction"] for b in bare])),
        "bare_lateness_p99_us": max(b["lateness"]["p99_us"] for b in bare),
        "floor_late_fraction": floor["late_fraction"],
        "bag": bagf, "cpu_fraction": rig.get("cpu_fraction"), "gc": rig.get("gc")}
    diag = bagf.get("drive_io_diagnostics", {})
    figures["law_overruns"] = diag.get("controller_overruns")
    figures["law_held_periods"] = diag.get("controller_held_periods")
    figures["law_max_ms"] = diag.get("controller_max_ms")
    figures["drive_io_trip_count"] = diag.get("trip_count")
    figures["reference_age_ticks_0_1_2_3plus"] = bagf.get(
        "current_loop_diagnostics", {}).get("reference_age_ticks_0_1_2_3plus")
    misses = []
    if figures["ratio_p50"] > TARGET_RATIO:
        misses.append(f"p50 {figures['ratio_p50']:.2f}x the floor (> {TARGET_RATIO})")
    if figures["ratio_p99"] > TARGET_RATIO:
        misses.append(f"p99 {figures['ratio_p99']:.2f}x the floor (> {TARGET_RATIO})")
    if st["late_fraction"] > TARGET_LATE:
        misses.append(f"late periods {100 * st['late_fraction']:.3f} % (> 0.1 %)")
    if figures["trips"]:
        misses.append(f"{figures['trips']} trips")
    if bagf.get("lost_total"):
        misses.append(f"{bagf['lost_total']} messages lost in the bag")
    figures["misses"] = misses
    result["figures"] = figures
    write_json(run_dir / "summary.json", result)
    _print(figures, bare, floor, state_before, state_after, soak_s)
    print(f"written: {run_dir / 'summary.json'}")
    return 0


def _plant_rate(npz: Path) -> float | None:
    """Samples the timing plant sent per 1 ms of wall clock in the window (1 = none
    skipped; a loaded machine delays its timer)."""
    if not npz.exists():
        return None
    with np.load(npz) as d:
        wall = int(d["window_wall_ns"]) if "window_wall_ns" in d.files else 0
        return float(d["send_ns"].size / (wall / 1e6)) if wall > 0 else None


def _block_ns(block: dict[str, Any]) -> str:
    from loop_latency import block_namespace
    return block_namespace(str(block["tag"]))


def _print(f: dict[str, Any], bare: list[dict[str, Any]], floor: dict[str, Any],
           before: dict[str, Any], after: dict[str, Any], soak_s: float) -> None:
    rt, fl = f["round_trip_us"], f["floor_round_trip_us"]
    print(f"\nsoak: {soak_s / 60:g} min of the rig graph at 1 kHz (load before "
          f"{before.get('loadavg')}, after {after.get('loadavg')})")
    print(f"round trip us      p50 {rt['p50_us']:.0f}  p99 {rt['p99_us']:.0f}  "
          f"p99.9 {rt['p99.9_us']:.0f}  max {rt['max_us']:.0f}")
    print(f"floor us           p50 {fl['p50_us']:.0f}  p99 {fl['p99_us']:.0f}  "
          f"p99.9 {fl['p99.9_us']:.0f}  max {fl['max_us']:.0f}  late "
          f"{100 * (floor['late_fraction'] or 0):.3f} %")
    print(f"ratio to floor     p50 {f['ratio_p50']:.2f}x  p99 {f['ratio_p99']:.2f}x")
    for b in bare:
        print(f"bare 1 kHz loop    lateness p50 {b['lateness']['p50_us']:.0f} us, p99 "
              f"{b['lateness']['p99_us']:.0f} us, max {b['lateness']['max_us']:.0f} us, "
              f"late > 1 ms {100 * b['late_fraction']:.3f} % of {b['periods']}")
    sp = f.get("drive_io_spacing_us") or {}
    if sp:
        print(f"drive_io period    p50 {sp['p50_us']:.0f} us, p99 {sp['p99_us']:.0f} us, max "
              f"{sp['max_us']:.0f} us, gaps > 1.5 T {100 * sp['gap_fraction']:.3f} %")
    ps = f["plant_spacing_us"]
    print(f"plant period       p50 {ps['p50_us']:.0f} us, p99 {ps['p99_us']:.0f} us, max "
          f"{ps['max_us']:.0f} us; samples per wall-clock period "
          f"{f['plant_samples_per_wall_period']}")
    print(f"late periods       {f['late_periods']} of {f['periods']} "
          f"({100 * f['late_fraction']:.3f} %), answers lost {f['lost_answers']}")
    print(f"in-thread law      overruns {f['law_overruns']}, held periods "
          f"{f['law_held_periods']}, longest call {f['law_max_ms']} ms")
    print(f"trips              {f['trips']} (re-armed {f['rearms']}); drive_io trip_count "
          f"{f['drive_io_trip_count']}; by name {f['trips_by_name']}")
    print(f"reference age      ticks whose planner reference was 0/1/2/>=3 periods old: "
          f"{f['reference_age_ticks_0_1_2_3plus']}")
    bag = f["bag"]
    if "error" in bag:
        print(f"bag                {bag['error']}")
    else:
        print("bag lost           " + ", ".join(
            f"{t} {v.get('lost', '-')}/{v.get('expected', v['recorded'])}"
            for t, v in bag["topics"].items()))
    print("targets            " + ("all met" if not f["misses"] else
                                   "MISSED: " + "; ".join(f["misses"])))
    print(json.dumps({"cpu": f.get("cpu_fraction")}))


if __name__ == "__main__":
    sys.exit(main())
