"""All benchmarks, one after the other (what `make bench` runs).

    .venv/bin/python bench/run_all.py [--quick] [--figures] [--fifo] [--duration 60]

Runs compute_per_tick.py, loop_latency.py (floor, separate, hosted, inline; `--duration` s
each, `--fifo` adds the SCHED_FIFO variants when permitted) and sim_speed.py (with the
figure-set timing only under `--figures`: it takes minutes), each as its own process so
that one cannot disturb the next, then writes bench/results/run_all-<time>/ with
summary.json (each benchmark's status and results folder) and figures.md (the
"latest figures" table, figures_table.py).  The benchmarks stop by themselves; each
also has a generous timeout here.  Exit status: 0 when every benchmark ran (met or
missed targets are figures, not failures), 1 otherwise.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time
from pathlib import Path

from figures_table import table
from results import machine_state, new_run_dir, write_json

__all__ = ["main"]

_HERE = Path(__file__).resolve().parent


def _run(name: str, args: list[str], timeout: float) -> dict[str, object]:
    cmd = [sys.executable, str(_HERE / f"{name}.py"), *args]
    print(f"\n=== {name}: {' '.join(cmd[1:])}", flush=True)
    t0 = time.monotonic()
    try:
        proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=None, text=True,
                              timeout=timeout)
        status: int | None = proc.returncode
        out = proc.stdout
    except subprocess.TimeoutExpired as exc:
        status, out = None, exc.stdout if isinstance(exc.stdout, str) else ""
    print(out, end="", flush=True)
    found = re.findall(r"^written: (.+summary\.json)$", out or "", flags=re.M)
    return {"command": cmd, "status": status, "wall_s": time.monotonic() - t0,
            "summary": found[-1] if found else None}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="run_all", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="short versions (minutes -> ~2 min)")
    p.add_argument("--figures", action="store_true", help="also time exo4-experiment all")
    p.add_argument("--fifo", action="store_true", help="loop_latency: SCHED_FIFO variants")
    p.add_argument("--duration", type=float, default=60.0,
                   help="loop_latency: measured s per configuration")
    args = p.parse_args(argv)
    quick = ["--quick"] if args.quick else []
    loop_args = [*quick, "--duration", str(args.duration)] if not args.quick else quick
    if args.fifo:
        loop_args.append("--fifo")
    sim_args = [*quick, *(["--figures"] if args.figures else []), "--profile"]
    run_dir = new_run_dir("run_all")
    runs = {
        "compute_per_tick": _run("compute_per_tick", [*quick, "--profile"], 900.0),
        "loop_latency": _run("loop_latency", loop_args, 3600.0),
        "sim_speed": _run("sim_speed", sim_args, 7200.0),
    }
    summaries = [Path(str(r["summary"])) for r in runs.values() if r["summary"]]
    md = table(summaries) if summaries else "no benchmark wrote a summary\n"
    (run_dir / "figures.md").write_text(md)
    write_json(run_dir / "summary.json", {"benchmark": "run_all", "runs": runs,
                                          "machine": machine_state()})
    print(f"\n=== latest figures\n{md}\nwritten: {run_dir / 'summary.json'}, "
          f"{run_dir / 'figures.md'}")
    return 0 if all(r["status"] == 0 for r in runs.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
