"""The rig's install layout: colcon-installed executables and the launch file.

1. `colcon build` of the four packages into a temporary folder (the approach of
   test/test_colcon_build.py: copy the package dirs, every colcon base under tmp, a clean
   environment); then, in a shell that has sourced install/setup.bash, the installed
   plant, planner and current_loop executables print their help and exit 0, and the
   whole installed graph (plant, drive_io, support_sensing, planner, current_loop,
   trial_recorder from install/<pkg>/lib/<pkg>/, the YAML files from install/<pkg>/share)
   runs a short lockstep KUKA trial on an isolated domain and every process exits 0 on
   SIGINT - running the installed code, not this source tree.
2. `launch/sim.launch.py` (launch / launch_ros are not installed here) compiles, and every
   package / executable / node name and every parameter name it sets is a real one:
   the console scripts of the packages' setup.py and the parameters the nodes declare.
"""

from __future__ import annotations

import ast
import os
import py_compile
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from exo4_control.current_loop_node import parameter_specs as current_loop_specs
from exo4_control.planner_node import parameter_specs as planner_specs
from exo4_drivers.drive_io_node import parameter_specs as drive_io_specs
from exo4_drivers.recorder_node import SPECS as RECORDER_SPECS
from exo4_drivers.support_sensing_node import parameter_specs as support_specs
from exo4_sim.bringup import (
    SimGraph,
    TrialOptions,
    installed_launcher,
    installed_share,
    sim_graph,
)
from exo4_sim.plant_node import parameter_specs as plant_specs

REPO = Path(__file__).resolve().parents[1]
PACKAGES = sorted(p.parent.name for p in REPO.glob("*/package.xml"))
LAUNCH = REPO / "exo4_sim" / "launch" / "sim.launch.py"
SKIP = shutil.ignore_patterns("*.egg-info", "__pycache__", "build", "install", "log",
                              ".pytest_cache", ".mypy_cache", ".ruff_cache", "*.pyc")
NODE_PARAMS = {
    "plant": {s.name for s in plant_specs()},
    "drive_io": {s.name for s in drive_io_specs()},
    "support_sensing": {s.name for s in support_specs()},
    "planner": {s.name for s in planner_specs()},
    "current_loop": {s.name for s in current_loop_specs()},
    "trial_recorder": {s.name for s in RECORDER_SPECS},
}


def console_scripts(setup_py: Path) -> set[str]:
    """The console_scripts names of a setup.py, read from its setup(...) call."""
    tree = ast.parse(setup_py.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "setup":
            for kw in node.keywords:
                if kw.arg == "entry_points":
                    eps = ast.literal_eval(kw.value)
                    return {spec.split("=", 1)[0].strip()
                            for spec in eps.get("console_scripts", [])}
    raise AssertionError(f"{setup_py}: no setup(...) call")


def clean_env(tmp: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("COLCON", "AMENT", "ROS_PACKAGE_PATH"))
           and k not in ("PYTHONPATH", "CMAKE_PREFIX_PATH")}
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["COLCON_HOME"] = str(tmp / "colcon_home")
    return env


@pytest.fixture(scope="module")
def install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("install_layout")
    src = tmp / "src"
    for pkg in PACKAGES:
        shutil.copytree(REPO / pkg, src / pkg, ignore=SKIP)
    colcon = Path(sys.executable).parent / "colcon"
    cmd = [str(colcon), "--log-base", str(tmp / "log"), "build", "--base-paths", str(src),
           "--build-base", str(tmp / "build"), "--install-base", str(tmp / "install")]
    proc = subprocess.run(cmd, cwd=tmp, env=clean_env(tmp), capture_output=True, text=True,
                          timeout=240, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, (f"colcon build failed:\n{proc.stdout[-3000:]}\n"
                                  f"{proc.stderr[-3000:]}")
    return tmp / "install"


def sourced(install: Path, command: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["bash", "-c", f"source {install}/setup.bash && {command}"],
                          env=clean_env(install.parent), capture_output=True, text=True,
                          timeout=120, stdin=subprocess.DEVNULL)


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


# --- the launch file --------------------------------------------------------------------
def _calls(tree: ast.AST, name: str) -> list[ast.Call]:
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call)
            and (getattr(n.func, "id", None) == name or getattr(n.func, "attr", None) == name)]


def _kw(call: ast.Call, key: str) -> ast.expr | None:
    return next((k.value for k in call.keywords if k.arg == key), None)


def test_launch_file_compiles(tmp_path: Path) -> None:
    py_compile.compile(str(LAUNCH), cfile=str(tmp_path / "sim.pyc"), doraise=True)


def test_launch_file_names_real_packages_executables_and_parameters() -> None:
    tree = ast.parse(LAUNCH.read_text(encoding="utf-8"))
    assert "generate_launch_description" in {n.name for n in tree.body
                                             if isinstance(n, ast.FunctionDef)}
    scripts = {pkg: console_scripts(REPO / pkg / "setup.py") for pkg in PACKAGES}
    declared_args = {ast.literal_eval(c.args[0]) for c in _calls(tree, "DeclareLaunchArgument")}
    used_args = {ast.literal_eval(c.args[0]) for c in _calls(tree, "LaunchConfiguration")}
    assert used_args <= declared_args, used_args - declared_args
    nodes = _calls(tree, "Node")
    seen = set()
    for call in nodes:
        package = ast.literal_eval(_kw(call, "package"))  # type: ignore[arg-type]
        executable = ast.literal_eval(_kw(call, "executable"))  # type: ignore[arg-type]
        name = ast.literal_eval(_kw(call, "name"))  # type: ignore[arg-type]
        assert executable in scripts[package], f"{package} has no executable {executable}"
        assert name == executable and name in NODE_PARAMS
        seen.add(name)
        params = _kw(call, "parameters")
        assert isinstance(params, ast.List)
        for item in params.elts:
            if isinstance(item, ast.Dict):
                keys = {ast.literal_eval(k) for k in item.keys if k is not None}
                assert keys <= NODE_PARAMS[name], (name, keys - NODE_PARAMS[name])
    assert seen == set(NODE_PARAMS)
    # The YAML files it loads exist in the packages.
    for call in _calls(tree, "PathJoinSubstitution"):
        parts = call.args[0]
        assert isinstance(parts, ast.List)
        pkg = ast.literal_eval(parts.elts[0].args[0])  # type: ignore[attr-defined]
        rel = [ast.literal_eval(e) for e in parts.elts[1:]]
        assert (REPO / pkg / Path(*rel)).is_file(), (pkg, rel)
    # The clock variable holds use_sim_time, a parameter every node has.
    clock = next(n for n in ast.walk(tree) if isinstance(n, ast.Assign)
                 and getattr(n.targets[0], "id", None) == "clock")
    assert isinstance(clock.value, ast.Dict)
    assert [ast.literal_eval(k) for k in clock.value.keys if k] == ["use_sim_time"]
