"""Measurement: re-enable after a stop in the KUKA trial, over many stop samples, no ROS.

    .venv/bin/python bench/reenable_sweep.py [--stops 10] [--lengths 200 2000] [--at K ...]
                                             [--jobs 2]

The cores of the lockstep graph in one process (exo4_sim Plant with the default
perturbation and noise, exo4_drivers' conversions and supervisor, Planner, CurrentLoop;
test/test_faults_cores.py's composition) play the KUKA trial.  Each run stops the
drives at sample `k_at` (6000 + 173 i), lets the plant run on for N periods (the
lengths), then asks `enable()` once per sample until it is taken and resets both cores
as the nodes do (a soft start), and follows WINDOW periods.  A second run of the same
stop never enables: the force the arm would have met with the drives still off (the
counterfactual).  As in the graph, a support's protective stop reaches the supervisor
on every sample its cause is present, also while it is tripped (support_sensing
republishes it), so the enable waits protective_hold_periods after the last one.

Per run: the force at the enable (max over its first 3 periods) and at most in WINDOW,
with the drives on and off; a stop within WINDOW; the largest i_r step.  The graph
test's bounds (test/test_reenable_graph.py: rise <= 20 N, step <= 1 V, no stop) are
reported, not asserted.  JSON to bench/results/reenable_sweep-<time>/summary.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from multiprocessing import Pool
from typing import Any

import numpy as np
from exo4_description.model import ExoModel
from exo4_drivers.trips import Trip
from exo4_sim.experiments.driver_chain import DriverChain
from exo4_sim.plant_node import make_trial
from results import machine_state, new_run_dir, write_json

from exo4_control import CurrentLoop, CurrentLoopParams, Planner, PlannerParams
from exo4_description.config import load_rig
from exo4_sim import Plant, PlantPerturbation

RIG = load_rig()
WINDOW = 2000            # periods followed after the enable (the graph test's)
F_RISE_MAX = 20.0        # N, the graph test's bound
DI_R_MAX = 1.0           # V per period, the graph test's bound
MAX_WAIT = 8000          # periods after the stop's end without an enable: give up


class _GraphChain(DriverChain):
    """DriverChain whose support stops reach a tripped supervisor too (module docstring)."""

    def _protective(self, trip: Trip) -> None:
        self.supervisor.protective_stop(trip.name, trip.value, detail=trip.detail)
        self._record(self.supervisor.trip)


def run(k_at: int, periods: int, *, enable: bool = True, until: int = 0) -> dict[str, Any]:
    """One stop at k_at for `periods`; enable=False: never enable, run to sample `until`."""
    model = ExoModel(RIG)
    plant = Plant(RIG, trial=make_trial("kuka", model=model), k_s_la=np.full(3, 1245.0),
                  perturbation=PlantPerturbation.default(), seed=0, noise=True)
    pl = RIG.planner
    planner = Planner(ExoModel(RIG), PlannerParams.from_rig(RIG), t_s=RIG.t_s,
                      restart_time=pl.restart_time, soft_start_mass=pl.soft_start_mass,
                      soft_start_time=pl.soft_start_time)
    loop = CurrentLoop(RIG.drives, CurrentLoopParams.from_rig(RIG), t_s=RIG.t_s,
                       soft_start_time=pl.soft_start_time)
    chain = _GraphChain(RIG)
    sup = chain.supervisor
    raw = plant.reset(hold=True)
    q_r = np.zeros(4)
    f, i_r = [], []
    k_on, trip_after, refusals = -1, "", 0
    n = until if not enable else k_at + periods + MAX_WAIT + WINDOW
    k = 0
    while k < n:
        s = chain.sense(raw.t, raw.encoder_counts, raw.torque_v, raw.support_v)
        if k == 0:
            planner.reset(s.q, s.dq)
            loop.reset(s.q, model.gravity_torque(s.q))
            q_r = s.q.copy()
        if k == k_at:
            sup.emergency_stop("sweep", True, hold=False)
        if enable and k_on < 0 and k >= k_at + periods:
            if sup.enable()[0]:
                k_on, n = k, k + WINDOW
                planner.reset(s.q, s.dq, soft=True)
                loop.reset(s.q, model.gravity_torque(s.q), soft=True)
                q_r = s.q.copy()
            else:
                refusals += 1
        cmd = loop.step(s.tau_L, s.dq, q_r, s.q)
        out = chain.command(cmd)
        q_r = planner.step(s.q, s.dq, s.f_e_ua, s.f_e_la).q_r
        plant.drive_enabled = sup.enabled
        f.append(max(float(np.linalg.norm(s.f_e_ua)), float(np.linalg.norm(s.f_e_la))))
        i_r.append(np.array(out, dtype=np.float64))
        if k_on >= 0 and not sup.enabled and not trip_after:
            trip_after = f"{k - k_on} periods after: {sup.trip.describe() if sup.trip else ''}"
        raw = plant.step(out)
        k += 1
    return {"k_on": k_on, "refusals": refusals, "f": np.array(f), "i_r": np.array(i_r),
            "trip_after": trip_after}


def case(args: tuple[int, int]) -> dict[str, Any]:
    """The figures of one stop, with its drives-off counterfactual."""
    k_at, periods = args
    on = run(k_at, periods)
    k = on["k_on"]
    if k < 0:
        return {"k_at": k_at, "periods": periods, "enabled": False}
    off = run(k_at, periods, enable=False, until=k + WINDOW)
    f_on, f_off = on["f"][k:k + WINDOW], off["f"][k:k + WINDOW]
    end = len(f_on) if not on["trip_after"] else int(on["trip_after"].split()[0])
    step = float(np.abs(np.diff(on["i_r"][k:k + max(end, 1)], axis=0)).max(initial=0.0))
    fig = {"k_at": k_at, "periods": periods, "enabled": True,
           "waited": k - k_at, "refusals": on["refusals"],
           "f_at_enable": float(f_on[:3].max()), "f_max_on": float(f_on.max()),
           "f_max_off": float(f_off.max()), "f_mean_on": float(f_on.mean()),
           "f_mean_off": float(f_off.mean()),
           "f_max_on_after_100": float(f_on[100:].max()) if len(f_on) > 100 else None,
           "max_step": step, "stopped_again": on["trip_after"]}
    fig["within_bounds"] = bool(not fig["stopped_again"] and step <= DI_R_MAX
                                and fig["f_max_on"] <= fig["f_at_enable"] + F_RISE_MAX)
    return fig


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--stops", type=int, default=10, help="stop samples per length (10)")
    p.add_argument("--lengths", type=int, nargs="+", default=[200, 2000],
                   help="stop lengths in periods (200 2000)")
    p.add_argument("--at", type=int, nargs="+", default=[],
                   help="stop at these samples instead (e.g. test_reenable_graph's CASES)")
    p.add_argument("--jobs", type=int, default=2, help="processes (2)")
    a = p.parse_args(argv)
    if a.stops < 1 or a.jobs < 1 or min(a.lengths) < 1 or min(a.at, default=1) < 1:
        p.error("--stops, --jobs, --lengths and --at must be >= 1")
    out = new_run_dir("reenable_sweep")
    at = a.at or [6000 + 173 * i for i in range(a.stops)]
    jobs = [(k, n) for n in a.lengths for k in at]
    print(f"reenable_sweep: {len(jobs)} stops x 2 runs -> {out}", flush=True)
    figs = []
    with Pool(a.jobs) as pool:
        for j, fig in enumerate(pool.imap(case, jobs), 1):
            figs.append(fig)
            print(f"  [{j}/{len(jobs)}] {json.dumps(fig)}", flush=True)
    done = [g for g in figs if g["enabled"]]
    ok = sum(g["within_bounds"] for g in done)
    lower = sum(g["f_max_on"] < g["f_max_off"] for g in done)
    summary = {"benchmark": "reenable_sweep", "command": sys.argv, "cases": figs,
               "within_bounds": ok, "enabled": len(done), "total": len(figs),
               "peak_lower_than_drives_off": lower, "machine": machine_state()}
    write_json(out / "summary.json", summary)
    print(f"within the graph test's bounds: {ok} of {len(done)} enabled ({len(figs)} stops); "
          f"peak force lower than with the drives left off: {lower} of {len(done)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
