"""Layer 1 tests of the experiment runner: the closed loop's tick order, determinism, the
results folder, the sweep and the command line (exo4_sim.experiments)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from exo4_control.current_loop import CurrentLoop
from exo4_control.params import CurrentLoopParams
from exo4_description.model import ExoModel
from exo4_sim.experiments import (
    ClosedLoop,
    DriverChain,
    ExperimentError,
    JointReferencePlayer,
    ResultsExistError,
    RunSpec,
    SineMotion,
    apparent_impedance,
    circle_joint_reference,
    cli,
    execute,
    fit_fundamental,
    ideal_impedance,
    results_dir,
    run_specs,
    series_with_support,
)
from exo4_sim.experiments.driver_chain import DriverSettings
from exo4_sim.trials import task_circle_trial
from testkit.rig import RIG

from exo4_sim import Plant, PlantPerturbation, idle_trial, step_trial

MODEL = ExoModel(RIG)


class _SpyPlanner:
    """Records every call; answers with a reference that moves a little each tick."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, tuple[np.ndarray, ...]]] = []
        self.outputs: list[np.ndarray] = []
        self.limited: list[np.ndarray | None] = []

    def reset(self, q, dq):  # type: ignore[no-untyped-def]
        self.calls.append(("reset", (np.array(q), np.array(dq))))
        self.q0 = np.array(q)

    def step(self, q, dq, f_e_ua, f_e_la, *, limited=None):  # type: ignore[no-untyped-def]
        self.calls.append(("step", (np.array(q), np.array(dq), np.array(f_e_ua),
                                    np.array(f_e_la))))
        self.limited.append(None if limited is None else np.array(limited))
        k = len(self.outputs)
        out = type("Out", (), {})()
        out.q_r = self.q0 + 1e-4 * (k + 1)
        out.x_hat_h_la = np.full(3, float(k))
        out.valid = True
        self.outputs.append(out.q_r.copy())
        return out


class _SpyLoop:
    """A current loop that records its inputs and commands a fixed pattern (V)."""

    def __init__(self, pattern: list[np.ndarray]) -> None:
        self.pattern = pattern
        self.calls: list[tuple[str, tuple[np.ndarray, ...]]] = []
        self.saturated = np.zeros(4, dtype=bool)

    def reset(self, q, tau_hold=None):  # type: ignore[no-untyped-def]
        self.calls.append(("reset", (np.array(q),)))

    def step(self, tau_L, dq, q_r, q):  # type: ignore[no-untyped-def]
        self.calls.append(("step", (np.array(tau_L), np.array(dq), np.array(q_r),
                                    np.array(q))))
        return self.pattern[(len(self.calls) - 2) % len(self.pattern)].copy()


def _plant(**kw: object) -> Plant:
    trial = idle_trial(model=MODEL, attach_ua=True, attach_la=True, duration=1.0)
    return Plant(RIG, trial=trial, **kw)  # type: ignore[arg-type]


@pytest.mark.slow
def test_tick_order_matches_the_graph() -> None:
    """Tick k: the current loop gets the joint state at t_k and the planner's q_r of tick
    k-1 (the first measured q at k = 0); both are reset from the first measured state
    before anything steps; the planner gets the state and forces at t_k; the plant gets
    the supervised (10 V-saturated) command of tick k."""
    n = 12
    pattern = [np.array([0.5, -0.5, 0.2, 0.1]), np.array([25.0, -30.0, 0.0, 3.0])]
    planner, loop = _SpyPlanner(), _SpyLoop(pattern)
    plant = _plant()
    rec = ClosedLoop(plant, planner, loop, DriverChain(RIG)).run(n * RIG.t_s)
    assert rec.n == n
    np.testing.assert_allclose(rec.t, np.arange(n) * RIG.t_s, rtol=0, atol=1e-12)
    # resets first, from the first measured state
    assert planner.calls[0][0] == "reset" and loop.calls[0][0] == "reset"
    np.testing.assert_array_equal(planner.calls[0][1][0], rec.q[0])
    np.testing.assert_array_equal(planner.calls[0][1][1], rec.dq[0])
    np.testing.assert_array_equal(loop.calls[0][1][0], rec.q[0])
    steps = [c[1] for c in loop.calls[1:]]
    psteps = [c[1] for c in planner.calls[1:]]
    assert len(steps) == len(psteps) == n
    for k in range(n):
        tau_L, dq, q_r, q = steps[k]
        np.testing.assert_array_equal(tau_L, rec.tau_L[k])
        np.testing.assert_array_equal(dq, rec.dq[k])
        np.testing.assert_array_equal(q, rec.q[k])
        expected_ref = rec.q[0] if k == 0 else planner.outputs[k - 1]
        np.testing.assert_array_equal(q_r, expected_ref)
        np.testing.assert_array_equal(rec.q_r[k], expected_ref)
        pq, pdq, pfua, pfla = psteps[k]
        np.testing.assert_array_equal(pq, rec.q[k])
        np.testing.assert_array_equal(pdq, rec.dq[k])
        np.testing.assert_array_equal(pfua, rec.f_e_ua[k])
        np.testing.assert_array_equal(pfla, rec.f_e_la[k])
        np.testing.assert_array_equal(rec.q_r_next[k], planner.outputs[k])
        np.testing.assert_array_equal(rec.i_r_cmd[k], pattern[k % 2])
        np.testing.assert_array_equal(rec.i_r[k], np.clip(pattern[k % 2], -10.0, 10.0))
    # The plant's truth at t_{k+1} reports the set value applied over [t_k, t_k+1].
    plant2 = _plant()
    plant2.reset()
    for k in range(3):
        sample = plant2.step(rec.i_r[k])
        np.testing.assert_array_equal(sample.truth.i_r, rec.i_r[k])
        np.testing.assert_array_equal(sample.truth.q, rec.q_true[k + 1])


