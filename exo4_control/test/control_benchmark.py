"""Micro-benchmark of the two cores' per-tick cost (not a test: never asserts on time).

    .venv/bin/python exo4_control/test/control_benchmark.py [ticks]

Runs Planner.step and CurrentLoop.step on a slowly moving state with realistic forces
and prints the median and 99th percentile in microseconds (time.perf_counter_ns per
call, after a warm-up).  The machine is shared: run it a few times and read the medians.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from exo4_control.current_loop import CurrentLoop
from exo4_control.params import CurrentLoopParams, PlannerParams
from exo4_control.planner import Planner

from exo4_description import ExoModel, load_rig


def main(ticks: int = 20000) -> None:
    rig = load_rig()
    model = ExoModel(rig)
    planner = Planner(model, PlannerParams.from_rig(rig), t_s=rig.t_s)
    loop = CurrentLoop(rig.drives, CurrentLoopParams.from_rig(rig), t_s=rig.t_s)
    q0 = model.mid_range()
    planner.reset(q0, np.zeros(4))
    loop.reset(q0)
    rng = np.random.default_rng(0)
    t_p = np.zeros(ticks)
    t_c = np.zeros(ticks)
    cpu0 = time.process_time()
    for k in range(ticks):
        phase = 2 * np.pi * 0.16 * k * rig.t_s
        q = q0 + 0.05 * np.sin(phase + np.arange(4))
        dq = 0.05 * 2 * np.pi * 0.16 * np.cos(phase + np.arange(4))
        f_ua = rng.normal(size=3)
        f_la = 5.0 * np.array([np.sin(phase), 0.0, np.cos(phase)]) + rng.normal(size=3)
        tau_L = np.array([2.0, 8.0, 5.0, 1.0]) + rng.normal(size=4)
        a = time.perf_counter_ns()
        out = planner.step(q, dq, f_ua, f_la)
        b = time.perf_counter_ns()
        loop.step(tau_L, dq, out.q_r, q)
        c = time.perf_counter_ns()
        t_p[k], t_c[k] = (b - a) / 1e3, (c - b) / 1e3
    cpu = (time.process_time() - cpu0) / ticks * 1e6
    warm = ticks // 10
    for name, x in (("planner", t_p[warm:]), ("current loop", t_c[warm:]),
                    ("both", t_p[warm:] + t_c[warm:])):
        print(f"{name:13s} median {np.median(x):7.1f} us   p99 {np.percentile(x, 99):7.1f} us")
    print(f"process CPU time per tick (both cores' calls + the benchmark's own input "
          f"generation): {cpu:.1f} us")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20000)
