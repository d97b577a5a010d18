"""`exo4-experiment NAME`: reproduce the paper's simulation studies in one process.

NAME is one of fig7 fig8 fig9 fig10 fig11 kuka fig17 impedance, or all (those eight);
the study `imperfections` (Table 2 with each real-rig imperfection) runs by name only.  Each
invocation makes a NEW results folder (default results/<NAME>-<timestamp>; --out DIR
must not exist) with PNG plots, a JSON of every number and a CSV table per experiment,
and a summary.json with the options, the wall time and the software versions.
Progress goes to stderr (a line per finished run, with an ETA); the summary tables go
to stdout.  The same --seed gives bit-identical numbers, whatever --jobs is.

Examples::

    exo4-experiment fig7                      # full sweep, all cores
    exo4-experiment all --jobs 2 --out /tmp/exo4-all
    exo4-experiment kuka --quick --mode sltc
    exo4-experiment fig11 --current-loop omega_c=1000 --planner human_acc_cutoff=30
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from exo4_description.config import CurrentLoopDefaults

from ..errors import SimError
from ..imperfections import IMPERFECTIONS
from ..profiles import PROFILES
from ..trials import START_POSES
from .cache import ResultCache
from .catalogue import EXPERIMENTS, NAMES, STUDIES, Options, Report
from .catalogue.base import MODES
from .catalogue.design_map import DEFAULT_N_K, DEFAULT_N_M, MapGrid, map_report, map_specs
from .errors import ExperimentError
from .results import results_dir, software_versions, write_csv, write_json
from .runs import RunResult, RunSpec, nominal_rig
from .sweep import SweepStats, connect, default_jobs, run_specs, scheduler_address

__all__ = ["main", "run_experiments", "run_map", "format_table", "parse_overrides",
           "CLI_NAMES"]

CLI_NAMES = (*NAMES, "map")


def parse_overrides(items: Sequence[str], what: str) -> tuple[tuple[str, Any], ...]:
    """NAME=VALUE strings -> ((name, value), ...); numbers become floats, a,b,c lists."""
    out = []
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name:
            raise ExperimentError(f"--{what}: expected NAME=VALUE, got {item!r}")
        try:
            value: Any = (tuple(float(v) for v in text.split(",")) if "," in text
                          else float(text))
        except ValueError:
            value = text
        out.append((name.strip(), value))
    return tuple(out)


def format_table(report: Report) -> str:
    """A fixed-width text table of a report."""
    def cell(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)
    rows = [[cell(v) for v in row] for row in report.rows]
    header = list(report.header)
    widths = [max(len(header[i]), *(len(r[i]) for r in rows)) if rows else len(header[i])
              for i in range(len(header))]
    lines = [report.title, "  ".join(h.rjust(w) for h, w in zip(header, widths, strict=True))]
    lines += ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    lines += [f"  note: {n}" for n in report.notes]
    return "\n".join(lines)


def _write_report(folder: Path, name: str, report: Report) -> None:
    report.files = [*report.files,
                    write_json(folder / f"{name}.json", {"experiment": name,
                                                         "title": report.title,
                                                         "notes": report.notes,
                                                         **report.data}).name,
                    write_csv(folder / f"{name}.csv", report.header, report.rows).name]


def run_experiments(name: str, options: Options, *, out: Path, jobs: int | None = None,
                    progress: bool = True, cache: ResultCache | None = None,
                    scheduler: Any = None) -> dict[str, Report]:
    """Run experiment `name` (or "all") into the existing, empty folder `out`.

    cache, scheduler: as `sweep.run_specs` (no cache, local workers by default)."""
    if name not in NAMES:
        raise ExperimentError(f"unknown experiment {name!r}; choose one of {' '.join(NAMES)}")
    catalogue = {**EXPERIMENTS, **STUDIES}
    names = list(EXPERIMENTS) if name == "all" else [name]
    specs = [spec for n in names for spec in catalogue[n].specs(options)]
    stats = SweepStats()
    results = run_specs(specs, jobs=jobs, progress=progress, cache=cache,
                        scheduler=scheduler, stats=stats)
    reports: dict[str, Report] = {}
    for n in names:
        folder = out if len(names) == 1 else out / n
        folder.mkdir(exist_ok=len(names) == 1)
        report = catalogue[n].report(results, options, folder)
        _write_report(folder, n, report)
        reports[n] = report
    _write_summary(out, name, options, results, reports, jobs=jobs, stats=stats,
                   cache=cache, scheduler=scheduler)
    return reports


def run_map(grid: MapGrid, options: Options, *, out: Path, jobs: int | None = None,
            progress: bool = True, cache: ResultCache | None = None,
            scheduler: Any = None) -> dict[str, Report]:
    """Run the design map over `grid` into the existing, empty folder `out`."""
    stats = SweepStats()
    results = run_specs(map_specs(options, grid), jobs=jobs, progress=progress, cache=cache,
                        scheduler=scheduler, stats=stats)
    report = map_report(results, options, grid, out)
    _write_report(out, "map", report)
    _write_summary(out, "map", options, results, {"map": report}, jobs=jobs, stats=stats,
                   cache=cache, scheduler=scheduler)
    return {"map": report}


def _write_summary(out: Path, name: str, options: Options,
                   results: dict[RunSpec, RunResult], reports: dict[str, Report], *,
                   jobs: int | None, stats: SweepStats, cache: ResultCache | None,
                   scheduler: Any) -> None:
    wall = stats.wall_s
    write_json(out / "summary.json", {
        "experiment": name, "command": sys.argv, "options": {
            "quick": options.quick, "seed": options.seed, "noise": options.noise,
            "supervise": options.supervise, "perturbation": options.perturbation,
            "profile": options.profile, "imperfections": list(options.imperfections),
            "mode": options.mode, "step_joint": options.step_joint,
            "step_deg": options.step_deg, "rise": options.rise, "start": options.start,
            "planner": dict(options.planner),
            "current_loop": dict(options.current_loop_pairs()),
            "joint_t_s": nominal_rig().joint_loop.t_s if options.joint_loop else None},
        "jobs": jobs if jobs is not None else default_jobs(), "runs": len(results),
        "scheduler": None if scheduler is None else scheduler_address(scheduler),
        "sweep": stats.as_dict(), "cache": None if cache is None else cache.describe(),
        "simulated_s": sum(r.summary["duration_s"] for r in results.values()),
        "wall_time_s": wall, "run_wall_s_sum": sum(r.wall_s for r in results.values()),
        "software": software_versions(),
        "reports": {n: {"title": r.title, "files": r.files, "notes": r.notes}
                    for n, r in reports.items()}})


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="exo4-experiment", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("name", choices=CLI_NAMES, help="the experiment to run (map: the design "
                   "map, see its options below)")
    p.add_argument("--quick", action="store_true", help="short trials, coarse sweeps")
    p.add_argument("--out", type=Path, default=None,
                   help="results folder (must not exist); default results/<name>-<time>")
    p.add_argument("--results-root", type=Path, default=Path("results"),
                   help="where the default results folder goes (default ./results)")
    p.add_argument("--jobs", type=int, default=None,
                   help=f"worker processes (default os.cpu_count() = {default_jobs()})")
    p.add_argument("--seed", type=int, default=0, help="sensor-noise seed (default 0)")
    p.add_argument("--noise", choices=("default", "on", "off"), default="default",
                   help="sensor noise (default: per experiment)")
    p.add_argument("--supervise", choices=("default", "on", "off"), default="default",
                   help="supervisor trips (default: per experiment; saturation always)")
    p.add_argument("--profile", choices=("default", *PROFILES), default="default",
                   help="plant profile (rig.yaml sim_profiles, exo4_sim.profiles): paper = the "
                        "Section 5 Simulink assumptions (pure springs, no gear loss, nominal "
                        "plant, 10 V = rated torque, same-tick q_r), rig = Section 7's rig; "
                        "default: paper for fig7-fig11, rig for the others")
    p.add_argument("--imperfections", nargs="*", default=[], choices=IMPERFECTIONS,
                   metavar="NAME",
                   help=f"real-rig imperfections to switch on ({', '.join(IMPERFECTIONS)}; "
                        "rig.yaml imperfections, exo4_sim.imperfections); the "
                        "'imperfections' study runs Table 2 with each")
    p.add_argument("--perturbation", choices=("profile", "default", "nominal"),
                   default="profile",
                   help="the plant's mismatch against rig.yaml (default: the profile's; rig: "
                        "the documented one, paper: none)")
    p.add_argument("--mode", choices=("dob_dltc", "sltc", "none"), default=None,
                   help="current-loop mode where the experiment does not sweep it")
    p.add_argument("--step-joint", type=int, default=-1, choices=(-1, 0, 1, 2, 3),
                   help="human joint of the Sec. 5 step: -1 all four together (default), "
                        "0..3 one joint")
    p.add_argument("--step-deg", type=float, default=Options.step_deg,
                   help="amplitude of the Sec. 5 step in deg (the paper's 20 by default; "
                        "the stand-in drives saturate at 20, docs/results/current-loop-status.md)")
    p.add_argument("--rise", type=float, default=Options.rise,
                   help="Hann-velocity rise of the Sec. 5 step in s (default 0.4: the text's "
                        "5 Hz; slower rises keep to it too)")
    p.add_argument("--start", choices=START_POSES, default=Options.start,
                   help="start pose of the Sec. 5 step (mid: the joints' mid-range; q2_245: "
                        "mid-range with q2 at 245 deg)")
    p.add_argument("--planner", nargs="*", default=[], metavar="NAME=VALUE",
                   help="PlannerParams overrides (not m_vd, b_vd, k_hat_s_la, k_f)")
    p.add_argument("--current-loop", nargs="*", default=[], metavar="NAME=VALUE",
                   help="CurrentLoopParams overrides, e.g. omega_c=1000")
    p.add_argument("--design", choices=CurrentLoopDefaults.DESIGNS, default="arm",
                   help="current-loop design: arm = rig.yaml's defaults (c(s) for drive + "
                        "link, DLTC at 30 rad/s), paper = rig.yaml current_loop.paper_design "
                        "(c(s) on the drive alone; unstable in the KUKA trial at 1 ms); "
                        "--current-loop overrides come on top")
    p.add_argument("--joint-loop", action="store_true",
                   help="run the joint-level loop at rig.yaml joint_loop.t_s (10 kHz) with "
                        "its omega_c, the planner at control.t_s, as a real-time target "
                        "would (about 10x the compute); default: all at control.t_s, as the "
                        "ROS graph does")
    g = p.add_argument_group("sweeps: where the runs go and the cache")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on this dask.distributed scheduler (e.g. tcp://host:8786) "
                        "instead of local worker processes")
    g.add_argument("--cache", type=Path, default=None, metavar="DIR",
                   help="the result cache (default <results-root>/cache): runs found there "
                        "are not computed again")
    g.add_argument("--no-cache", action="store_true", help="compute every run")
    m = p.add_argument_group("map (exo4-experiment map)")
    m.add_argument("--k-s-la", type=float, nargs="+", default=None, metavar="N/M",
                   help="the map's k_s_la values (default: --n-k log-spaced over "
                        "--k-s-la-range)")
    m.add_argument("--k-s-la-range", type=float, nargs=2, default=None, metavar=("MIN", "MAX"),
                   help="N/m (default the paper's, 150 to 4980)")
    m.add_argument("--n-k", type=int, default=DEFAULT_N_K,
                   help=f"k_s_la cells (default {DEFAULT_N_K})")
    m.add_argument("--m-vd", type=float, nargs="+", default=None, metavar="KG",
                   help="the map's m_vd values (default: --n-m log-spaced over --m-vd-range)")
    m.add_argument("--m-vd-range", type=float, nargs=2, default=None, metavar=("MIN", "MAX"),
                   help="kg (default the paper's, 0.25 to 2)")
    m.add_argument("--n-m", type=int, default=DEFAULT_N_M,
                   help=f"m_vd cells (default {DEFAULT_N_M})")
    m.add_argument("--compensators", nargs="+", default=None, choices=MODES,
                   help="a third axis: one map per current-loop mode (default --mode or "
                        "rig.yaml's)")
    return p


def _grid(args: argparse.Namespace, options: Options) -> MapGrid:
    modes = tuple(args.compensators or [options.mode or nominal_rig().current_loop.mode])
    base = MapGrid.log_spaced(k_range=args.k_s_la_range, m_range=args.m_vd_range,
                              n_k=args.n_k, n_m=args.n_m, modes=modes)
    return MapGrid(k_s_la=base.k_s_la if args.k_s_la is None else tuple(args.k_s_la),
                   m_vd=base.m_vd if args.m_vd is None else tuple(args.m_vd), modes=modes)


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point; returns the exit status (0 ok, 2 refused, 1 failed).

    Everything that can be refused (options, the map's grid, the scheduler) is checked
    before the results folder is made; a run that fails or is interrupted removes the
    folder it made (the cache keeps the finished runs, so a rerun resumes).
    """
    args = _parser().parse_args(argv)
    client = None
    try:
        options = Options(quick=args.quick, seed=args.seed, noise=args.noise,
                          supervise=args.supervise, perturbation=args.perturbation,
                          profile=args.profile, imperfections=tuple(args.imperfections),
                          mode=args.mode, step_joint=args.step_joint,
                          step_deg=args.step_deg, rise=args.rise, start=args.start,
                          planner=parse_overrides(args.planner, "planner"),
                          current_loop=(*nominal_rig().current_loop.design(args.design),
                                        *parse_overrides(args.current_loop, "current-loop")),
                          joint_loop=args.joint_loop)
        grid = _grid(args, options) if args.name == "map" else None
        cache = None if args.no_cache else ResultCache(
            args.cache if args.cache is not None else args.results_root / "cache")
        if args.scheduler is not None:
            client = connect(args.scheduler)
        out = results_dir(args.name, out=args.out, root=args.results_root)
    except SimError as exc:
        print(f"exo4-experiment: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:       # e.g. a results folder that cannot be created
        print(f"exo4-experiment: cannot create the results folder: {exc}", file=sys.stderr)
        if client is not None:
            client.close()
        return 2
    print(f"exo4-experiment {args.name}: results in {out}", file=sys.stderr)
    start = time.perf_counter()
    try:
        if grid is not None:
            reports = run_map(grid, options, out=out, jobs=args.jobs, cache=cache,
                              scheduler=client)
        else:
            reports = run_experiments(args.name, options, out=out, jobs=args.jobs,
                                      cache=cache, scheduler=client)
    except (SimError, OSError, KeyboardInterrupt) as exc:
        shutil.rmtree(out, ignore_errors=True)
        what = "interrupted" if isinstance(exc, KeyboardInterrupt) else str(exc)
        print(f"exo4-experiment: {what}; removed the unfinished results folder {out}"
              f"{'; the finished runs are in the cache' if cache is not None else ''}",
              file=sys.stderr)
        return 1
    finally:
        if client is not None:
            client.close()
    for report in reports.values():
        print(format_table(report))
        print()
    print(f"wall time {time.perf_counter() - start:.1f} s; results in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
