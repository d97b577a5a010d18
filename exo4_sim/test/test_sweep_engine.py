"""The sweep engine: the result cache, the Dask path, progress, and the design map."""

from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest
from exo4_control.impedance import min_joint_bandwidth
from exo4_sim.experiments import cli
from exo4_sim.experiments.cache import ResultCache, run_key
from exo4_sim.experiments.catalogue import Options
from exo4_sim.experiments.catalogue.design_map import (
    FEASIBLE,
    SATURATED,
    TRAVEL,
    UNSTABLE,
    MapGrid,
    _cell,
    _limits,
    bandwidth_bound,
    map_specs,
)
from exo4_sim.experiments.errors import ExperimentError, SchedulerError
from exo4_sim.experiments.runs import RunResult, RunSpec, nominal_rig
from exo4_sim.experiments.sweep import SweepStats, connect, run_specs

# Two short runs (0.3 s of the KUKA trial's start: contact registered, drives holding).
SPECS = [RunSpec(kind="kuka", k_s_la=k, duration=0.3, noise=True) for k in (312.0, 1245.0)]


def _same(a: RunResult, b: RunResult) -> None:
    assert a.spec == b.spec
    assert a.summary == b.summary
    for part in ("series", "traces"):
        da, db = getattr(a, part), getattr(b, part)
        assert da.keys() == db.keys()
        for k in da:
            np.testing.assert_array_equal(da[k], db[k])


@pytest.fixture(scope="module")
def local_results() -> dict[RunSpec, RunResult]:
    return run_specs(SPECS, jobs=1, progress=False)


def test_cache_rerun_computes_nothing_and_gives_the_same_results(tmp_path, local_results):
    """The first run stores every result; the second takes them all from the cache."""
    cache = ResultCache(tmp_path / "cache")
    first, second = SweepStats(), SweepStats()
    out = io.StringIO()
    a = run_specs(SPECS, jobs=1, stream=out, cache=cache, stats=first)
    assert (first.computed, first.cached) == (2, 0)
    text = out.getvalue()
    assert "2 runs, 0 from the cache, 2 to compute" in text
    assert "[  1/2]" in text and "[  2/2]" in text and "ETA" in text
    b = run_specs(SPECS, jobs=1, progress=False, cache=ResultCache(tmp_path / "cache"),
                  stats=second)
    assert (second.computed, second.cached) == (0, 2)
    for spec in SPECS:
        _same(a[spec], local_results[spec])
        _same(b[spec], local_results[spec])


def test_a_new_cell_is_the_only_one_computed(tmp_path):
    """Adding a spec to a cached sweep computes that spec alone (a map that resumes)."""
    cache = ResultCache(tmp_path)
    run_specs(SPECS[:1], jobs=1, progress=False, cache=cache)
    stats = SweepStats()
    run_specs(SPECS, jobs=1, progress=False, cache=cache, stats=stats)
    assert (stats.cached, stats.computed) == (1, 1)


