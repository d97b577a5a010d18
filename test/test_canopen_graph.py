"""Layer 3: the KUKA trial over the virtual CAN bus, against the topic backend's run.

The graph of test_graph_lockstep with `plant` and `drive_io` replaced by one `can_rig`
process (exo4_sim.can_rig.runner): drive_io with the canopen backend in lockstep, the
simulated CiA 402 drives and CiA 401 module around the same plant; support_sensing,
planner, current_loop and trial_recorder as separate processes on an isolated ROS domain.
The SYNC paces the plant, so the run is in lockstep and counted in periods.

It is compared with exo4_sim.experiments.closed_loop.ClosedLoop with the same trial, seed
and parameters, which test_graph_lockstep shows equal to the topic backend's graph
(within 1e-9, bit-identical in practice).  What the bus adds is quantisation: the target
torque in 1/1000 of rated torque (i_r in steps of 1/250 V = 4 mV), the torque-sensor
inputs in 1 mV, the force inputs in 10 V / 32768; and the CiA 402 enable sequence, which
keeps the plant's amplifiers off for the first 2 steps (shutdown, switch on, enable
operation act on SYNC 1..3).  The tolerances below bound what these do to the closed loop
over the trial.  Measured (2026-12-17, deterministic: lockstep): max |dq| 0.057 rad/s at
tick 8 and |tau_L| 23.8 Nm at tick 2 (the start transient), from tick 100 on q 0.45 mrad,
tau_L 2.4 Nm, forces 0.64 N, i_r 1.35 V (one tick; rms 0.29 V: the DOB inverts the drive
model, a differentiator, and lifts the 1 mV / 4 mV quantisation), x_hat_h_la 0.45 mm.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from exo4_sim.bringup import NodeSpec, SimGraph, TrialOptions, package_share, sim_graph
from exo4_sim.experiments.closed_loop import Recording
from testkit.bags import bag_signals, read_bag
from testkit.lockstep import DURATION, K_S_LA, SEED, compare, in_process_run, start_trial

from exo4_description import topics

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.timeout(300)]

NS = "/exo4"
# Tolerances: graph over CAN vs the topic backend's (in-process) run, per tick, the worst
# component.  TOL over the whole trial (the start transient included: the amplifiers off
# for 2 steps while the arm hangs on them), LATE_TOL from tick SETTLE on, RMS_TOL the root
# mean square over the trial.  Measured values are printed; the bounds are about 2-3x them.
SETTLE = 100
TOL = {"q": 2e-3,            # rad
       "x_hat_h_la": 2e-3,   # m
       "f_e_la": 2.0,        # N (the protective stop is at 160 N)
       "f_e_ua": 2.0,        # N
       "tau_L": 60.0}        # Nm: tick 2, the start transient (holding torque missing)
LATE_TOL = {"q": 2e-3, "dq": 0.2, "tau_L": 5.0, "f_e_la": 2.0, "f_e_ua": 2.0,
            "i_r_cmd": 3.0, "i_r": 3.0, "x_hat_h_la": 2e-3}
RMS_TOL = {"q": 6e-4, "dq": 0.012, "tau_L": 1.5, "f_e_la": 0.45, "f_e_ua": 0.45,
           "i_r_cmd": 0.45, "i_r": 0.45, "x_hat_h_la": 3.5e-4}


def can_graph(opts: TrialOptions) -> tuple[NodeSpec, ...]:
    """sim_graph(opts) with plant + drive_io replaced by the can_rig process."""
    specs = {s.name: s for s in sim_graph(opts)}
    plant, drive_io = specs.pop("plant"), specs.pop("drive_io")
    rig = NodeSpec(
        "plant", "exo4_sim", "can_rig", params={**plant.params, **drive_io.params},
        params_files=(*plant.params_files,
                      package_share("exo4_drivers") / "config" / "drivers.yaml"),
        subscribes=(topics.JOINT_REFERENCE, topics.CURRENT_COMMAND),
        publishes=(topics.JOINT_STATES, topics.SUPPORT_RAW, topics.TRUE_HUMAN_POSITION,
                   topics.DRIVE_ENABLE, topics.DRIVE_COMMAND),
        first_output=topics.JOINT_STATES)
    return (rig, *specs.values())


@pytest.fixture(scope="module")
def can_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    base = tmp_path_factory.mktemp("canopen_graph")
    bag = base / "bag"
    opts = TrialOptions(label="kuka_can", trial="kuka", duration=DURATION, k_s_la=K_S_LA,
                        seed=SEED, noise=True, record=True, bag=bag)
    with SimGraph(can_graph(opts), run_dir=base / "logs", namespace=NS) as graph:
        start_trial(graph)
        graph.wait_done(timeout=250.0)
        status = dict(graph.plant_status())
        codes = graph.stop()
        logs = {name: child.output() for name, child in graph.children.items()}
    assert all(code == 0 for code in codes.values()), (codes, logs)
    return {"bag": bag, "status": status, "messages": read_bag(Path(bag)), "logs": logs}


def test_kuka_trial_over_can_agrees_with_the_topic_backend(can_run: dict[str, Any]) -> None:
    """Every sample of the trial crosses the bus (one joint_states per SYNC, none missing),
    no trip, and the loop's signals agree with the topic backend's run within TOL."""
    runner: Recording = in_process_run()
    msgs = can_run["messages"]
    n = runner.n
    graph = bag_signals(msgs, NS, ("q", "dq", "tau_L", "f_e_la", "f_e_ua", "i_r_cmd", "i_r",
                                   "x_hat_h_la"))
    ticks = set(graph["q"])
    assert set(range(n)) <= ticks, f"ticks missing: {sorted(set(range(n)) - ticks)[:10]}"
    assert can_run["status"]["missing_cycles"] == "0", can_run["status"]
    assert not any("drives stopped" in log for log in can_run["logs"].values())
    diffs = compare(graph, runner, n, every_tick=False)
    worst = {name: d.worst for name, d in diffs.items()}
    late = {name: d.worst_from(SETTLE) for name, d in diffs.items()}
    rms = {name: d.rms for name, d in diffs.items()}
    where = {name: d.worst_tick for name, d in diffs.items()}
    print(f"CAN graph vs topic backend (in-process) over {n} ticks: max abs {worst}, "
          f"max abs from tick {SETTLE} {late}, rms {rms}, worst tick {where}")
    assert all(worst[k] <= TOL[k] for k in TOL), (worst, TOL)
    assert all(late[k] <= LATE_TOL[k] for k in LATE_TOL), (late, LATE_TOL)
    assert all(rms[k] <= RMS_TOL[k] for k in RMS_TOL), (rms, RMS_TOL)
