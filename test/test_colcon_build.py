"""`colcon build` of the four ROS packages, the way a rig builds them, in a temporary folder.

Copies the package dirs (without editable-install leftovers) to tmp_path/src and runs the
venv's colcon with every base (build, install, log, COLCON_HOME) under tmp_path, never in
the repository.  Then checks what `ros2 run` and `ros2 launch` rely on: the console
scripts in install/<pkg>/lib/<pkg>/, the ament index markers, package.xml and the data
files, and that a sourced install/setup.bash really runs the installed code.

Findings for this environment (PyPI ROS wheels + colcon-common-extensions): ament_python
packages build without `ament_package` (colcon-ros parses package.xml with catkin_pkg);
no extra event handler or environment tweak is needed, but a leftover AMENT_PREFIX_PATH /
PYTHONPATH / COLCON_* from the caller would leak into the build, so they are removed.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from testkit.colcon import PACKAGES, REPO, clean_env, console_scripts

WELL_KNOWN = {"exo4_drivers": {"drive_io", "support_sensing"},
              "exo4_control": {"planner", "current_loop"},
              "exo4_sim": {"plant"},
              "exo4_description": {"generate_urdf"}}


def test_console_scripts_parser_reads_setup_py(tmp_path: Path) -> None:
    """The parser used below finds names in a setup.py it has never seen (so it can fail)."""
    setup_py = tmp_path / "setup.py"
    setup_py.write_text(
        "from setuptools import setup\n"
        "setup(name='x', entry_points={'console_scripts': ["
        "'a_node = x.a:main', 'b-tool=x.b:main']})\n", encoding="utf-8")
    assert console_scripts(setup_py) == ["a_node", "b-tool"]
    assert PACKAGES == ["exo4_control", "exo4_description", "exo4_drivers", "exo4_sim"]


@pytest.mark.slow
@pytest.mark.parametrize("pkg", PACKAGES)
def test_every_console_script_is_installed_for_ros2_run(colcon_install: Path, pkg: str) -> None:
    """install/<pkg>/lib/<pkg>/<script> exists and is executable for every entry point."""
    expected = console_scripts(REPO / pkg / "setup.py")
    assert WELL_KNOWN[pkg] <= set(expected), f"{pkg}: setup.py lacks {WELL_KNOWN[pkg]}"
    lib = colcon_install / pkg / "lib" / pkg
    for name in expected:
        script = lib / name
        assert script.is_file(), f"{script} not installed"
        assert os.access(script, os.X_OK), f"{script} is not executable"
        assert script.read_text(encoding="utf-8").startswith("#!"), f"{script} has no shebang"


@pytest.mark.slow
@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_is_in_the_ament_index(colcon_install: Path, pkg: str) -> None:
    share = colcon_install / pkg / "share"
    assert (share / "ament_index" / "resource_index" / "packages" / pkg).is_file()
    assert (share / pkg / "package.xml").read_text(encoding="utf-8") == (
        REPO / pkg / "package.xml").read_text(encoding="utf-8")


@pytest.mark.slow
def test_description_data_files_are_installed(colcon_install: Path) -> None:
    share = colcon_install / "exo4_description" / "share" / "exo4_description"
    for rel in ("config/rig.yaml", "urdf/exo4.urdf", "launch/display.launch.py"):
        installed = share / rel
        assert installed.is_file(), f"{installed} not installed"
        assert installed.read_bytes() == (REPO / "exo4_description" / rel).read_bytes()


@pytest.mark.slow
def test_sourced_install_runs_the_installed_code(colcon_install: Path) -> None:
    """After `source install/setup.bash` the installed package and its ament share dir are
    used (not the editable source tree), and its generate_urdf prints the checked-in URDF."""
    script = colcon_install / "exo4_description" / "lib" / "exo4_description" / "generate_urdf"
    probe = ("import exo4_description, exo4_description.resources as r; "
             "print(exo4_description.__file__); print(r.share_dir())")
    bash = (f"source {colcon_install}/setup.bash && "
            f"{sys.executable} -c '{probe}' && {script}")
    proc = subprocess.run(["bash", "-c", bash], env=clean_env(colcon_install.parent),
                          capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr[-4000:]
    module_file, share, urdf = proc.stdout.split("\n", 2)
    assert Path(module_file).is_relative_to(colcon_install / "exo4_description" / "lib")
    assert Path(share) == colcon_install / "exo4_description" / "share" / "exo4_description"
    assert urdf == (REPO / "exo4_description" / "urdf" / "exo4.urdf").read_text(encoding="utf-8")
