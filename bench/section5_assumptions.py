"""The Section 5 claims over the assumptions the paper leaves open (docs/design/section5.md).

Cells: start pose x stepped joints x rise time, paper profile (linear drives), 20 deg,
quick sweeps.  For each cell: whether each claim of exo4_sim/test/test_experiments_paper.py
holds (the same claim functions), the peak load torques of the default-gain run against
the rated torques, and the exact-following bound.  Runs go through the experiments'
sweep function (`run_specs`).  Usage: .venv/bin/python bench/section5_assumptions.py [--jobs N]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "exo4_sim" / "test"))

import test_experiments_paper as claims  # noqa: E402
from exo4_sim.experiments import EXPERIMENTS, Options, run_specs  # noqa: E402
from exo4_sim.experiments.catalogue.base import _step  # noqa: E402

CELLS = ([("mid", j, r) for j in (-1, 0, 1, 2, 3) for r in (0.4, 0.8)]
         + [("q2_245", j, r) for j in (-1, 0) for r in (0.4, 0.8)])
NAMES = ("fig7", "fig8", "fig9", "fig11")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--out", default="")
    args = ap.parse_args()
    opts = {c: Options(quick=True, start=c[0], step_joint=c[1], rise=c[2]) for c in CELLS}
    specs = [s for o in opts.values() for n in NAMES for s in EXPERIMENTS[n].specs(o)]
    results = run_specs(list(dict.fromkeys(specs)), jobs=args.jobs, progress=True)
    rows = []
    for cell, o in opts.items():
        row: dict[str, object] = {"start": cell[0], "step": "all" if cell[1] < 0 else
                                  f"q_h{cell[1] + 1}", "rise": cell[2]}
        for fig, fn in (("7", claims.fig7_claim), ("8", claims.fig8_claim),
                        ("9", claims.fig9_claim), ("10", claims.fig10_claim),
                        ("11", claims.fig11_claim)):
            try:
                fn(results, o)
                row[f"fig{fig}"] = "holds"
            except AssertionError:
                row[f"fig{fig}"] = "fails"
        s = results[_step(o)].summary
        row["tau_L_peak"] = [round(x, 1) for x in s["tau_L_peak"]]
        row["tau_exact_peak"] = [round(x, 1) for x in s["tau_exact_peak"]]
        row["settled"] = s["settled"]
        rows.append(row)
    print("| start | step | rise s | Fig. 7 | Fig. 8 | Fig. 9 | Fig. 10 | Fig. 11 | peak tau_L Nm "
          "(default gains) | exact-following Nm |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['start']} | {r['step']} | {r['rise']} | {r['fig7']} | {r['fig8']} | "
              f"{r['fig9']} | {r['fig10']} | {r['fig11']} | {r['tau_L_peak']} | "
              f"{r['tau_exact_peak']} |")
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
