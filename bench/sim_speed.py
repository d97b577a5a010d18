"""Benchmark 3: simulation speed - in-process closed loop, figure set, lockstep node graph.

    .venv/bin/python bench/sim_speed.py [--sim-seconds 10] [--reps 3] [--profile]
        [--figures] [--figures-quick] [--no-bringup] [--bringup-seconds 3]

1. In-process closed loop (exo4_sim.experiments: ClosedLoop of plant with its
   sub-steps, drivers' cores, current loop, planner - the runner's `build_loop` of a
   KUKA RunSpec): real-time factor = simulated s / wall s of `ClosedLoop.run`, median of
   `--reps` runs (model and loop construction timed apart), once with the plant's
   numpy/pinocchio reference path (today's plant) and once with its compiled kernel
   (exo4_sim.plant_kernel), alternating rep by rep in the same run so that both see the
   same machine; the report puts them side by side with their ratio.  `--profile` adds
   one more run of each with each core's step wrapped in a perf_counter_ns accumulator:
   us per tick per core, and the rest (the loop's own bookkeeping and recording).
2. The full figure set (`--figures`, minutes): the wall time of `exo4-experiment all`
   with `--jobs 1` and with `--jobs 2`, each into its own new folder under this run's
   results folder.  `--figures-quick` adds `--quick` (to check the plumbing).
3. The lockstep node graph (default on; `--no-bringup` skips it): `exo4-bringup run`
   with a `--bringup-seconds` KUKA trial; its real-time factor (plant time / wall time
   while running, as the plant's diagnostics and result.json report it) and start-up
   time.

Targets: in-process closed loop >= 10x real time (issue 25); the figure set under 5 minutes.
Results: bench/results/sim_speed-<time>/summary.json (+ the runs' own folders).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from results import machine_state, new_run_dir, write_json

__all__ = ["closed_loop_speed", "figure_set_time", "bringup_speed", "main"]

TARGET_RTF = 10.0
TARGET_FIGURES_S = 300.0
_BIN = Path(sys.executable).parent


def _wrap(obj: Any, name: str, acc: dict[str, int]) -> None:
    """Replace obj.name (a bound method) by a timed wrapper adding ns to acc[label]."""
    fn = getattr(obj, name)
    label = f"{type(obj).__name__}.{name}"
    acc[label] = 0
    pc = time.perf_counter_ns

    def timed(*args: Any, **kwargs: Any) -> Any:
        t0 = pc()
        try:
            return fn(*args, **kwargs)
        finally:
            acc[label] += pc() - t0

    setattr(obj, name, timed)


PLANT_PATHS = {"reference": False, "compiled": True}   # name -> _build(fast=)


def _build(spec: Any, fast: bool) -> tuple[Any, Any, float]:
    """build_loop(spec); with fast=False, today's code before the compiled plant and
    force sensors: the plant's and the force sensors' numpy reference paths."""
    from exo4_sim.experiments.driver_chain import DriverChain
    from exo4_sim.experiments.runs import build_loop
    loop, trial, duration = build_loop(spec, compiled_plant=fast)
    if not fast:
        loop.drivers = DriverChain(loop.drivers.rig, loop.drivers.settings, compiled=False)
    return loop, trial, duration


def closed_loop_speed(sim_seconds: float, reps: int, *, profile: bool) -> dict[str, Any]:
    """The in-process closed loop (KUKA trial) with each plant path, side by side."""
    from exo4_sim.experiments.runs import RunSpec, build_loop
    spec = RunSpec(kind="kuka", duration=sim_seconds)
    # Compile (or load) the kernels before any timing.
    warm, _t, _d = build_loop(RunSpec(kind="kuka", duration=0.05))
    warm.run(0.05)
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in PLANT_PATHS}
    for _ in range(reps):
        for name, compiled in PLANT_PATHS.items():
            t0 = time.perf_counter()
            loop, _trial, duration = _build(spec, compiled)
            t1 = time.perf_counter()
            rec = loop.run(duration)
            t2 = time.perf_counter()
            runs[name].append({"build_s": t1 - t0, "run_s": t2 - t1, "sim_s": duration,
                               "rtf": duration / (t2 - t1), "trips": list(rec.trips),
                               "plant_compiled": bool(loop.plant.compiled),
                               "drive_enabled_fraction": float(rec.drive_enabled.mean())})
            print(f"  closed loop, {name} plant: {duration:g} s simulated in {t2 - t1:.2f} s "
                  f"(x{duration / (t2 - t1):.2f} real time; build {t1 - t0:.2f} s; drives on "
                  f"{100 * runs[name][-1]['drive_enabled_fraction']:.0f} % of the ticks; "
                  f"trips {list(rec.trips)[:1]})", file=sys.stderr, flush=True)
    out: dict[str, Any] = {"spec": spec.as_dict(), "target_rtf": TARGET_RTF, "paths": {}}
    for name, rs in runs.items():
        out["paths"][name] = {
            "runs": rs, "rtf_median": statistics.median(r["rtf"] for r in rs),
            "rtf_best": max(r["rtf"] for r in rs),
            "us_per_tick_median": statistics.median(1e6 * r["run_s"] / (r["sim_s"] * 1000)
                                                    for r in rs)}
    ref, fast = out["paths"]["reference"], out["paths"]["compiled"]
    out["rtf_median"] = fast["rtf_median"]
    out["us_per_tick_median"] = fast["us_per_tick_median"]
    out["run_speedup"] = fast["rtf_median"] / ref["rtf_median"]
    # The best rep of each: the least disturbed by the other load on a shared machine.
    out["run_speedup_best"] = fast["rtf_best"] / ref["rtf_best"]
    out["met"] = bool(out["rtf_median"] >= TARGET_RTF)
    out["plant_substeps"] = int(warm.plant.substeps)
    if profile:
        out["profile_us_per_tick"] = {}
        out["profile_total_us_per_tick"] = {}
        # Two profiled runs of each path, alternating; the less disturbed one is kept.
        for _ in range(2):
            for name, compiled in PLANT_PATHS.items():
                per_tick, total = _profiled(spec, compiled)
                if total < out["profile_total_us_per_tick"].get(name, float("inf")):
                    out["profile_us_per_tick"][name] = per_tick
                    out["profile_total_us_per_tick"][name] = total
        p_ref = out["profile_us_per_tick"]["reference"]["Plant.step"]
        p_fast = out["profile_us_per_tick"]["compiled"]["Plant.step"]
        out["plant_tick_speedup"] = p_ref / p_fast
    return out


def _profiled(spec: Any, compiled: bool) -> tuple[dict[str, float], float]:
    """(us per tick per core, total us per tick) of one run with timed wrappers."""
    loop, _trial, duration = _build(spec, compiled)
    acc: dict[str, int] = {}
    _wrap(loop.plant, "step", acc)
    _wrap(loop.planner, "step", acc)
    _wrap(loop.current_loop, "step", acc)
    _wrap(loop.drivers, "sense", acc)
    _wrap(loop.drivers, "command", acc)
    t0 = time.perf_counter_ns()
    loop.run(duration)
    total = time.perf_counter_ns() - t0
    ticks = round(duration / loop.plant.t_s)
    per_tick = {k: v / ticks / 1e3 for k, v in acc.items()}
    per_tick["rest (loop, recording, wrappers)"] = (total - sum(acc.values())) / ticks / 1e3
    return per_tick, total / ticks / 1e3


def _timed_command(cmd: list[str], log: Path, timeout: float) -> dict[str, Any]:
    """Run cmd in its own process group with its output in `log`; on timeout stop the
    group as Ctrl-C would (SIGINT: exo4-bringup then stops its graph cleanly), then
    SIGTERM, then SIGKILL, so no node process outlives the benchmark."""
    t0 = time.monotonic()
    timed_out = False
    with open(log, "wb") as f:
        proc = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True)
        try:
            status: int | None = proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            timed_out = True
            status = None
            for sig, grace in ((signal.SIGINT, 30.0), (signal.SIGTERM, 10.0),
                               (signal.SIGKILL, 5.0)):
                try:
                    os.killpg(proc.pid, sig)      # the group this Popen created
                except ProcessLookupError:
                    break
                try:
                    proc.wait(timeout=grace)
                    break
                except subprocess.TimeoutExpired:
                    continue
    wall = time.monotonic() - t0
    tail = log.read_text(errors="replace")[-1500:]
    return {"command": cmd, "wall_s": wall, "status": status, "log": str(log),
            "log_tail": tail, "timed_out": timed_out}


def _console(name: str) -> str | None:
    path = _BIN / name
    return str(path) if path.exists() else shutil.which(name)


def figure_set_time(run_dir: Path, *, quick: bool, timeout: float) -> dict[str, Any]:
    """Wall time of `exo4-experiment all` with --jobs 1 and --jobs 2."""
    exe = _console("exo4-experiment")
    if exe is None or importlib.util.find_spec("exo4_sim.experiments.cli") is None:
        return {"skipped": "exo4-experiment (exo4_sim.experiments.cli) is not available yet"}
    out: dict[str, Any] = {"quick": quick, "target_s": TARGET_FIGURES_S}
    for jobs in (1, 2):
        folder = run_dir / f"figures-jobs{jobs}"
        cmd = [exe, "all", "--jobs", str(jobs), "--out", str(folder), *(["--quick"] if quick
                                                                       else [])]
        print(f"  figures: {' '.join(cmd[1:])} ...", file=sys.stderr, flush=True)
        r = _timed_command(cmd, run_dir / f"figures-jobs{jobs}.log", timeout)
        print(f"  figures --jobs {jobs}: {r['wall_s']:.1f} s, status {r['status']}",
              file=sys.stderr, flush=True)
        out[f"jobs{jobs}"] = r
    ok = [out[f"jobs{j}"] for j in (1, 2) if out[f"jobs{j}"]["status"] == 0]
    if ok:
        best = min(r["wall_s"] for r in ok)
        out["best_wall_s"] = best
        out["met"] = bool(best < TARGET_FIGURES_S) and not quick
    return out


def bringup_speed(run_dir: Path, seconds: float, *, timeout: float) -> dict[str, Any]:
    """Real-time factor of the lockstep node graph (exo4-bringup run, KUKA trial)."""
    exe = _console("exo4-bringup")
    if exe is None or importlib.util.find_spec("exo4_sim.bringup") is None:
        return {"skipped": "exo4-bringup (exo4_sim.bringup) is not available yet"}
    folder = run_dir / "bringup"
    cmd = [exe, "run", "--trial", "kuka", "--duration", str(seconds), "--out", str(folder)]
    print(f"  bringup: {' '.join(cmd[1:])} ...", file=sys.stderr, flush=True)
    r = _timed_command(cmd, run_dir / "bringup.log", timeout)
    found = sorted(folder.rglob("result.json")) if folder.exists() else []
    result_file = found[0] if found else folder / "result.json"
    if result_file.exists():
        res = json.loads(result_file.read_text())
        r["result"] = res
        r["real_time_factor"] = res.get("real_time_factor")
        r["startup_s"] = res.get("startup_time")
        print(f"  bringup: real-time factor {r['real_time_factor']}, start-up "
              f"{r['startup_s']} s, total {r['wall_s']:.1f} s", file=sys.stderr, flush=True)
    else:
        r["error"] = f"no {result_file}: see the log"
    # What slowed it: the plant's lockstep timeouts (its own count in result.json; its
    # log rate-limits the warnings, and its last line says "0 lockstep timeouts") and
    # drive stops from drive_io's log.
    logs = {p.stem: p.read_text(errors="replace") for p in folder.rglob("*.log")} \
        if folder.exists() else {}
    r["lockstep_timeouts"] = r.get("result", {}).get("timeouts")
    r["drive_stops"] = [line.strip()[:300] for line in logs.get("drive_io", "").splitlines()
                        if "drives stopped" in line]
    if r["lockstep_timeouts"] or r["drive_stops"]:
        print(f"  bringup: {r['lockstep_timeouts']} lockstep timeouts; drive stops: "
              f"{r['drive_stops'][:2]}", file=sys.stderr, flush=True)
    return r


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="sim_speed", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sim-seconds", type=float, default=10.0, help="closed-loop run length")
    p.add_argument("--reps", type=int, default=3, help="closed-loop repetitions")
    p.add_argument("--profile", action="store_true", help="per-core time per tick")
    p.add_argument("--figures", action="store_true", help="time exo4-experiment all (minutes)")
    p.add_argument("--figures-quick", action="store_true", help="... with --quick")
    p.add_argument("--figures-timeout", type=float, default=3600.0, help="s per figure run")
    p.add_argument("--no-bringup", action="store_true", help="skip the node graph")
    p.add_argument("--bringup-seconds", type=float, default=3.0, help="lockstep trial, s")
    p.add_argument("--bringup-timeout", type=float, default=300.0,
                   help="wall s before the graph is stopped (Ctrl-C, then SIGTERM/SIGKILL)")
    p.add_argument("--quick", action="store_true", help="2 s closed loop, 1 rep, 1 s bringup")
    p.add_argument("--out", default=None, help="results folder (must not exist)")
    args = p.parse_args(argv)
    if args.quick:
        args.sim_seconds, args.reps, args.bringup_seconds = 2.0, 1, 1.0
    if args.out:
        run_dir = Path(args.out)
        run_dir.mkdir(parents=True, exist_ok=False)
    else:
        run_dir = new_run_dir("sim_speed")
    result: dict[str, Any] = {"benchmark": "sim_speed", "command": [sys.executable, *sys.argv],
                              "machine_before": machine_state()}
    sections: list[tuple[str, Callable[[], dict[str, Any]]]] = [
        ("closed_loop", lambda: closed_loop_speed(args.sim_seconds, args.reps,
                                                  profile=args.profile))]
    if not args.no_bringup:
        sections.append(("bringup", lambda: bringup_speed(
            run_dir, args.bringup_seconds, timeout=args.bringup_timeout)))
    if args.figures or args.figures_quick:
        sections.append(("figures", lambda: figure_set_time(
            run_dir, quick=args.figures_quick and not args.figures,
            timeout=args.figures_timeout)))
    for name, fn in sections:
        try:
            result[name] = fn()
        except Exception as exc:  # noqa: BLE001 - one section failing must not hide the rest
            result[name] = {"error": f"{type(exc).__name__}: {exc}"}
            print(f"  {name}: FAILED: {exc}", file=sys.stderr)
    result["machine_after"] = machine_state()
    write_json(run_dir / "summary.json", result)
    cl = result["closed_loop"]
    print("\nsim_speed")
    if "rtf_median" in cl:
        ref, fast = cl["paths"]["reference"], cl["paths"]["compiled"]
        print(f"in-process closed loop (KUKA, {args.sim_seconds:g} s, plant sub-steps "
              f"{cl.get('plant_substeps', '?')}, median of {args.reps}), plant reference path "
              f"| compiled:")
        print(f"    real-time factor   x{ref['rtf_median']:8.2f} | x{fast['rtf_median']:8.2f}"
              f"   (per run x{cl['run_speedup']:.2f})")
        print(f"    best rep           x{ref['rtf_best']:8.2f} | x{fast['rtf_best']:8.2f}"
              f"   (per run x{cl['run_speedup_best']:.2f})")
        print(f"    us per tick        {ref['us_per_tick_median']:9.0f} | "
              f"{fast['us_per_tick_median']:9.0f}")
        print(f"    target >= {TARGET_RTF:g}x real time: {'met' if cl['met'] else 'MISSED'}")
        trips = sorted({t for rs in cl["paths"].values() for r in rs["runs"]
                        for t in r["trips"]})
        if trips:
            print(f"    (the runner's KUKA run stops its drives on a supervisor trip, {trips[0]}"
                  f": the speed is that of the loop as the figures run it)")
        prof = cl.get("profile_us_per_tick", {})
        if prof:
            print("    profile, us per tick (reference | compiled; the less disturbed of two "
                  "runs each):")
            for k in prof["reference"]:
                print(f"    {prof['reference'][k]:8.1f} | {prof['compiled'][k]:8.1f}  {k}")
            print(f"    plant per tick: x{cl['plant_tick_speedup']:.2f}")
    else:
        print(f"in-process closed loop: {cl}")
    if "bringup" in result:
        b = result["bringup"]
        print("lockstep node graph (exo4-bringup run, KUKA): " + (
            f"real-time factor {b['real_time_factor']:.3f}, start-up {b['startup_s']:.1f} s, "
            f"total {b['wall_s']:.1f} s" if b.get("real_time_factor") is not None else
            str(b.get("skipped") or b.get("error") or b.get("log_tail", ""))[-400:]))
    if "figures" in result:
        f = result["figures"]
        if "skipped" in f or "error" in f:
            print(f"figure set: {f.get('skipped') or f.get('error')}")
        else:
            for j in (1, 2):
                r = f[f"jobs{j}"]
                print(f"figure set (exo4-experiment all{' --quick' if f['quick'] else ''}) "
                      f"--jobs {j}: {r['wall_s']:.1f} s, status {r['status']}")
            if "best_wall_s" in f:
                print(f"target < {TARGET_FIGURES_S:g} s: "
                      f"{'met' if f.get('met') else 'MISSED' if not f['quick'] else 'n/a'}")
    print(f"written: {run_dir / 'summary.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
