"""Benchmark 2: compute per tick of the pure cores, no ROS.

    .venv/bin/python bench/compute_per_tick.py [--calls 20000] [--reps 5] [--quick]

Times, per call with time.perf_counter_ns:

  planner            exo4_control.Planner.step (eq. 24; one compiled call with numba)
  planner:numpy      the same with its numpy + pinocchio reference path (kernel=False)
  current_loop:MODE  exo4_control.CurrentLoop.step for dob_dltc, sltc and none (eq. 25)
  tick               planner + current loop (dob_dltc) of one tick, timed as one call
  tick:numpy         the same with the current loop's numpy reference path (kernel=False)
  drive_io[:numpy]   drive_io's per-sample cores as its 1 kHz callback runs them: count
                     and torque-channel checks, encoders, tau_L, the sample checks, the
                     command checks (ChannelMonitor, JointEncoders, Supervisor)
  rig_tick           drive_io + current loop + planner of one tick, one call: the
                     figure the target (<= 100 us at p99) is about
  kinematics         ExoModel.kinematics alone (pinocchio: the planner's reference path)
  kinematics:chain   exo4_description.chain.SupportChain.update (the compiled chain)
  drivers            the drivers' cores of one tick (encoders, torque and force sensing,
                     supervisor sample checks and command: exo4_sim.experiments'
                     DriverChain.sense + command) - what drive_io and support_sensing
                     compute besides their ROS work
  plant              exo4_sim.Plant.step (one control period of the simulated rig)

Inputs are realistic: a short in-process KUKA closed-loop run (exo4_sim.experiments)
is recorded first and its q, dq, tau_L, forces and q_r are replayed (cyclically) into
fresh cores; without the experiment runner, a synthetic slow motion about mid-range.

Method: each item gets `--warmup` calls, then `--calls` timed calls split into `--reps`
repetitions, interleaved across items (item A rep 1, item B rep 1, ..., A rep 2, ...) so
every item sees the same machine state.  The garbage collector is collected and disabled
during each timed repetition (and re-enabled between them); the `tick` is timed once
more with the collector enabled, for reference.  Each call is timed twice: wall time
(perf_counter_ns, includes preemption by other processes: on a shared 2-core machine
its p99 is the scheduler's, not the code's) and the thread's CPU time (thread_time_ns,
the compute itself).  The timers' own cost (the `empty` item) is reported, not
subtracted.  Figures: median, p90, p99, p99.9, max in us, pooled over repetitions, and
the per-repetition medians.  `--profile` adds a cProfile breakdown of the planner and
the current loop (which functions own the time).
"""

from __future__ import annotations

import argparse
import gc
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from latency_stats import distribution
from results import machine_state, new_run_dir, write_json

__all__ = ["time_calls", "main"]

TARGET_TICK_P99_US = 100.0


