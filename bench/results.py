"""Where benchmark figures go: a new folder per run, never overwritten, and the machine state.

`new_run_dir("loop_latency")` makes `bench/results/loop_latency-<UTC timestamp>` (a
suffix -2, -3, ... if that exists; bench/results/ is git-ignored by the top-level
`results/` rule).  `write_json()` refuses to replace a file.  `machine_state()` records
what makes figures from a shared machine comparable: load average, CPU count and
model, the kernel, Python/rclpy/numpy versions, the RMW, the git commit and whether the
tree had local changes.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import platform
import subprocess
from pathlib import Path
from typing import Any

__all__ = ["RESULTS_DIR", "new_run_dir", "write_json", "machine_state"]

RESULTS_DIR = Path(__file__).resolve().parent / "results"
_REPO = Path(__file__).resolve().parent.parent


def new_run_dir(name: str, *, root: Path | None = None) -> Path:
    """A new, empty folder `<root>/<name>-<timestamp>[-n]` (root: bench/results)."""
    base = (root or RESULTS_DIR)
    base.mkdir(parents=True, exist_ok=True)
    stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    for n in range(1, 1000):
        path = base / (f"{name}-{stamp}" if n == 1 else f"{name}-{stamp}-{n}")
        try:
            path.mkdir()
        except FileExistsError:
            continue
        return path
    raise RuntimeError(f"cannot make a new results folder for {name} under {base}")


def write_json(path: Path, data: Any) -> Path:
    """Write `data` as JSON to a file that must not exist yet."""
    with open(path, "x") as f:
        json.dump(data, f, indent=1, default=_jsonable)
        f.write("\n")
    return path


def _jsonable(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], cwd=_REPO, capture_output=True, text=True,
                              timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def machine_state() -> dict[str, Any]:
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions: dict[str, str] = {}
    for mod in ("numpy", "rclpy", "pinocchio", "scipy"):
        try:
            from importlib.metadata import version
            versions[mod] = version({"pinocchio": "pin"}.get(mod, mod))
        except Exception:  # noqa: BLE001 - a missing package is just not listed
            continue
    return {
        "time_utc": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "loadavg": list(os.getloadavg()),
        "cpu_count": os.cpu_count(),
        "affinity": sorted(os.sched_getaffinity(0)),
        "cpu_model": model,
        "kernel": platform.release(),
        "python": platform.python_version(),
        "versions": versions,
        "rmw": os.environ.get("RMW_IMPLEMENTATION", "default (rmw_fastrtps_cpp)"),
        "git_commit": _git("rev-parse", "HEAD"),
        "git_dirty": bool(_git("status", "--porcelain", "--untracked-files=no")),
    }
