"""The rig's install layout: colcon-installed executables and the launch file.

1. `colcon build` of the four packages into a temporary folder (the approach of
   test/test_colcon_build.py: copy the package dirs, every colcon base under tmp, a clean
   environment); then, in a shell that has sourced install/setup.bash, the installed
   plant, planner and current_loop executables print their help and exit 0, and the
   whole installed graph (plant, drive_io, support_sensing, planner, current_loop,
   trial_recorder from install/<pkg>/lib/<pkg>/, the YAML files from install/<pkg>/share)
   runs a short lockstep KUKA trial on an isolated domain and every process exits 0 on
   SIGINT - running the installed code, not this source tree.
2. `launch/sim.launch.py`, run against stand-ins of launch / launch_ros (not installed
   here), starts the nodes of exo4_description.graph.sim_layout(), and every package /
   executable / node name, file and parameter name it sets is a real one: the console
   scripts of the packages' setup.py and the parameters the nodes declare; exo4-bringup
   starts the same graph for the same arguments.
"""

from __future__ import annotations

import py_compile
import sys
from pathlib import Path

import pytest
from exo4_control.current_loop_node import parameter_specs as current_loop_specs
from exo4_control.planner_node import parameter_specs as planner_specs
from exo4_description.params import rig_default
from exo4_description.ros.launch_stubs import launched_nodes, layout_nodes
from exo4_drivers.drive_io_node import parameter_specs as drive_io_specs
from exo4_drivers.recorder_node import SPECS as RECORDER_SPECS
from exo4_drivers.support_sensing_node import parameter_specs as support_specs
from exo4_sim.bringup import (
    SimGraph,
    TrialOptions,
    installed_launcher,
    installed_share,
    layout_arguments,
    sim_graph,
)
from exo4_sim.plant_node import parameter_specs as plant_specs
from testkit.colcon import PACKAGES, REPO, console_scripts, sourced

from exo4_description import graph

LAUNCH = REPO / "exo4_sim" / "launch" / "sim.launch.py"
NODE_PARAMS = {
    "plant": {s.name for s in plant_specs()},
    "drive_io": {s.name for s in drive_io_specs()},
    "support_sensing": {s.name for s in support_specs()},
    "planner": {s.name for s in planner_specs()},
    "current_loop": {s.name for s in current_loop_specs()},
    "trial_recorder": {s.name for s in RECORDER_SPECS},
}

ROS_DECLARED = {"use_sim_time"}        # rclpy declares it on every node


@pytest.fixture
def install(colcon_install: Path) -> Path:
    """The session's colcon install (conftest.py)."""
    return colcon_install


@pytest.mark.slow
@pytest.mark.timeout(400)
@pytest.mark.parametrize("package,executable", [("exo4_sim", "plant"),
                                                ("exo4_control", "planner"),
                                                ("exo4_control", "current_loop")])
def test_installed_executables_print_help_and_exit_0(install: Path, package: str,
                                                     executable: str) -> None:
    exe = install / package / "lib" / package / executable
    proc = sourced(install, f"{exe} --help")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(f"{executable}: ")
    assert "parameters:" in proc.stdout and "t_s (double" in proc.stdout


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.timeout(400)
def test_installed_graph_runs_a_short_trial_and_exits_cleanly(install: Path,
                                                              tmp_path: Path) -> None:
    probe = sourced(install, f"{sys.executable} -c 'import exo4_sim, exo4_control; "
                             f"print(exo4_sim.__file__); print(exo4_control.__file__)'")
    for line in probe.stdout.split():
        assert Path(line).is_relative_to(install), f"{line}: not the installed code"
    opts = TrialOptions(label="installed", trial="kuka", duration=0.3, record=True,
                        bag=tmp_path / "bag")
    nodes = sim_graph(opts, share=installed_share(install))
    for spec in nodes:
        for f in spec.params_files:
            assert f.is_relative_to(install) and f.is_file(), f
    graph = SimGraph(nodes, run_dir=tmp_path / "logs", launcher=installed_launcher(install))
    try:
        graph.start()
        graph.wait_connected(120.0)
        graph.start_plant(20.0)
        graph.wait_outputs(30.0)
        graph.wait_done(timeout=120.0)
        status = dict(graph.plant_status())
    finally:
        codes = graph.stop()
    logs = {n: c.tail() for n, c in graph.children.items()}
    assert codes == {n: 0 for n in codes}, (codes, logs)
    assert set(codes) == set(NODE_PARAMS)
    assert int(status["samples_published"]) == 301
    for name, child in graph.children.items():
        assert str(install) in child.cmd[-1] or str(install) in " ".join(child.cmd), name
        assert "Traceback" not in child.output(), (name, child.output())


