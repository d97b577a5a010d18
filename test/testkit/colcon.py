"""colcon builds of the four packages in a temporary folder, as the rig builds them.

The package dirs are copied without editable-install leftovers, and every base (build,
install, log, COLCON_HOME) is under the folder, never in the repository.  A leftover
AMENT_PREFIX_PATH / PYTHONPATH / COLCON_* of the caller would leak into the build, so
`clean_env` drops them.
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

__all__ = ["REPO", "PACKAGES", "console_scripts", "clean_env", "colcon_build", "sourced"]

REPO = Path(__file__).resolve().parents[2]
PACKAGES = sorted(p.parent.name for p in REPO.glob("*/package.xml"))
_SKIP = shutil.ignore_patterns("*.egg-info", "__pycache__", "build", "install", "log",
                               ".pytest_cache", ".mypy_cache", ".ruff_cache", "*.pyc")


def console_scripts(setup_py: Path) -> list[str]:
    """The console_scripts names of a setup.py, read from its setup(...) call (not run)."""
    tree = ast.parse(setup_py.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "setup":
            for kw in node.keywords:
                if kw.arg == "entry_points":
                    entry_points = ast.literal_eval(kw.value)
                    return [spec.split("=", 1)[0].strip()
                            for spec in entry_points.get("console_scripts", [])]
            return []
    raise AssertionError(f"{setup_py}: no setup(...) call found")


def clean_env(tmp: Path) -> dict[str, str]:
    """This process's environment without colcon/ament leftovers, the venv first on PATH."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("COLCON", "AMENT", "ROS_PACKAGE_PATH"))
           and k not in ("PYTHONPATH", "CMAKE_PREFIX_PATH")}
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["COLCON_HOME"] = str(tmp / "colcon_home")   # no user defaults.yaml
    return env


def colcon_build(tmp: Path) -> Path:
    """Copy the packages to tmp/src, `colcon build` them there; the install base."""
    src = tmp / "src"
    for pkg in PACKAGES:
        shutil.copytree(REPO / pkg, src / pkg, ignore=_SKIP)
    colcon = Path(sys.executable).parent / "colcon"
    assert colcon.exists(), f"{colcon} missing: colcon-common-extensions is in requirements.txt"
    cmd = [str(colcon), "--log-base", str(tmp / "log"), "build",
           "--base-paths", str(src), "--build-base", str(tmp / "build"),
           "--install-base", str(tmp / "install"), "--event-handlers", "console_cohesion+"]
    proc = subprocess.run(cmd, cwd=tmp, env=clean_env(tmp), capture_output=True, text=True,
                          timeout=240, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, (f"colcon build failed ({proc.returncode}):\n"
                                  f"{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}")
    assert f"{len(PACKAGES)} packages finished" in proc.stdout, proc.stdout[-2000:]
    return tmp / "install"


def sourced(install: Path, command: str) -> subprocess.CompletedProcess[str]:
    """`command` in a bash that has sourced install/setup.bash (clean environment)."""
    return subprocess.run(["bash", "-c", f"source {install}/setup.bash && {command}"],
                          env=clean_env(install.parent), capture_output=True, text=True,
                          timeout=120, stdin=subprocess.DEVNULL)
