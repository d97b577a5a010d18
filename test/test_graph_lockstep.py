"""Layer 3: the whole simulated graph over DDS in lockstep, against the in-process runner.

One graph run per loop layout (module fixture, `graph.LOOPS`): plant, drive_io,
support_sensing, planner, current_loop and trial_recorder as separate processes
(`separate`), or support_sensing, the planner and the current loop hosted in drive_io's
thread (`chained`, the rig's layout), on an isolated ROS domain (exo4_sim.bringup's
SimGraph), the KUKA trial for DURATION s of plant time at k_s_la = 1245 N/m, seed 0,
sensor noise on, the default plant mismatch, with rig.yaml's current-loop design (c(s)
for drive + link; with the paper's design the loop is unstable in this trial,
docs/results/current-loop-status.md).  The bag it records is then read with
rosbags and checked three ways:

1. closed loop: the lower-arm force stays under FORCE_BOUND (5 N; the protective stop is
   at 160 N) with no stop, and x_hat_h_la follows the KUKA circle within
   CIRCLE_TOL once the ramp is over;
2. the graph equals exo4_sim.experiments.closed_loop.ClosedLoop run in one process with
   the same trial, seed and parameters (separate: the current loop answers sample k with
   the planner's reference of k-1; chained: with that of k, `same_tick_reference`): q,
   dq, tau_L, both forces, i_r and the planner's q_r agree within GRAPH_TOL = 1e-9
   (float64 crosses CDR exactly, and both take the sample interval from integer
   nanosecond stamps; measured: bit-identical over the whole run), the current loop's
   own i_r within I_R_CMD_TOL = 1e-6 V (see there);
3. the two layouts' bags differ only by that one period of reference age: within
   LAYOUT_Q_TOL, LAYOUT_F_TOL and LAYOUT_I_TOL of each other (measured in the test);
4. the bag round-trips: every loop topic is there with exactly one message per lockstep
   sample (the count the plant reports; the two forces: the count support_sensing
   reports, samples converted less those its sensor checks withheld), with the trial
   metadata and the parameter snapshot.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest
from exo4_description.graph import LOOPS
from exo4_description.model import ExoModel
from exo4_sim.bringup import SimGraph, TrialOptions, sim_graph
from exo4_sim.experiments.closed_loop import Recording
from exo4_sim.plant_node import make_trial
from rosbags.rosbag2 import Reader
from testkit.bags import bag_signals, read_bag
from testkit.lockstep import DURATION, K_S_LA, SEED, compare, in_process_run, start_trial
from testkit.rig import RIG

from exo4_control import Planner
from exo4_description import topics

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.timeout(240)]

FORCE_BOUND = 5.0     # N; the in-process runner peaks at ~0.5 N
                      # (docs/results/current-loop-status.md), the stop is 160
CIRCLE_TOL = 0.010    # m, distance of x_hat_h_la to the KUKA circle after the ramp
GRAPH_TOL = 1e-9      # graph vs in-process runner, absolute (rad, rad/s, Nm, N, V)
# except the current loop's raw output: its DOB inverts the drive model (G_T^-1, a
# differentiator), which lifts the 1e-16 relative sample-interval difference (drive_io:
# integer-ns stamps; DriverChain: t_k - t_k-1 of float times) to ~1e-8 V (measured
# 5.3e-8 V after the supervisor stopped the drives and the arm fell freely).
I_R_CMD_TOL = 1e-6    # V
# The two layouts differ by one period of reference age (k-1 against k), so the closed
# loops are two slightly different systems on the same noise.  Measured (2026-12-25, this
# trial): max |dq| 0.29 mrad, max |d f_h_la| 0.11 N (of 160 N allowed), i_r RMS difference
# 0.30 V on q1 (whose command is mostly the DOB's answer to sensor noise, RMS 0.43 V) and
# 0.02-0.03 V on q2-q4.  The bounds leave room for other seeds; they are not a result.
LAYOUT_Q_TOL = 1e-3       # rad, max
LAYOUT_F_TOL = 1.0        # N, max
LAYOUT_I_RMS_TOL = 0.5    # V, RMS over the run, per joint
NS = "/exo4"


_RUNS: dict[str, dict[str, Any]] = {}


def _graph_run(loop: str, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    if loop in _RUNS:
        return _RUNS[loop]
    base = tmp_path_factory.mktemp(f"graph_lockstep_{loop}")
    bag = base / "bag"
    opts = TrialOptions(label="kuka_lockstep", trial="kuka", duration=DURATION,
                        k_s_la=K_S_LA, seed=SEED, noise=True, record=True,
                        bag=bag, loop=loop)
    with SimGraph(sim_graph(opts), run_dir=base / "logs", namespace=NS) as graph:
        start_trial(graph)
        graph.wait_done(timeout=200.0)
        status = dict(graph.plant_status())
        name = "support_sensing: lower_arm"
        # A status of support_sensing sent after the end is final (no samples come).
        graph.wait(lambda: graph.status_stamp.get(name, 0.0) > graph.t_done + 0.1, 10.0,
                   "support_sensing's /diagnostics after the end of the trial")
        sensing = {k: int(graph.status[name][k]) for k in ("samples", "invalid_samples")}
        codes = graph.stop()
        logs = {name: child.output() for name, child in graph.children.items()}
    assert all(code == 0 for code in codes.values()), (codes, logs)
    _RUNS[loop] = {"bag": bag, "status": status, "messages": read_bag(bag), "logs": logs,
                   "sensing": sensing, "loop": loop}
    return _RUNS[loop]


@pytest.fixture(scope="module", params=LOOPS)
def graph_run(request: pytest.FixtureRequest,
              tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    return _graph_run(request.param, tmp_path_factory)


@pytest.fixture(scope="module")
def runner(graph_run: dict[str, Any]) -> Recording:
    return in_process_run(loop=graph_run["loop"])


def test_closed_loop_kuka_force_bounded_and_estimate_follows_the_circle(
        graph_run: dict[str, Any]) -> None:
    """Over DDS in lockstep the trial runs to the end without a stop or a lockstep
    timeout, |f_h_la| < FORCE_BOUND throughout, and x_hat_h_la stays within CIRCLE_TOL
    of the KUKA circle after the ramp."""
    status, msgs = graph_run["status"], graph_run["messages"]
    assert int(status["timeouts"]) == 0
    assert float(status["sim_time"]) == pytest.approx(DURATION)
    assert "drives stopped" not in graph_run["logs"]["drive_io"], graph_run["logs"]["drive_io"]
    assert "drive_io up: backend topic" in graph_run["logs"]["drive_io"]
    f = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z]
                  for _, m in msgs[f"{NS}/{topics.LOWER_ARM_FORCE}"]])
    f_abs = np.linalg.norm(f, axis=1)
    assert f_abs.max() < FORCE_BOUND, f"max |f_h_la| = {f_abs.max():.1f} N"
    trial = make_trial("kuka", model=ExoModel(RIG))
    circle = trial.motion
    assert circle is not None
    est = msgs[f"{NS}/{topics.HUMAN_POSITION_ESTIMATE}"]
    t_after = circle.t0 + circle.ramp  # type: ignore[attr-defined]
    dist = []
    for stamp, m in est:
        if stamp * 1e-9 < t_after:
            continue
        x = np.array([m.point.x, m.point.y, m.point.z])
        d = x - circle.centre  # type: ignore[attr-defined]
        in_plane = np.array([d @ circle.e1, d @ circle.e2])  # type: ignore[attr-defined]
        normal = d - in_plane[0] * circle.e1 - in_plane[1] * circle.e2  # type: ignore[attr-defined]
        dist.append(math.hypot(np.linalg.norm(in_plane) - circle.radius,  # type: ignore[attr-defined]
                               float(np.linalg.norm(normal))))
    assert len(dist) > 1000
    assert max(dist) < CIRCLE_TOL, f"x_hat_h_la is up to {max(dist) * 1e3:.2f} mm off the circle"


def test_graph_equals_the_in_process_runner(graph_run: dict[str, Any],
                                            runner: Recording) -> None:
    """Same trial, seed and parameters: the graph's signals equal ClosedLoop's, tick by
    tick, within GRAPH_TOL."""
    n = runner.n
    graph = bag_signals(graph_run["messages"], NS)
    # support_sensing withholds a force sample its sensor checks refuse (a saturated
    # channel); DriverChain has no such checks, so from that tick on the two are different
    # systems (the planner holds instead of using a force).  Compare up to there - the
    # whole run when no sample was withheld, which a healthy trial gives.
    missing = [min(set(range(n)) - set(ticks), default=n) for ticks in graph.values()]
    n_cmp = min(missing)
    withheld = graph_run["sensing"]["invalid_samples"]
    assert n_cmp == n or withheld > 0, f"ticks missing from the bag from {n_cmp} on"
    # A support-force stop at sample k is decided in support_sensing and reaches drive_io
    # as a protective_stop message, racing current_loop's command for the same sample: the
    # graph answers zero at k or k + 1 (test_faults_graph times it), DriverChain at k.
    # Compare up to the runner's stop, and check the graph stopped within that period.
    stopped = np.flatnonzero(~runner.drive_enabled)
    if stopped.size and stopped[0] < n_cmp:
        k_stop = int(stopped[0])
        n_cmp = k_stop
        graph_ir = graph["i_r"]
        zero_at = [k for k in (k_stop, k_stop + 1) if k in graph_ir and
                   not np.any(graph_ir[k])]
        assert zero_at, (k_stop, [graph_ir.get(k) for k in (k_stop, k_stop + 1)])
    worst = {name: d.worst for name, d in compare(graph, runner, n_cmp).items()}
    print(f"graph vs in-process runner over ticks 0..{n_cmp - 1} of {n} ({withheld} force "
          f"samples withheld by support_sensing; runner trips {runner.trips}), max abs "
          f"difference:", worst)
    assert all(v <= (I_R_CMD_TOL if k == "i_r_cmd" else GRAPH_TOL)
               for k, v in worst.items()), worst


def test_the_bag_round_trips_with_every_topic_counts_metadata_and_parameters(
        graph_run: dict[str, Any]) -> None:
    """Every loop topic has exactly one message per lockstep sample (the plant's count),
    the metadata says what was run, the snapshot holds every node's parameters."""
    msgs, status = graph_run["messages"], graph_run["status"]
    samples = int(status["samples_published"])
    assert samples == int(round(DURATION / RIG.t_s)) + 1
    # The forces: as many as support_sensing says it published (samples it converted,
    # less those its sensor checks refused); with healthy sensors, one per sample.
    sensing = graph_run["sensing"]
    forces = sensing["samples"] - sensing["invalid_samples"]
    for t in topics.LOOP_TOPICS:
        name = t if t.startswith("/") else f"{NS}/{t}"
        assert name in msgs, f"{name} missing from the bag"
        if t != topics.DIAGNOSTICS:
            n = forces if t in (topics.UPPER_ARM_FORCE, topics.LOWER_ARM_FORCE) else samples
            assert len(msgs[name]) == n, f"{name}: {len(msgs[name])} != {n}"
            stamps = [s for s, _ in msgs[name]]
            assert stamps == sorted(stamps) and len(set(stamps)) == n, name
    meta = json.loads(msgs[f"{NS}/trial/metadata"][-1][1].data)
    assert meta["stiffness"] == K_S_LA and meta["seed"] == SEED
    assert meta["trial_type"] == "kuka_circle" and meta["compensator"] == "dob_dltc"
    assert meta["impedance"] == float(RIG.planner.m_vd[0]) and "software_version" in meta
    snapshot = json.loads(msgs[f"{NS}/trial/parameters"][-1][1].data)
    nodes = snapshot["nodes"]
    for node in ("plant", "drive_io", "support_sensing", "planner", "current_loop"):
        assert f"{NS}/{node}" in nodes, sorted(nodes)
    assert nodes[f"{NS}/planner"]["k_hat_s_la"] == [K_S_LA] * 3
    assert nodes[f"{NS}/plant"]["k_s_la"] == [K_S_LA] * 3
    assert nodes[f"{NS}/current_loop"]["mode"] == "dob_dltc"
    with Reader(graph_run["bag"]) as reader:
        assert reader.message_count == sum(len(v) for v in msgs.values())


def test_the_two_layouts_differ_only_by_the_reference_age(
        tmp_path_factory: pytest.TempPathFactory) -> None:
    """The chained and the separate layout run the same trial: their bags agree tick by
    tick within the LAYOUT_* tolerances; the separate one's current loop uses the
    reference of sample k-1, the chained one's that of k, which is the only difference
    (each equals its own in-process runner, test_graph_equals_the_in_process_runner)."""
    runs = {loop: _graph_run(loop, tmp_path_factory) for loop in LOOPS}
    fields = {("q", "q max"): (LAYOUT_Q_TOL, False),
              ("f_e_la", "f_h_la max"): (LAYOUT_F_TOL, False),
              ("i_r", "i_r rms"): (LAYOUT_I_RMS_TOL, True)}
    signals = [bag_signals(runs[loop]["messages"], NS, ("q", "f_e_la", "i_r")) for loop in LOOPS]
    worst = {}
    for (signal, name), (tol, rms) in fields.items():
        a, b = (s[signal] for s in signals)
        assert a.keys() == b.keys(), f"{signal}: the layouts recorded different ticks"
        d = np.array([a[k] - b[k] for k in sorted(a)])
        diff = float(np.max(np.sqrt(np.mean(d**2, axis=0)))) if rms else float(np.abs(d).max())
        worst[name] = (diff, tol)
    print("chained vs separate, difference (value, bound):", worst)
    assert all(d <= tol for d, tol in worst.values()), worst
    assert any(d > 0 for d, _ in worst.values()), "the layouts must differ (reference age)"


STEP_DURATION = 1.2   # s: the human's 20 deg step of every joint starts at 0.5 s, 0.4 s rise


def test_the_chained_graph_equals_the_runner_through_saturation(
        tmp_path_factory: pytest.TempPathFactory) -> None:
    """The paper's 20 deg step of all four joints drives q1 into its 10 V limit: the
    chained graph (the realizable reference fed back through the chain's `limited`)
    equals ClosedLoop with the same-tick reference, which feeds the same back, within
    GRAPH_TOL up to the runner's first stop, through the saturated ticks."""
    base = tmp_path_factory.mktemp("graph_lockstep_step")
    opts = TrialOptions(label="step_all", trial="step_all", duration=STEP_DURATION,
                        k_s_la=K_S_LA, seed=SEED, noise=True, record=True, bag=base / "bag",
                        loop="chained")
    with SimGraph(sim_graph(opts), run_dir=base / "logs", namespace=NS) as graph:
        start_trial(graph)
        graph.wait_done(timeout=200.0)
        codes = graph.stop()
    assert all(code == 0 for code in codes.values()), codes
    msgs = read_bag(base / "bag")
    r = in_process_run("step_all", loop="chained", duration=STEP_DURATION)
    stopped = np.flatnonzero(~r.drive_enabled)
    n = int(stopped[0]) if stopped.size else r.n
    v_max = np.array([d.v_c_max for d in RIG.drives])
    saturated = int(np.sum(np.any(np.abs(r.i_r_cmd[:n]) >= v_max, axis=1)))
    assert saturated > 10, f"the step must saturate a joint ({saturated} ticks)"
    recorded = bag_signals(msgs, NS, ("q", "i_r", "q_r_next"))
    worst = {name: d.worst for name, d in compare(recorded, r, n).items()}
    print(f"chained graph vs runner, 20 deg step, ticks 0..{n - 1} ({saturated} saturated, "
          f"runner trips {r.trips}):", worst)
    assert all(v <= GRAPH_TOL for v in worst.values()), worst
    # The feedback is what makes them equal: a runner whose planner ignores `limited`
    # (the reference winds up while q1 is saturated) is a different system.
    r_blind = in_process_run("step_all", loop="chained", duration=STEP_DURATION,
                             planner_type=_IgnoresLimits)
    g_qr = np.array([recorded["q_r_next"][k] for k in range(n)])
    assert float(np.max(np.abs(g_qr - r_blind.q_r_next[:n]))) > 1e-6


class _IgnoresLimits(Planner):
    """The planner without its realizable reference (limited dropped)."""

    def step(self, *args: Any, limited: Any = None, **kwargs: Any) -> Any:
        return super().step(*args, **kwargs)