# --- the launch files ------------------------------------------------------------------
def source_share(package: str) -> Path:
    return REPO / package


def test_launch_file_compiles(tmp_path: Path) -> None:
    py_compile.compile(str(LAUNCH), cfile=str(tmp_path / "sim.pyc"), doraise=True)


SIM_ARGS = [{}, {"mode": "free_running", "k_s_la": "312.0", "compensator": "sltc",
                 "seed": "7", "noise": "false", "record": "true", "bag": "/tmp/kuka_312"}]


@pytest.mark.parametrize("args", SIM_ARGS)
def test_sim_launch_starts_the_sim_layout_with_real_names(args: dict[str, str]) -> None:
    """sim.launch.py (run against stand-ins of launch / launch_ros) starts the nodes of
    graph.sim_layout() with the same files and values; the executables are the packages'
    console scripts, the files exist, every parameter is one the node declares."""
    declared, nodes = launched_nodes(LAUNCH, args, share=source_share)
    layout = graph.sim_layout()
    assert [a.name for a in declared] == [a.name for a in layout.arguments]
    assert nodes == layout_nodes(layout, args, share=source_share)
    scripts = {pkg: console_scripts(REPO / pkg / "setup.py") for pkg in PACKAGES}
    expected = set(NODE_PARAMS) - ({"trial_recorder"} if "record" not in args else set())
    assert {n.name for n in nodes} == expected
    lockstep = args.get("mode", "lockstep") == "lockstep"
    k = float(args.get("k_s_la", 0) or rig_default("supports.lower_arm.k_s", 0))
    for node in nodes:
        assert node.executable in scripts[node.package], node
        assert node.name == node.executable and node.name in NODE_PARAMS
        assert all(f.is_file() for f in node.files), node.files
        own = NODE_PARAMS[node.name] | ROS_DECLARED
        assert set(node.params) <= own, (node.name, set(node.params) - own)
        if node.name != "plant":
            assert node.params["use_sim_time"] is lockstep, node
    by_name = {n.name: n for n in nodes}
    assert by_name["plant"].params["k_s_la"] == [k] * 3
    assert by_name["planner"].params["k_hat_s_la"] == [k] * 3
    assert by_name["plant"].params["noise"] is (args.get("noise", "true") == "true")


@pytest.mark.parametrize("lockstep", [True, False])
def test_bringup_runs_the_launch_files_graph(lockstep: bool) -> None:
    """exo4-bringup's graph is sim.launch.py's for the same arguments: the same nodes,
    files, and values for every parameter the launch file sets (bringup adds its own)."""
    opts = TrialOptions(mode="lockstep" if lockstep else "free_running", k_s_la=312.0,
                        record=True, bag=Path("/tmp/never_written"))
    args = {k: str(v).lower() if isinstance(v, bool) else str(v)
            for k, v in layout_arguments(opts, namespace="/exo4").items()}
    _, launched = launched_nodes(LAUNCH, args, share=source_share)
    bringup = {s.name: s for s in sim_graph(opts, share=source_share)}
    assert [n.name for n in launched] == list(bringup)
    for node in launched:
        spec = bringup[node.name]
        assert (spec.package, spec.executable) == (node.package, node.executable)
        assert spec.params_files == node.files
        assert {k: spec.params[k] for k in node.params} == node.params, node.name
        assert set(spec.params) <= NODE_PARAMS[node.name] | ROS_DECLARED


@pytest.mark.parametrize("args", SIM_ARGS)
def test_sim_chained_launch_starts_the_chained_layout(args: dict[str, str]) -> None:
    """sim_chained.launch.py starts graph.sim_layout(loop="chained"): the plant, one
    drive_io hosting graph.CHAIN (with every controller's launch value, e.g. the
    planner's k_hat_s_la) and optionally the recorder; same arguments as sim.launch.py."""
    declared, nodes = launched_nodes(LAUNCH.with_name("sim_chained.launch.py"), args,
                                     share=source_share)
    layout = graph.sim_layout(loop="chained")
    assert [a.name for a in declared] == [a.name for a in graph.sim_layout().arguments]
    assert nodes == layout_nodes(layout, args, share=source_share)
    drive = next(n for n in nodes if n.executable == "drive_io")
    assert drive.params["controllers"] == list(graph.CHAIN)
    k = float(args.get("k_s_la", 0) or rig_default("supports.lower_arm.k_s", 0))
    assert drive.params["k_hat_s_la"] == [k] * 3
    assert {n.executable for n in nodes} == {"plant", "drive_io"} | (
        {"trial_recorder"} if "record" in args else set())
