"""Compute per tick, before and after, in one run: this tree's cores against another
checkout's (e.g. the previous round's commit), alternating so both see the same load.

    git archive <commit> | tar -x -C /tmp/base
    .venv/bin/python bench/compare_compute.py --base /tmp/base [--runs 3] [--quick]

Each run is one `compute_per_tick.py` process per tree (the base's own script, its
packages first on PYTHONPATH), alternated `--runs` times; the figures are the medians
over runs of each item's p50/p99 (wall and CPU).  JSON: bench/results/compare_compute-*/.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
from results import machine_state, new_run_dir, write_json

HERE = Path(__file__).resolve().parent
PKGS = ("exo4_description", "exo4_drivers", "exo4_control", "exo4_sim")


def _run(tree: Path, out: Path, quick: bool) -> dict[str, Any]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(tree / "bench"), *(str(tree / p) for p in PKGS)])
    cmd = [sys.executable, str(tree / "bench" / "compute_per_tick.py"), "--out", str(out)]
    if quick:
        cmd.append("--quick")
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL, timeout=1800)
    return json.loads((out / "summary.json").read_text())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="compare_compute", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--base", required=True, help="the other checkout (its repo root)")
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--quick", action="store_true")
    args = p.parse_args(argv)
    run_dir = new_run_dir("compare_compute")
    trees = {"before": Path(args.base).resolve(), "after": HERE.parent}
    got: dict[str, list[dict[str, Any]]] = {k: [] for k in trees}
    before = machine_state()
    for r in range(args.runs):
        for label, tree in trees.items():
            got[label].append(_run(tree, run_dir / f"{label}-{r}", args.quick)["figures"])
            print(f"  run {r + 1}/{args.runs} {label} done", file=sys.stderr, flush=True)
    table: dict[str, dict[str, dict[str, float]]] = {}
    for label, runs in got.items():
        for item in runs[0]:
            if not all(item in f for f in runs):
                continue
            table.setdefault(item, {})[label] = {
                f"{clock} {q}": float(np.median([f[item][clock][f"{q}_us"] for f in runs]))
                for clock in ("wall", "cpu") for q in ("p50", "p99")}
    write_json(run_dir / "summary.json", {"benchmark": "compare_compute", "base": str(
        trees["before"]), "runs": args.runs, "machine_before": before,
        "machine_after": machine_state(), "table": table})
    print(f"{'item':<22}" + "".join(f"{c:>14}" for c in (
        "before p50", "before p99", "after p50", "after p99", "cpu b p99", "cpu a p99")))
    for item, row in table.items():
        b, a = row.get("before"), row.get("after")
        cells = [b and b["wall p50"], b and b["wall p99"], a and a["wall p50"],
                 a and a["wall p99"], b and b["cpu p99"], a and a["cpu p99"]]
        print(f"{item:<22}" + "".join(f"{'-' if c is None else format(c, '.1f'):>14}"
                                      for c in cells))
    print(f"written: {run_dir / 'summary.json'} (load {before.get('loadavg')} -> "
          f"{machine_state().get('loadavg')})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
