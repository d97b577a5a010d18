"""Layer 3: a parameter changed at run time, over DDS, takes effect; a bad one is refused.

The lockstep graph runs the KUKA trial (recorded).  CHANGE_AFTER s into it the test
raises the planner's desired mass m_vd from 0.5 to M_VD_NEW kg (b_vd = 40 m_vd
follows), which the planner blends in over its blend_time; then it sends bad values
(negative mass, NaN, wrong length, wrong type, out of range) to the planner, the current
loop and the plant: each is refused with a reason, the value stays, and the graph keeps
running to the end of the trial.

What "takes effect" means, checked against the in-process runner (deterministic, and
equal to the graph tick for tick, test_graph_lockstep): the graph's joint_reference
leaves the unchanged run at some tick k_c; the in-process runner with the same change
applied at k_c (Planner.set_params(..., blend_time)) reproduces the graph from there to
the end within GRAPH_TOL; and, in the direction of the paper's Fig. 7 (|f_h_la| falls
as m_vd falls, so it rises with m_vd), the lower-arm force over the last part of the
run is larger than without the change.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from exo4_description.model import ExoModel
from exo4_sim.bringup import SimGraph, TrialOptions, sim_graph
from exo4_sim.experiments.closed_loop import ClosedLoop, Recording
from exo4_sim.experiments.driver_chain import DriverChain
from exo4_sim.plant_node import make_trial
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from testkit.lockstep import start_trial
from testkit.rig import RIG

from exo4_control import CurrentLoop, CurrentLoopParams, Planner, PlannerParams
from exo4_description import topics
from exo4_sim import Plant, PlantPerturbation

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.timeout(240)]

DURATION = 3.0        # s plant time
CHANGE_AFTER = 0.02   # s plant time before the test changes m_vd (then sends bad values)
M_VD_NEW = 2.0        # kg
BLEND = 0.5           # s, control.yaml blend_time
GRAPH_TOL = 1e-9
NS = "/exo4"
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def bag_series(bag: Path) -> dict[str, dict[int, np.ndarray]]:
    """joint_reference q_r and lower-arm force by tick."""
    t_s_ns = int(round(RIG.t_s * 1e9))
    out: dict[str, dict[int, np.ndarray]] = {"q_r": {}, "f_e_la": {}}
    wanted = {f"{NS}/{topics.JOINT_REFERENCE}": "q_r", f"{NS}/{topics.LOWER_ARM_FORCE}": "f_e_la"}
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic in wanted]
        for conn, _, raw in reader.messages(connections=conns):
            msg = TYPESTORE.deserialize_cdr(raw, conn.msgtype)
            k = (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec) // t_s_ns
            if wanted[conn.topic] == "q_r":
                out["q_r"][k] = np.array(msg.points[0].positions)
            else:
                f = msg.wrench.force
                out["f_e_la"][k] = np.array([f.x, f.y, f.z])
    return out


class ChangingPlanner:
    """A Planner that gets `set_params(new, blend_time)` before its step `k_c`."""

    def __init__(self, planner: Planner, k_c: int | None, new: PlannerParams) -> None:
        self.planner, self.k_c, self.new, self.k = planner, k_c, new, 0

    def reset(self, q: Any, dq: Any) -> None:
        self.planner.reset(q, dq)

    def step(self, q: Any, dq: Any, f_e_ua: Any, f_e_la: Any, *, limited: Any = None) -> Any:
        if self.k == self.k_c:
            self.planner.set_params(self.new, blend_time=BLEND)
        self.k += 1
        return self.planner.step(q, dq, f_e_ua, f_e_la, limited=limited)


def runner(k_c: int | None) -> Recording:
    """The in-process closed loop, with the m_vd change before tick k_c (None: never)."""
    model = ExoModel(RIG)
    plant = Plant(RIG, trial=make_trial("kuka", model=model), k_s_la=RIG.lower_arm.k_s,
                  k_s_ua=RIG.upper_arm.k_s, perturbation=PlantPerturbation.default(), seed=0,
                  noise=True)
    params = PlannerParams.from_rig(RIG)
    new = PlannerParams.from_rig(RIG, m_vd=[M_VD_NEW] * 3,
                                 b_vd=[RIG.planner.b_vd_per_m_vd * M_VD_NEW] * 3)
    planner = ChangingPlanner(Planner(ExoModel(RIG), params, t_s=RIG.t_s,
                                      restart_time=RIG.planner.restart_time), k_c, new)
    loop = CurrentLoop(RIG.drives, CurrentLoopParams.from_rig(RIG), t_s=RIG.t_s)
    return ClosedLoop(plant, planner, loop, DriverChain(RIG)).run(DURATION)


@pytest.fixture(scope="module")
def changed_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    base = tmp_path_factory.mktemp("graph_params")
    bag = base / "bag"
    opts = TrialOptions(label="params", trial="kuka", duration=DURATION, record=True, bag=bag,
                        extra={"plant": {"lockstep_timeout": 5.0}})
    refused: dict[str, tuple[bool, str]] = {}
    with SimGraph(sim_graph(opts), run_dir=base / "logs", namespace=NS) as graph:
        start_trial(graph)
        graph.wait(lambda: float(graph.plant_status().get("sim_time", 0)) >= CHANGE_AFTER,
                   120.0, f"the plant to reach t = {CHANGE_AFTER} s")
        [accepted] = graph.set_parameters("planner", {"m_vd": [M_VD_NEW] * 3})
        for node, name, value in (
                ("planner", "m_vd", [-0.5, 0.5, 0.5]), ("planner", "m_vd", [float("nan")] * 3),
                ("planner", "m_vd", [1.0, 1.0]), ("planner", "m_vd", "heavy"),
                ("planner", "k_hat_s_la", [0.0, 1245.0, 1245.0]),
                ("current_loop", "omega_c", 1.0e5), ("current_loop", "mode", "pid"),
                ("plant", "k_s_la", [-1.0, 1245.0, 1245.0])):
            [result] = graph.set_parameters(node, {name: value})
            refused[f"{node}.{name}={value!r}"] = result
        kept = {"m_vd": graph.get_parameters("planner", ["m_vd"])["m_vd"],
                "k_s_la": graph.get_parameters("plant", ["k_s_la"])["k_s_la"],
                "omega_c": graph.get_parameters("current_loop", ["omega_c"])["omega_c"]}
        t_refused = float(graph.plant_status().get("sim_time", 0))
        graph.wait_done(timeout=200.0)
        name = "support_sensing: lower_arm"
        graph.wait(lambda: graph.status_stamp.get(name, 0.0) > graph.t_done + 0.1, 10.0,
                   "support_sensing's /diagnostics after the end of the trial")
        withheld = int(graph.status[name]["invalid_samples"])
        status = dict(graph.plant_status())
        codes = graph.stop()
        logs = {n: c.tail(80) for n, c in graph.children.items() if codes.get(n) != 0}
    assert all(code == 0 for code in codes.values()), (codes, logs)
    return {"bag": bag, "refused": refused, "kept": kept, "accepted": accepted,
            "status": status, "t_refused": t_refused, "series": bag_series(bag),
            "withheld": withheld}


def test_bad_values_are_refused_with_a_reason_and_the_graph_keeps_running(
        changed_run: dict[str, Any]) -> None:
    for what, (ok, reason) in changed_run["refused"].items():
        assert not ok, f"{what} was accepted"
        assert reason, f"{what} was refused without a reason"
    kept = changed_run["kept"]
    assert list(kept["m_vd"]) == [M_VD_NEW] * 3          # the good change, not a bad one
    assert list(kept["k_s_la"]) == [float(v) for v in RIG.lower_arm.k_s]
    assert kept["omega_c"] == RIG.current_loop.omega_c
    ok, reason = changed_run["accepted"]
    assert ok, reason
    status = changed_run["status"]
    assert float(status["sim_time"]) == pytest.approx(DURATION)
    assert DURATION > changed_run["t_refused"]
    assert int(status["timeouts"]) == 0


def test_a_heavier_impedance_takes_effect_exactly_as_in_process(
        changed_run: dict[str, Any]) -> None:
    series = changed_run["series"]
    base = runner(None)
    n = base.n
    # Comparable up to the first force sample support_sensing withheld (the planner holds
    # there, the runner's DriverChain passes the value on; test_graph_lockstep).
    n_cmp = min(set(range(n)) - set(series["f_e_la"]), default=n)
    assert n_cmp == n or changed_run["withheld"] > 0
    q_r = np.array([series["q_r"][k] for k in range(n_cmp)])
    diff = np.max(np.abs(q_r - base.q_r_next[:n_cmp]), axis=1)
    moved = np.flatnonzero(diff > GRAPH_TOL)
    assert moved.size, (f"no effect of the m_vd change within the comparable ticks "
                        f"0..{n_cmp - 1}")
    k_c = int(moved[0])
    assert k_c * RIG.t_s >= CHANGE_AFTER - RIG.t_s
    changed = runner(k_c)
    # A support-force stop reaches drive_io as a message racing the command of the same
    # sample (answered with zero at k or k + 1; test_graph_lockstep): compare up to the
    # runner's first stop.
    stopped = np.flatnonzero(~changed.drive_enabled)
    if stopped.size and stopped[0] < n_cmp:
        n_cmp = int(stopped[0])
    assert n_cmp > k_c + 100, (n_cmp, k_c)      # >= 0.1 s of the blend is compared
    err = float(np.max(np.abs(q_r[:n_cmp] - changed.q_r_next[:n_cmp])))
    print(f"m_vd change at tick {k_c} (t = {k_c * RIG.t_s:.3f} s); graph vs in-process "
          f"with the change there, ticks 0..{n_cmp - 1}: max |q_r| difference {err:.3g} rad")
    assert err <= GRAPH_TOL


def test_a_heavier_impedance_raises_the_force(changed_run: dict[str, Any]) -> None:
    """Fig. 7's direction: after the blend, and while the drives of both runs are still
    running, a heavier desired impedance gives larger lower-arm forces than the
    unchanged run.  The changed run's forces come from the in-process runner with the
    change at the graph's tick, which the test above shows to be the graph's run."""
    series = changed_run["series"]
    base = runner(None)
    n = base.n
    k_ref = sorted(k for k in series["q_r"] if k < n)
    q_r = np.array([series["q_r"][k] for k in k_ref])
    k_c = k_ref[int(np.flatnonzero(np.max(np.abs(q_r - base.q_r_next[k_ref]), axis=1)
                                   > GRAPH_TOL)[0])]
    changed = runner(k_c)
    stops = [int(np.flatnonzero(~r.drive_enabled)[0]) for r in (base, changed)
             if not r.drive_enabled.all()]
    window = slice(k_c + int(BLEND / RIG.t_s), min(stops, default=n))
    assert window.start < window.stop, (f"no window: the m_vd change at tick {k_c} blends "
                                        f"until {window.start}, the drives stopped at "
                                        f"{stops}")
    rms_new = float(np.sqrt(np.mean(np.sum(changed.f_e_la[window] ** 2, axis=1))))
    rms_old = float(np.sqrt(np.mean(np.sum(base.f_e_la[window] ** 2, axis=1))))
    print(f"|f_h_la| RMS after the change: {rms_new:.3f} N with m_vd = {M_VD_NEW} kg, "
          f"{rms_old:.3f} N without")
    assert rms_new > rms_old