def test_drivers_convert_the_raw_samples() -> None:
    """The recorded q, tau_L and forces are the drivers' conversions of the plant's raw
    signals: within one encoder count of the truth, tau_L and f within the sensor
    perturbation (nominal plant: exact up to the 1 mV-scale numerics)."""
    plant = _plant(perturbation=PlantPerturbation.nominal())
    cl = CurrentLoop(RIG.drives, CurrentLoopParams.from_rig(RIG, mode="sltc"), t_s=RIG.t_s)
    player = JointReferencePlayer(
        circle_joint_reference(MODEL, task_circle_trial(model=MODEL), 50, RIG.t_s))
    rec = ClosedLoop(plant, player, cl, DriverChain(RIG)).run(0.05, hold=True)
    step = 1.0 / RIG.joints.counts_per_rad
    assert np.all(rec.q_true - rec.q >= -1e-12)
    assert np.all(rec.q_true - rec.q <= step + 1e-12)
    np.testing.assert_allclose(rec.tau_L, rec.tau_L_true, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(rec.f_e_la, axis=1),
                               np.linalg.norm(rec.f_la, axis=1), atol=1e-9)


def test_one_run_per_loop_and_bad_duration() -> None:
    """A ClosedLoop runs once; a non-positive duration is refused."""
    loop = ClosedLoop(_plant(), _SpyPlanner(), _SpyLoop([np.zeros(4)]), DriverChain(RIG))
    with pytest.raises(ExperimentError, match="duration"):
        loop.run(0.0)
    loop2 = ClosedLoop(_plant(), _SpyPlanner(), _SpyLoop([np.zeros(4)]), DriverChain(RIG))
    loop2.run(0.003)
    with pytest.raises(ExperimentError, match="one run"):
        loop2.run(0.003)