def test_a_corrupt_entry_is_recomputed_and_reported(tmp_path, local_results):
    cache = ResultCache(tmp_path)
    run_specs(SPECS, jobs=1, progress=False, cache=cache)
    path = cache.path(SPECS[0])
    path.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])   # truncated
    flipped = cache.path(SPECS[1])
    raw = bytearray(flipped.read_bytes())
    raw[len(raw) // 2] ^= 0xFF                                           # one bad byte
    flipped.write_bytes(bytes(raw))
    out, stats = io.StringIO(), SweepStats()
    again = run_specs(SPECS, jobs=1, stream=out, cache=ResultCache(tmp_path), stats=stats)
    assert stats.computed == 2 and len(stats.corrupt) == 2
    assert out.getvalue().count("is corrupt") == 2
    for spec in SPECS:
        _same(again[spec], local_results[spec])
    assert ResultCache(tmp_path).get(SPECS[0]) is not None    # stored whole again


def test_run_key_depends_on_the_spec_only_through_its_content():
    assert run_key(SPECS[0]) == run_key(RunSpec(kind="kuka", k_s_la=312.0, duration=0.3,
                                                noise=True))
    assert run_key(SPECS[0]) != run_key(SPECS[1])
    assert len({run_key(s) for s in SPECS}) == 2


def test_dask_local_cluster_gives_the_local_results(local_results):
    """The same specs on a dask.distributed LocalCluster (one in-process worker, bound
    to 127.0.0.1) give results equal to the local path's, to the bit."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  host="127.0.0.1", protocol="tcp",
                                  dashboard_address=None) as cluster:
        stats, out = SweepStats(), io.StringIO()
        address = cluster.scheduler_address
        got = run_specs(SPECS, scheduler=address, stream=out, stats=stats)
    assert stats.computed == 2
    assert f"on Dask scheduler {address}" in out.getvalue()
    for spec in SPECS:
        _same(got[spec], local_results[spec])


@pytest.mark.slow
def test_an_unreachable_scheduler_is_a_clear_error_and_writes_nothing(tmp_path):
    with pytest.raises(SchedulerError, match="cannot reach the Dask scheduler"):
        connect("tcp://127.0.0.1:9", timeout=2.0)
    out = tmp_path / "run"
    status = cli.main(["map", "--quick", "--k-s-la", "312", "--m-vd", "0.5",
                       "--scheduler", "tcp://127.0.0.1:9", "--out", str(out),
                       "--results-root", str(tmp_path)])
    assert status == 2
    assert list(tmp_path.iterdir()) == []      # no results folder, no cache


@pytest.mark.parametrize("values", [[], [float("nan")], [300.0, float("inf")], [-5.0], [0.0]])
def test_an_empty_or_non_finite_grid_is_refused(values):
    with pytest.raises(ExperimentError, match="map grid k_s_la"):
        MapGrid(k_s_la=tuple(values), m_vd=(0.5,))
    with pytest.raises(ExperimentError, match="map grid m_vd"):
        MapGrid(k_s_la=(300.0,), m_vd=tuple(values))


def test_the_cli_refuses_a_bad_grid_before_making_a_folder(tmp_path, capsys):
    status = cli.main(["map", "--k-s-la", "nan", "300", "--out", str(tmp_path / "x"),
                       "--results-root", str(tmp_path)])
    assert status == 2
    assert "map grid k_s_la" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_the_default_grid_is_12_by_8_log_spaced_over_the_papers_ranges():
    grid = MapGrid.log_spaced()
    assert (len(grid.k_s_la), len(grid.m_vd)) == (12, 8)
    assert grid.k_s_la[0] == pytest.approx(150.0) and grid.k_s_la[-1] == pytest.approx(4980.0)
    assert grid.m_vd[0] == pytest.approx(0.25) and grid.m_vd[-1] == pytest.approx(2.0)
    ratios = np.diff(np.log(grid.k_s_la))
    np.testing.assert_allclose(ratios, ratios[0])
    specs = map_specs(Options(), grid)
    assert len(set(specs)) == 96
    assert all(s.kind == "kuka" and s.profile == "rig" and s.noise and s.supervise
               for s in specs)


def test_bandwidth_bound_inverts_min_joint_bandwidth():
    rig = nominal_rig()
    w = rig.current_loop.position_bandwidth
    bounds = []
    for m in (0.25, 0.5, 1.0, 2.0):
        k = bandwidth_bound(m)
        assert k is not None and k > 0
        b = rig.planner.b_vd_per_m_vd * m
        need = min_joint_bandwidth(m, b, k + np.asarray(rig.planner.k_vd))
        assert need == pytest.approx(w, rel=1e-9)
        bounds.append(k)
    assert np.all(np.diff(bounds) > 0)      # the bound rises with m_vd (Sec. 7)


def _summary(*, sat=0.0, defl=0.001, trips=(), disabled=None):
    travel = nominal_rig().lower_arm.travel
    return {"trips": list(trips), "t_disabled": disabled, "sat_fraction": sat,
            "defl_la_peak": defl, "beyond_travel_la": defl > travel, "f_la_rms": 1.0,
            "f_la_meas_rms": 1.1}


def test_cells_and_limits_follow_the_definitions():
    """Status precedence (unstable, saturated, beyond travel, feasible) and the limits per
    m_vd: the travel's lower limit and the limiting stiffness below the first bad cell."""
    fs, travel = 1000.0, nominal_rig().lower_arm.travel
    t = np.arange(2000) / fs
    series = {"f_la": 1 + 0.1 * np.sin(40 * t), "f_la_meas": 1 + 0.2 * np.sin(40 * t)}
    ks = [100.0, 200.0, 400.0, 800.0, 1600.0]
    summaries = [_summary(defl=2 * travel), _summary(), _summary(), _summary(sat=0.01),
                 _summary(trips=["joint_torque: -23 Nm joint/axis 0 (limit 18)"],
                          disabled=0.2)]
    cells = [_cell(s, series, fs, travel) for s in summaries]
    assert [c["status"] for c in cells] == [TRAVEL, FEASIBLE, FEASIBLE, SATURATED, UNSTABLE]
    assert cells[4]["trips"] == ["joint_torque"] and not cells[4]["stable"]
    assert cells[0]["jitter_rms_meas"] == pytest.approx(2 * cells[0]["jitter_rms_true"],
                                                        rel=1e-6)
    lim = _limits(cells, ks)
    assert lim["k_lower_travel"] == 200.0
    assert lim["k_limiting"] == 400.0 and lim["k_first_saturated_or_unstable"] == 800.0
    assert lim["feasible_k"] == [200.0, 400.0]


def test_map_command_writes_figure_csv_json_and_a_rerun_computes_nothing(tmp_path):
    """`exo4-experiment map` on a 2 x 1 grid (quick trials): the figure, the CSV and the
    JSON with the limits per m_vd; the same command again takes every cell from the cache."""
    args = ["map", "--quick", "--k-s-la", "312", "2490", "--m-vd", "0.5", "--jobs", "1",
            "--results-root", str(tmp_path)]
    assert cli.main([*args, "--out", str(tmp_path / "a")]) == 0
    assert cli.main([*args, "--out", str(tmp_path / "b")]) == 0
    for name in ("a", "b"):
        folder = tmp_path / name
        assert {"map.png", "map.csv", "map.json", "summary.json"} <= {
            p.name for p in folder.iterdir()}
    first = json.loads((tmp_path / "a" / "summary.json").read_text())
    second = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert first["sweep"]["computed"] == 2 and second["sweep"]["computed"] == 0
    assert second["sweep"]["cached"] == 2
    data = json.loads((tmp_path / "b" / "map.json").read_text())
    limits = data["limits"][nominal_rig().current_loop.mode]["0.5"]
    assert set(limits) >= {"k_lower_travel", "k_limiting", "k_bandwidth_bound"}
    assert math.isfinite(limits["k_bandwidth_bound"])
    assert data == json.loads((tmp_path / "a" / "map.json").read_text()) | {
        "runs": data["runs"]}
    assert len((tmp_path / "b" / "map.csv").read_text().strip().splitlines()) == 3


def test_an_interrupted_sweep_resumes_from_the_cache(tmp_path):
    """A sweep stopped after its first run (Ctrl-C) keeps that run; the rerun computes
    only the others."""
    cache = ResultCache(tmp_path)

    def stop(result: RunResult) -> str:
        raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        run_specs(SPECS, jobs=1, stream=io.StringIO(), label=stop, cache=cache)
    stats = SweepStats()
    run_specs(SPECS, jobs=1, progress=False, cache=ResultCache(tmp_path), stats=stats)
    assert (stats.cached, stats.computed) == (1, 1)


def test_the_compensator_is_a_third_axis(tmp_path):
    """--compensators gives one set of cells and one panel per current-loop mode."""
    out = tmp_path / "m"
    assert cli.main(["map", "--quick", "--k-s-la", "312", "--m-vd", "0.5", "--jobs", "1",
                     "--compensators", "dob_dltc", "none", "--out", str(out),
                     "--results-root", str(tmp_path)]) == 0
    data = json.loads((out / "map.json").read_text())
    assert data["grid"]["modes"] == ["dob_dltc", "none"]
    assert set(data["limits"]) == {"dob_dltc", "none"}
    assert sorted(c["mode"] for c in data["cells"].values()) == ["dob_dltc", "none"]
    assert {r["spec"]["mode"] for r in data["runs"]} == {"dob_dltc", "none"}
