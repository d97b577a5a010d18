"""The "latest figures" table (Markdown) from the benchmarks' summary.json files.

    .venv/bin/python bench/figures_table.py bench/results/loop_latency-*/summary.json \
        bench/results/compute_per_tick-*/summary.json bench/results/sim_speed-*/summary.json

Each file is recognised by its "benchmark" key; with several of one kind the last one
given wins.  Prints the table that bench/README.md and the top-level README quote.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

__all__ = ["table", "main"]


def _f(v: Any, spec: str = ".0f") -> str:
    return "-" if v is None else format(v, spec)


def _loop_rows(s: dict[str, Any]) -> list[str]:
    rows = []
    summary, ratio = s["summary"], s.get("ratio_to_floor", {})
    floor = s.get("floor", "floor")
    when = s.get("machine_before", {}).get("time_utc", "?")
    load = s.get("machine_before", {}).get("loadavg", ["?"])[0]
    rows.append(f"\nloop_latency ({when}, load {load:.1f}, {s['settings']['rounds']} rounds "
                f"x {s['settings']['block_s']:g} s per configuration; us; x floor = median "
                f"over rounds of config / floor (with the same variants, else {floor}) in "
                f"the same round)\n")
    rows.append("| configuration | round trip p50 | p99 | p99.9 | max | late periods | "
                "x floor p50 | x floor p99 | drive_io spacing p99 | CPU |")
    rows.append("|---|---|---|---|---|---|---|---|---|---|")
    for name, c in summary.items():
        rt = c.get("round_trip")
        if not rt or not rt.get("n"):
            rows.append(f"| {name} | no data | | | | | | | | |")
            continue
        r = ratio.get(name, {})
        sp = c.get("joint_states_spacing", {})
        cpu = ", ".join(f"{k} {100 * v:.0f}%" for k, v in c.get("cpu_fraction_median",
                                                                  {}).items())
        rows.append(
            f"| {name} | {_f(rt['p50_us'])} | {_f(rt['p99_us'])} | {_f(rt['p99.9_us'])} | "
            f"{_f(rt['max_us'])} | {100 * c['late_fraction']:.3f} % | "
            f"{_f(r.get('median_round_p50'), '.2f')} | {_f(r.get('median_round_p99'), '.2f')} "
            f"| {_f(sp.get('p99_us'))} | {cpu} |")
    for name, why in s.get("skipped", {}).items():
        rows.append(f"| {name} | skipped: {why} | | | | | | | | |")
    return rows


def _compute_rows(s: dict[str, Any]) -> list[str]:
    rows = [f"\ncompute_per_tick ({s['machine']['time_utc']}, load "
            f"{s['machine']['loadavg'][0]:.1f}; {s['calls']} calls, gc off; us per call)\n",
            "| core | wall p50 | wall p99 | CPU p50 | CPU p99 |", "|---|---|---|---|---|"]
    for name, f in s["figures"].items():
        if name == "empty":
            continue
        w, c = f["wall"], f["cpu"]
        rows.append(f"| {name} | {_f(w['p50_us'], '.1f')} | {_f(w['p99_us'], '.1f')} | "
                    f"{_f(c['p50_us'], '.1f')} | {_f(c['p99_us'], '.1f')} |")
    t = s["target"]
    rows.append(f"\ntarget planner + current loop <= {t['tick_p99_us_max']:g} us at p99: "
                f"wall {'met' if t['met_wall'] else 'missed'} ({t['tick_p99_wall_us']:.0f}), "
                f"CPU {'met' if t['met_cpu'] else 'missed'} ({t['tick_p99_cpu_us']:.0f})")
    return rows


def _sim_rows(s: dict[str, Any]) -> list[str]:
    rows = [f"\nsim_speed ({s['machine_before']['time_utc']}, load "
            f"{s['machine_before']['loadavg'][0]:.1f})\n", "| what | figure | target |",
            "|---|---|---|"]
    cl = s.get("closed_loop", {})
    if "rtf_median" in cl:
        rows.append(f"| in-process closed loop (KUKA) | x{cl['rtf_median']:.2f} real time "
                    f"({cl['us_per_tick_median']:.0f} us/tick) | >= x{cl['target_rtf']:g}: "
                    f"{'met' if cl['met'] else 'missed'} |")
    b = s.get("bringup", {})
    if b.get("real_time_factor") is not None:
        rows.append(f"| lockstep node graph (exo4-bringup, KUKA) | x{b['real_time_factor']:.3f}"
                    f" real time (start-up {b['startup_s']:.1f} s) | - |")
    f = s.get("figures", {})
    for j in (1, 2):
        r = f.get(f"jobs{j}")
        if r:
            rows.append(f"| exo4-experiment all{' --quick' if f['quick'] else ''} --jobs {j} "
                        f"| {r['wall_s']:.0f} s (status {r['status']}) | < "
                        f"{f['target_s']:g} s |")
    return rows


def table(paths: list[Path]) -> str:
    by_kind: dict[str, dict[str, Any]] = {}
    for path in paths:
        data = json.loads(Path(path).read_text())
        by_kind[data.get("benchmark", "?")] = data
    rows: list[str] = []
    if "loop_latency" in by_kind:
        rows += _loop_rows(by_kind["loop_latency"])
    if "compute_per_tick" in by_kind:
        rows += _compute_rows(by_kind["compute_per_tick"])
    if "sim_speed" in by_kind:
        rows += _sim_rows(by_kind["sim_speed"])
    return "\n".join(rows) + "\n"


def main(argv: list[str] | None = None) -> int:
    paths = [Path(p) for p in (sys.argv[1:] if argv is None else argv)]
    if not paths:
        print("usage: figures_table.py SUMMARY.json ...", file=sys.stderr)
        return 2
    print(table(paths))
    return 0


if __name__ == "__main__":
    sys.exit(main())