def time_calls(fn: Callable[[int], Any], n: int, *, start: int = 0,
               gc_off: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(wall, cpu) durations in ns of n calls fn(i), i = start..start+n-1.

    wall: time.perf_counter_ns around the call; it includes any preemption by other
    processes.  cpu: time.thread_time_ns (CLOCK_THREAD_CPUTIME_ID) around the call, the
    CPU time the thread itself used: on a shared machine it separates the cores' compute
    from the time they were preempted.
    """
    wall = np.empty(n, dtype=np.int64)
    cpu = np.empty(n, dtype=np.int64)
    pc = time.perf_counter_ns
    tc = time.thread_time_ns
    if gc_off:
        gc.collect()
        gc.disable()
    try:
        for j in range(n):
            i = start + j
            c0 = tc()
            t0 = pc()
            fn(i)
            t1 = pc()
            c1 = tc()
            wall[j] = t1 - t0
            cpu[j] = c1 - c0
    finally:
        if gc_off:
            gc.enable()
    return wall, cpu


def profile_items(items: dict[str, Callable[[int], Any]], names: tuple[str, ...], n: int,
                  *, top: int = 12) -> dict[str, list[dict[str, Any]]]:
    """cProfile `n` calls of each named item: the functions with the most own time."""
    import cProfile
    import pstats
    out: dict[str, list[dict[str, Any]]] = {}
    for name in names:
        prof = cProfile.Profile()
        fn = items[name]
        prof.enable()
        for i in range(n):
            fn(i)
        prof.disable()
        st = pstats.Stats(prof)
        rows = []
        for (file, line, func), (_cc, nc, tt, ct, _callers) in st.stats.items():  # type: ignore[attr-defined]
            rows.append({"function": f"{file.rsplit('/', 1)[-1]}:{line}({func})",
                         "calls_per_step": nc / n, "own_us_per_step": 1e6 * tt / n,
                         "cum_us_per_step": 1e6 * ct / n})
        rows.sort(key=lambda r: -r["own_us_per_step"])
        out[name] = rows[:top]
    return out


def _inputs(seconds: float) -> tuple[dict[str, np.ndarray], str]:
    """Recorded closed-loop signals to replay, and where they came from."""
    try:
        from exo4_sim.experiments.runs import RunSpec, build_loop
    except ImportError as exc:
        return _synthetic(int(seconds * 1000)), f"synthetic (experiment runner missing: {exc})"
    # supervise=False: a supervisor stop would leave the drives off and the replayed
    # inputs those of an arm falling limp, not of a running loop.
    loop, _trial, _dur = build_loop(RunSpec(kind="kuka", duration=seconds, supervise=False))
    rec = loop.run(seconds)
    keys = ("q", "dq", "tau_L", "f_e_ua", "f_e_la", "q_r", "i_r")
    sat = float(np.mean(np.any(np.abs(rec.i_r) >= 9.99, axis=1)))
    return ({k: np.array(getattr(rec, k)) for k in keys},
            f"recorded: in-process KUKA closed loop, {seconds:g} s, unsupervised, i_r "
            f"saturated in {100 * sat:.0f} % of the ticks")


def _synthetic(n: int) -> dict[str, np.ndarray]:
    from exo4_description.config import load_rig
    rig = load_rig()
    t = np.arange(n) * rig.t_s
    mid = 0.5 * (rig.joints.q_min + rig.joints.q_max)
    w = 2 * np.pi * 0.16
    ph = np.arange(4)
    q = mid + 0.2 * np.sin(w * t[:, None] + ph)
    dq = 0.2 * w * np.cos(w * t[:, None] + ph)
    f = 5.0 * np.sin(w * t[:, None] + np.arange(3))
    return {"q": q, "dq": dq, "tau_L": 2.0 * np.sin(w * t[:, None] + ph), "f_e_ua": f,
            "f_e_la": f, "q_r": q, "i_r": np.zeros_like(q)}


def _items(sig: dict[str, np.ndarray]) -> dict[str, Callable[[int], Any]]:
    from exo4_control.current_loop import CurrentLoop
    from exo4_control.params import CurrentLoopParams, PlannerParams
    from exo4_control.planner import Planner
    from exo4_description.chain import SupportChain
    from exo4_description.model import ExoModel

    from exo4_description.config import load_rig
    rig = load_rig()
    model = ExoModel(rig)
    m = sig["q"].shape[0]
    # Python lists of row views: indexing them costs what a node's array hand-over costs.
    q, dq, tau, fua, fla, qr = (list(sig[k]) for k in ("q", "dq", "tau_L", "f_e_ua",
                                                        "f_e_la", "q_r"))
    planner = Planner(model, PlannerParams.from_rig(rig), t_s=rig.t_s)
    planner.reset(q[0], dq[0])
    planner_numpy = Planner(model, PlannerParams.from_rig(rig), t_s=rig.t_s, kernel=False)
    planner_numpy.reset(q[0], dq[0])
    chain = SupportChain(model)
    loops = {}
    for mode in ("dob_dltc", "sltc", "none"):
        loops[mode] = CurrentLoop(rig.drives, CurrentLoopParams.from_rig(rig, mode=mode),
                                  t_s=rig.t_s)
        loops[mode].reset(q[0])
    def pair(*, kernel: bool | None = None) -> tuple[Planner, CurrentLoop, list[Any]]:
        """A fresh planner and current loop of one tick, and the reference between them."""
        pl = Planner(model, PlannerParams.from_rig(rig), t_s=rig.t_s)
        pl.reset(q[0], dq[0])
        lp = CurrentLoop(rig.drives, CurrentLoopParams.from_rig(rig), t_s=rig.t_s,
                         kernel=kernel)
        lp.reset(q[0])
        return pl, lp, [np.array(q[0])]

    def tick_of(pl: Planner, lp: CurrentLoop, ref: list[Any]) -> Callable[[int], None]:
        def tick(i: int) -> None:
            k = i % m
            lp.step(tau[k], dq[k], ref[0], q[k])   # the reference of the previous tick
            ref[0] = pl.step(q[k], dq[k], fua[k], fla[k]).q_r
        return tick

    tick = tick_of(*pair())
    tick_numpy = tick_of(*pair(kernel=False))
    dio = _drive_io_sample(rig, sig)
    dio_alone = _drive_io_sample(rig, sig)
    dio_numpy = _drive_io_sample(rig, sig, compiled=False)
    ir = list(sig["i_r"])
    rig_planner, rig_loop, rig_ref = pair()

    def rig_tick(i: int) -> None:
        k = i % m
        qk, dqk, tk = dio.sample(i)
        dio.command(rig_loop.step(tk, dqk, rig_ref[0], qk))
        rig_ref[0] = rig_planner.step(q[k], dq[k], fua[k], fla[k]).q_r

    items: dict[str, Callable[[int], Any]] = {
        "empty": lambda i: None,
        "planner": lambda i: planner.step(q[i % m], dq[i % m], fua[i % m], fla[i % m]),
        "planner:numpy": lambda i: planner_numpy.step(q[i % m], dq[i % m], fua[i % m],
                                                      fla[i % m]),
        "tick": tick,
        "tick:numpy": tick_numpy,
        "drive_io": lambda i: dio_alone.command((dio_alone.sample(i), ir[i % m])[1]),
        "drive_io:numpy": lambda i: dio_numpy.command((dio_numpy.sample(i), ir[i % m])[1]),
        "rig_tick": rig_tick,
        "kinematics": lambda i: model.kinematics(q[i % m], dq[i % m]),
        "kinematics:chain": lambda i: chain.update(q[i % m], dq[i % m]),
    }
    def loop_item(lp: CurrentLoop) -> Callable[[int], Any]:
        return lambda i: lp.step(tau[i % m], dq[i % m], qr[i % m], q[i % m])

    for mode, loop in loops.items():
        items[f"current_loop:{mode}"] = loop_item(loop)
    try:
        items.update(_sim_items(sig))
    except ImportError as exc:
        print(f"compute_per_tick: drivers/plant items skipped ({exc})", file=sys.stderr)
    return items


class _DriveIoSample:
    """drive_io's per-sample cores in the order of DriveIo._on_sample / _apply_command."""

    def __init__(self, rig: Any, sig: dict[str, np.ndarray], compiled: bool | None) -> None:
        from exo4_drivers.drive_io_node import DriveIoParams, parameter_specs
        from exo4_drivers.encoders import JointEncoders, counts_from_q_m
        from exo4_drivers.supervisor import ChannelMonitor, Supervisor
        from exo4_drivers.torque_sensing import tau_from_volts, volts_from_tau
        values = {s.name: s.default for s in parameter_specs(rig)}
        self.p = p = DriveIoParams.from_values(values, rig=rig)
        self.encoders = JointEncoders(p.encoders, compiled=compiled)
        self.est = (np.zeros(4), np.zeros(4))
        self.i_r_out = np.zeros(4)
        self.tau_L = np.zeros(4)
        from exo4_drivers.kernels import COMPILED
        self.compiled = COMPILED if compiled is None else bool(compiled and COMPILED)
        self.monitor = ChannelMonitor(p.torque_checks, compiled=compiled)
        self.sup = Supervisor(p.supervisor, enabled=True, compiled=compiled)
        self.tau_from_volts = tau_from_volts
        cal = p.torque
        self.counts = [counts_from_q_m(np.asarray(qq) - rig.q_0, rig.joints.counts_per_rad)
                       for qq in sig["q"]]
        self.volts = [volts_from_tau(np.asarray(t), cal) for t in sig["tau_L"]]
        self.t_s = rig.t_s

    def sample(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        m = len(self.counts)
        counts, volts = self.counts[i % m], self.volts[i % m]
        if self.encoders.check_counts(counts, integers=True) is not None:  # drive_io's
            raise RuntimeError("compute_per_tick: replayed counts must be valid")
        cause = self.monitor.update(volts)
        q, dq = self.encoders.update(counts, self.t_s, out=self.est)
        tau_L = self.tau_from_volts(volts, self.p.torque, out=self.tau_L,
                                    compiled=self.compiled)
        self.sup.on_sample(i, q, dq, tau_L, raw_cause=cause)
        return q, dq, tau_L

    def command(self, i_r: np.ndarray) -> None:
        self.sup.on_command(i_r, 0, out=self.i_r_out)


def _drive_io_sample(rig: Any, sig: dict[str, np.ndarray], *,
                     compiled: bool | None = None) -> _DriveIoSample:
    return _DriveIoSample(rig, sig, compiled)


def _sim_items(sig: dict[str, np.ndarray]) -> dict[str, Callable[[int], Any]]:
    from exo4_sim.experiments.runs import RunSpec, build_loop
    loop, _trial, _dur = build_loop(RunSpec(kind="kuka", duration=1.0))
    plant, drivers = loop.plant, loop.drivers
    raw0 = plant.reset()
    raws = [raw0]
    i_r = list(sig["i_r"])
    m = len(i_r)
    for k in range(min(m, 2000) - 1):
        raws.append(plant.step(i_r[k]))
    n_raw = len(raws)
    plant.reset()
    t_s = plant.t_s
    # Time must advance for the drivers' velocity estimate; sensor values cycle.
    samples = [(r.encoder_counts, r.torque_v, r.support_v) for r in raws]
    drivers.sense(0.0, *samples[0])
    drivers.command(np.zeros(4))

    def drivers_tick(i: int) -> None:
        c, v, s = samples[i % n_raw]
        drivers.sense((i + 1) * t_s, c, v, s)
        drivers.command(i_r[i % m])

    state = {"k": 0}

    def plant_step(i: int) -> None:
        # Restart the trial every 2000 steps (cheap) so it never runs past its end.
        if state["k"] >= 2000:
            plant.reset()
            state["k"] = 0
        plant.step(i_r[i % m])
        state["k"] += 1

    return {"drivers": drivers_tick, "plant": plant_step}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="compute_per_tick", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--calls", type=int, default=20_000, help="timed calls per item")
    p.add_argument("--reps", type=int, default=5, help="interleaved repetitions")
    p.add_argument("--warmup", type=int, default=1000, help="untimed calls per item")
    p.add_argument("--record", type=float, default=4.0, help="s of closed loop to replay")
    p.add_argument("--quick", action="store_true", help="2000 calls, 2 reps")
    p.add_argument("--profile", action="store_true",
                   help="also cProfile the planner and the current loop (top functions)")
    p.add_argument("--out", default=None, help="results folder (must not exist)")
    args = p.parse_args(argv)
    if args.quick:
        args.calls, args.reps, args.warmup, args.record = 2000, 2, 200, 1.0
    sig, source = _inputs(args.record)
    items = _items(sig)
    per_rep = args.calls // args.reps
    for fn in items.values():
        for i in range(args.warmup):
            fn(i)
    samples: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {name: [] for name in items}
    offsets = {name: args.warmup for name in items}
    for _rep in range(args.reps):
        for name, fn in items.items():
            samples[name].append(time_calls(fn, per_rep, start=offsets[name]))
            offsets[name] += per_rep
    gc_on = time_calls(items["tick"], per_rep, start=offsets["tick"], gc_off=False)
    figures: dict[str, Any] = {}
    for name, reps in samples.items():
        wall = np.concatenate([w for w, _c in reps]) / 1e3
        cpu = np.concatenate([c for _w, c in reps]) / 1e3
        figures[name] = {"wall": {**distribution(wall), "rep_medians_us": [
                             float(np.median(w) / 1e3) for w, _c in reps]},
                         "cpu": distribution(cpu)}
    figures["tick (gc enabled)"] = {"wall": distribution(gc_on[0] / 1e3),
                                    "cpu": distribution(gc_on[1] / 1e3)}
    tick_wall = figures["rig_tick"]["wall"]["p99_us"]
    tick_cpu = figures["rig_tick"]["cpu"]["p99_us"]
    profiles = profile_items(items, tuple(n for n in ("planner", "current_loop:dob_dltc")
                                          if n in items), min(per_rep, 2000)) \
        if args.profile else {}
    result = {"benchmark": "compute_per_tick", "command": [sys.executable, *sys.argv],
              "inputs": source, "calls": per_rep * args.reps, "reps": args.reps,
              "warmup": args.warmup, "gc": "collected and disabled during each timed "
              "repetition (except 'tick (gc enabled)')", "machine": machine_state(),
              "figures": figures, "profiles": profiles,
              "target": {"tick_p99_us_max": TARGET_TICK_P99_US, "tick_p99_wall_us": tick_wall,
                         "tick_p99_cpu_us": tick_cpu,
                         "met_wall": bool(tick_wall <= TARGET_TICK_P99_US),
                         "met_cpu": bool(tick_cpu <= TARGET_TICK_P99_US)}}
    run_dir = new_run_dir("compute_per_tick") if args.out is None else _fresh(args.out)
    write_json(run_dir / "summary.json", result)
    print(f"compute_per_tick ({source}; {per_rep * args.reps} calls x {args.reps} reps, "
          f"gc off while timing) - us per call; wall = perf_counter (includes preemption), "
          f"cpu = thread CPU time")
    print(f"{'item':<22}{'p50':>8}{'p90':>8}{'p99':>8}{'p99.9':>8}{'max':>9}"
          f"{'cpu p50':>9}{'cpu p99':>9}   rep medians")
    for name, f in figures.items():
        w, c = f["wall"], f["cpu"]
        rep_text = " ".join(f"{v:.1f}" for v in w.get("rep_medians_us", []))
        print(f"{name:<22}{w['p50_us']:>8.1f}{w['p90_us']:>8.1f}{w['p99_us']:>8.1f}"
              f"{w['p99.9_us']:>8.1f}{w['max_us']:>9.1f}{c['p50_us']:>9.1f}{c['p99_us']:>9.1f}"
              f"   {rep_text}")
    for name, prof in profiles.items():
        print(f"profile of {name} (own us per step, cProfile inflates them):")
        for r in prof[:8]:
            print(f"  {r['own_us_per_step']:7.1f}  x{r['calls_per_step']:<5.3g} {r['function']}")
    print(f"target drive_io + current loop + planner (rig_tick) <= {TARGET_TICK_P99_US:g} us "
          f"at p99: wall "
          f"{'met' if result['target']['met_wall'] else 'MISSED'} ({tick_wall:.1f} us), cpu "
          f"{'met' if result['target']['met_cpu'] else 'MISSED'} ({tick_cpu:.1f} us)")
    print(f"written: {run_dir / 'summary.json'}")
    return 0


def _fresh(path: str) -> Any:
    from pathlib import Path
    out = Path(path)
    out.mkdir(parents=True, exist_ok=False)
    return out


if __name__ == "__main__":
    sys.exit(main())
