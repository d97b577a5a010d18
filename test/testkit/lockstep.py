"""The lockstep graph against exo4_sim.experiments.closed_loop.ClosedLoop in one process.

`in_process_run` runs ClosedLoop with the trial, seed, mismatch and parameters the
graph tests give their SimGraph; `compare` sets a bag's signals against its Recording,
tick by tick.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from exo4_description.model import ExoModel
from exo4_sim.experiments.closed_loop import ClosedLoop, Recording
from exo4_sim.experiments.driver_chain import DriverChain
from exo4_sim.plant_node import make_trial

from exo4_control import CurrentLoop, CurrentLoopParams, Planner, PlannerParams
from exo4_sim import Plant, PlantPerturbation
from testkit.rig import RIG

__all__ = ["DURATION", "K_S_LA", "SEED", "Difference", "compare", "in_process_run",
           "start_trial"]

# The graph tests' KUKA trial: the 0.5 s rest, the 1 s ramp and 2.5 s of circle.
DURATION = 4.0        # s of plant time
K_S_LA = 1245.0       # N/m
SEED = 0


def in_process_run(trial: str = "kuka", *, loop: str = "separate", duration: float = DURATION,
                   planner_type: type[Planner] = Planner) -> Recording:
    """ClosedLoop with the trial, seed, default mismatch, noise and parameters of the graph
    of layout `loop` (chained: the planner's reference of the same tick)."""
    model = ExoModel(RIG)
    plant = Plant(RIG, trial=make_trial(trial, model=model), k_s_la=[K_S_LA] * 3,
                  k_s_ua=RIG.upper_arm.k_s, perturbation=PlantPerturbation.default(),
                  seed=SEED, noise=True)
    planner: Any = planner_type(ExoModel(RIG), PlannerParams.from_rig(RIG, k_hat_s_la=[K_S_LA] * 3),
                                t_s=RIG.t_s, restart_time=RIG.planner.restart_time)
    law = CurrentLoop(RIG.drives, CurrentLoopParams.from_rig(RIG), t_s=RIG.t_s)
    return ClosedLoop(plant, planner, law, DriverChain(RIG),
                      same_tick_reference=loop == "chained").run(duration)


@dataclass(frozen=True)
class Difference:
    """One signal, graph against runner: per compared tick, the largest |difference| over
    the signal's components."""
    ticks: np.ndarray     # (m,) int, ascending
    abs: np.ndarray       # (m,) in the signal's unit

    @property
    def worst(self) -> float:
        return float(self.abs.max())

    @property
    def worst_tick(self) -> int:
        return int(self.ticks[int(np.argmax(self.abs))])

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.mean(self.abs**2)))

    def worst_from(self, tick: int) -> float:
        return float(self.abs[self.ticks >= tick].max())


def compare(graph: Mapping[str, Mapping[int, np.ndarray]], runner: Recording, n: int, *,
            every_tick: bool = True) -> dict[str, Difference]:
    """signal -> Difference over the ticks 0..n-1 (testkit.bags.bag_signals against the
    Recording's arrays of the same names).  every_tick: each of those ticks must be in the
    bag (KeyError otherwise); without, the ticks the bag holds."""
    out = {}
    for name, by_tick in graph.items():
        ticks = list(range(n)) if every_tick else sorted(k for k in by_tick if k < n)
        got = np.array([by_tick[k] for k in ticks]).reshape(len(ticks), -1)
        expected = np.asarray(getattr(runner, name))[ticks].reshape(len(ticks), -1)
        out[name] = Difference(np.asarray(ticks, dtype=np.int64),
                               np.abs(got - expected).max(axis=1))
    return out


def start_trial(graph: Any) -> None:
    """Wait for a SimGraph's nodes to connect, start its plant and wait for the first
    outputs (generous timeouts: they only end a hung test)."""
    graph.wait_connected(90.0)
    graph.start_plant(20.0)
    graph.wait_outputs(30.0)