def test_planner_runs_every_nth_tick_and_the_loop_keeps_its_newest_reference() -> None:
    """planner_every = 4: the planner steps at ticks 0, 4, 8 (with that tick's state) and
    the current loop uses its newest output from the next tick on; a planner_every that
    is not a positive integer, or a joint_t_s that does not divide t_s, is refused."""
    planner, loop = _SpyPlanner(), _SpyLoop([np.zeros(4)])
    rec = ClosedLoop(_plant(), planner, loop, DriverChain(RIG), planner_every=4).run(0.010)
    steps = [c for c in planner.calls if c[0] == "step"]
    assert len(steps) == 3                                   # ticks 0, 4, 8 of 0..9
    for k in range(1, rec.n):
        expected = planner.outputs[(k - 1) // 4]
        np.testing.assert_array_equal(rec.q_r[k], expected)
    np.testing.assert_array_equal(steps[1][1][0], rec.q[4])
    with pytest.raises(ExperimentError, match="planner_every"):
        ClosedLoop(_plant(), planner, loop, DriverChain(RIG), planner_every=0)
    with pytest.raises(ExperimentError, match="divide"):
        RunSpec(kind="kuka", joint_t_s=3e-4).planner_every(RIG.t_s)
    assert RunSpec(kind="kuka", joint_t_s=RIG.joint_loop.t_s).planner_every(RIG.t_s) == 10
    rest = execute(RunSpec(kind="kuka", duration=0.02, supervise=False)).summary
    assert rest["x_hat_err_rms"] is None    # ended before the circle starts: at rest only


def test_command_delay_applies_the_command_of_an_earlier_tick() -> None:
    """command_delay = 2: the plant applies at tick k the supervised command of tick k - 2
    (the first one until there is one that old), as a free-running graph whose commands
    arrive two samples late; a negative or non-integer delay is refused."""
    pattern = [np.array([0.1, 0.2, 0.3, 0.4]) * (j + 1) for j in range(5)]
    rec = ClosedLoop(_plant(), _SpyPlanner(), _SpyLoop(pattern), DriverChain(RIG),
                     command_delay=2).run(0.008)
    for k in range(rec.n):
        np.testing.assert_array_equal(rec.i_r[k], rec.i_r_cmd[max(k - 2, 0)])
    assert not np.array_equal(rec.i_r[3], rec.i_r_cmd[3])
    for bad in (-1, 1.5):
        with pytest.raises(ExperimentError, match="command_delay"):
            ClosedLoop(_plant(), _SpyPlanner(), _SpyLoop(pattern), DriverChain(RIG),
                       command_delay=bad)  # type: ignore[arg-type]


def test_supervisor_trip_disables_the_plant() -> None:
    """A command the supervisor refuses (non-finite) trips it; the drive-enable line goes
    to the plant and every later command is zero."""
    pattern = [np.zeros(4), np.zeros(4), np.array([np.nan, 0.0, 0.0, 0.0])]
    plant = _plant()
    loop = ClosedLoop(plant, _SpyPlanner(), _SpyLoop(pattern), DriverChain(RIG))
    rec = loop.run(0.01)
    assert rec.drive_enabled[:2].all() and not rec.drive_enabled[2:].any()
    assert np.all(rec.i_r[2:] == 0.0)
    assert not plant.drive_enabled
    assert rec.trips and rec.trips[0].startswith("non_finite_command")


def test_same_seed_bit_identical_and_seed_matters() -> None:
    """The same spec (noise on) gives a bit-identical run; another seed gives another."""
    spec = RunSpec(kind="kuka", turns=0.02, ramp=0.1, t_start=0.05, noise=True, mode="sltc",
                   seed=7)
    a, b = execute(spec), execute(spec)
    c = execute(RunSpec(**{**spec.__dict__, "seed": 8}))
    assert a.summary == b.summary
    for key in a.series:
        np.testing.assert_array_equal(a.series[key], b.series[key])
        assert a.series[key].tobytes() == b.series[key].tobytes()
    for key in a.traces:
        assert a.traces[key].tobytes() == b.traces[key].tobytes()
    assert a.series["f_la_meas"].tobytes() != c.series["f_la_meas"].tobytes()


@pytest.mark.slow
def test_sweep_is_the_same_with_two_jobs() -> None:
    """run_specs gives the same numbers in a 2-process pool as in this process, and runs a
    duplicated spec once."""
    specs = [RunSpec(kind="step", step_joint=3, duration=0.5, t_step=0.02, mode="sltc",
                     k_s_la=k, supervise=False) for k in (312.0, 1245.0)]
    serial = run_specs(specs + specs[:1], jobs=1, progress=False)
    parallel = run_specs(specs, jobs=2, progress=False)
    assert set(serial) == set(parallel) == set(specs)
    for spec in specs:
        assert serial[spec].summary == parallel[spec].summary
        assert serial[spec].traces["f_la"].tobytes() == parallel[spec].traces["f_la"].tobytes()


def test_results_folder_is_never_overwritten(tmp_path, monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    """--out of an existing folder is refused (exit 2, contents untouched); default names
    get a numbered suffix instead of reusing a folder."""
    existing = tmp_path / "old"
    existing.mkdir()
    (existing / "keep.txt").write_text("data")
    with pytest.raises(ResultsExistError, match="exists already"):
        results_dir("fig7", out=existing)
    assert cli.main(["fig7", "--quick", "--out", str(existing)]) == 2
    assert "never overwrites" in capsys.readouterr().err
    assert sorted(p.name for p in existing.iterdir()) == ["keep.txt"]
    assert (existing / "keep.txt").read_text() == "data"
    monkeypatch.setattr("time.strftime", lambda fmt: "20240101-000000")
    first = results_dir("fig7", root=tmp_path)
    second = results_dir("fig7", root=tmp_path)
    assert first != second and first.exists() and second.exists()
    assert second.name == "fig7-20240101-000000-2"


def test_cli_writes_plots_numbers_and_progress(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """A quick impedance run writes PNG, JSON, CSV and summary.json, prints a progress
    line per run (stderr) and the summary table (stdout)."""
    out = tmp_path / "imp"
    assert cli.main(["impedance", "--quick", "--out", str(out), "--jobs", "1",
                     "--mode", "sltc", "--results-root", str(tmp_path)]) == 0
    captured = capsys.readouterr()
    assert captured.err.count("ETA") == 2
    assert "apparent impedance" in captured.out
    names = sorted(p.name for p in out.iterdir())
    assert "impedance.json" in names and "impedance.csv" in names
    assert "summary.json" in names and any(n.endswith(".png") for n in names)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == 2 and summary["wall_time_s"] > 0
    data = json.loads((out / "impedance.json").read_text())
    z = data["by_k_s_la"]["1245"]
    assert len(z["frequency_hz"]) == 2


def test_cli_refuses_bad_overrides(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """Overrides of per-run parameters and malformed NAME=VALUE are refused (exit 2)."""
    assert cli.main(["fig7", "--quick", "--out", str(tmp_path / "a"),
                     "--planner", "m_vd=2"]) == 2
    assert "set per run" in capsys.readouterr().err
    assert cli.main(["fig7", "--quick", "--out", str(tmp_path / "b"),
                     "--current-loop", "omega_c"]) == 2
    assert cli.main(["fig7", "--quick", "--out", str(tmp_path / "c"),
                     "--step-deg", "0"]) == 2
    assert "--step-deg" in capsys.readouterr().err
    assert not any((tmp_path / n).exists() for n in "abc")


def test_circle_reference_is_exact_and_starts_at_the_pose() -> None:
    """The IK table of the Fig. 17 circle hits the circle to 1 um and starts at q_start."""
    trial = task_circle_trial(model=MODEL)
    ref = circle_joint_reference(MODEL, trial, 3000, RIG.t_s)
    np.testing.assert_allclose(ref.q_r[0], trial.q_start, atol=1e-9)
    assert ref.err.max() < 1e-6
    for k in (0, 1500, 3000):
        np.testing.assert_allclose(MODEL.support_positions(ref.q_r[k])[1], ref.x_ref[k],
                                   atol=1e-6)
    player = JointReferencePlayer(ref)
    player.reset(trial.q_start, np.zeros(4))
    first = player.step(trial.q_start, np.zeros(4), np.zeros(3), np.zeros(3))
    np.testing.assert_array_equal(first.q_r, ref.q_r[1])


def test_fundamental_fit_and_impedance_formulas() -> None:
    """fit_fundamental recovers a sine's complex amplitude; apparent_impedance is -F/X;
    the series combination of eq. (29) tends to k_s for a rigid exoskeleton and exceeds
    k_s at the resonance w^2 = k_s/m (the paper's bound is not universal)."""
    t = np.arange(0, 2.0, 1e-3)
    f = 2.0
    y = 3.0 * np.cos(2 * np.pi * f * t + 0.4) + 0.7
    Y = fit_fundamental(t, y, f)
    assert abs(Y - 3.0 * np.exp(0.4j)) < 1e-9
    np.testing.assert_allclose(apparent_impedance([2.0, 0, 0], -0.01), [200.0, 0, 0])
    k_s = 1245.0
    assert abs(series_with_support(1e12, k_s) - k_s) < 1e-3
    f_res = math.sqrt(k_s / 0.5) / (2 * math.pi)
    z = series_with_support(ideal_impedance(f_res, 0.5, 20.0, 0.0), k_s)
    assert abs(z) / k_s == pytest.approx(math.sqrt(k_s**2 + (20 * 2 * math.pi * f_res)**2)
                                         / (20 * 2 * math.pi * f_res), rel=1e-9)
    assert abs(z) > 1.5 * k_s


def test_sine_motion_is_smooth_and_on_one_axis() -> None:
    """The excitation starts at rest, moves along its axis only, and its velocity is the
    derivative of its position."""
    m = SineMotion(x0=np.array([0.1, 0.2, 0.3]), axis=2, amplitude=0.004, frequency=1.5)
    assert np.array_equal(m.positions(0.0)[1], m.x0)
    for t in (0.3, 0.55, 1.7):
        x = m.positions(t)[1]
        assert x[0] == 0.1 and x[1] == 0.2
        h = 1e-6
        num = (m.positions(t + h)[1] - m.positions(t - h)[1]) / (2 * h)
        np.testing.assert_allclose(m.velocities(t)[1], num, atol=1e-7)
    with pytest.raises(ExperimentError):
        SineMotion(x0=np.zeros(3), axis=3, amplitude=0.001, frequency=1.0)


def test_driver_settings_refuse_unknown_checks() -> None:
    """Only the supervisor's named checks may be enabled."""
    with pytest.raises(ExperimentError, match="unknown"):
        DriverSettings(checks=("joint_range", "telepathy"))


def test_step_trial_spec_builds_the_papers_trial() -> None:
    """The step spec is the plant's 20 deg step of all four human joints by default."""
    from exo4_sim.experiments.runs import build_trial
    trial = build_trial(RunSpec(kind="step"), MODEL)
    ref = step_trial(None, model=MODEL)
    assert trial.name == ref.name == "step_all"
    assert trial.duration == ref.duration


def test_driver_chain_mirrors_the_nodes_checks() -> None:
    """A force channel at the +/-10 V rail (support_sensing's out-of-range check) and a
    force over the ISO/TS 15066 limit stop the drives as the graph would; with
    DriverSettings.off() neither trips (only the 10 V command saturation is left)."""
    counts = np.zeros(4, dtype=np.int64)
    torque_v = np.zeros(4)
    for volts, name in ((np.array([0, 0, 0, 10.0, 0, 0]), "sensor_out_of_range"),
                        (np.array([0, 0, 0, 8.5, 0, 0]), "lower_arm_force")):
        chain = DriverChain(RIG)
        chain.sense(0.0, counts, torque_v, np.zeros(6))
        assert chain.enabled
        chain.sense(0.001, counts, torque_v, volts)
        assert not chain.enabled and chain.trips[0].name == name
        np.testing.assert_array_equal(chain.command(np.ones(4)), np.zeros(4))
        quiet = DriverChain(RIG, DriverSettings.off())
        quiet.sense(0.0, counts, torque_v, np.zeros(6))
        quiet.sense(0.001, counts, torque_v, volts)
        assert quiet.enabled and not quiet.trips
        np.testing.assert_array_equal(quiet.command(np.full(4, 12.0)), np.full(4, 10.0))


def test_the_planner_learns_which_commands_were_limited() -> None:
    """In the graph's order the planner at tick k runs after tick k's command: its
    `limited` is sign(i_r) where the supervisor's 10 V saturation changed that command
    (12 V up, -12 V down) and 0 where it passed (0.5 V, 0 V); supervision off but the
    saturation (the realizable reference)."""
    pattern = [np.array([12.0, -12.0, 0.5, 0.0])]
    planner = _SpyPlanner()
    rec = ClosedLoop(_plant(), planner, _SpyLoop(pattern),
                     DriverChain(RIG, DriverSettings.off())).run(0.004)
    np.testing.assert_array_equal(rec.i_r[1], [10.0, -10.0, 0.5, 0.0])
    assert len(planner.limited) == rec.n
    for seen in planner.limited:
        np.testing.assert_array_equal(seen, [1.0, -1.0, 0.0, 0.0])


@pytest.mark.slow
def test_fig10_reports_the_exact_following_bound_and_the_clamped_runs(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Fig. 10 under the paper profile runs each k_s_la also clamped at the rated torques
    (paper_rated) and reports, beside the law's peaks, the exact-following demand (the same
    for every run: it depends on the human's motion only) and the clamped peaks; 5 deg,
    where nothing reaches 10 V and every row is under the rated torques."""
    from exo4_sim.experiments import EXPERIMENTS, Options
    opt = Options(quick=True, step_deg=5.0)
    specs = EXPERIMENTS["fig10"].specs(opt)
    assert sorted({s.profile for s in specs}) == ["paper", "paper_rated"]
    results = run_specs(specs, jobs=1, progress=False)
    report = EXPERIMENTS["fig10"].report(results, opt, tmp_path)
    rows = {str(r[0]): r for r in report.rows}
    bound = [s.summary["tau_exact_peak"] for s in results.values()]
    assert all(b == bound[0] for b in bound)
    assert list(rows["exact following"][1:5]) == bound[0]
    clamped = [r for name, r in rows.items() if name.endswith("clamped")]
    assert len(clamped) == 2 and all(r[5] for r in clamped)
    for r in clamped:
        spec = next(s for s in specs if s.profile == "paper_rated"
                    and f"{s.k_s_la:g} clamped" == r[0])
        assert list(r[1:5]) == results[spec].summary["tau_L_peak"]
    assert (tmp_path / "fig10.png").exists()
