"""The results folder: created new for every run of the runner, never overwritten.

`results_dir(name, out=None)` makes `results/<name>-<YYYYmmdd-HHMMSS>` (a numbered
suffix if that exists already) or exactly `out`, which must not exist: the runner
refuses with `ResultsExistError` rather than overwrite anything (CONTRIBUTING.md).  The
folder is created with one `mkdir` (exclusive), so two runners cannot share it.
"""

from __future__ import annotations

import csv
import json
import math
import platform
import subprocess
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ExperimentError, ResultsExistError

__all__ = ["results_dir", "write_json", "write_csv", "software_versions", "to_jsonable"]


def results_dir(name: str, *, out: str | Path | None = None,
                root: str | Path = "results") -> Path:
    """A new, empty results folder (see the module docstring)."""
    if out is not None:
        path = Path(out)
        if path.exists():
            raise ResultsExistError(f"results folder {str(path)!r} exists already; the runner "
                                    "never overwrites results - choose a new --out")
        try:
            path.mkdir(parents=True)
        except FileExistsError:
            raise ResultsExistError(f"results folder {str(path)!r} exists already") from None
        return path
    base = Path(root) / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}"
    for i in range(1000):
        path = base if i == 0 else base.with_name(f"{base.name}-{i + 1}")
        try:
            path.mkdir(parents=True)
            return path
        except FileExistsError:
            continue
    raise ExperimentError(f"could not find a free results folder name next to {base}")


def to_jsonable(value: Any) -> Any:
    """numpy scalars/arrays to lists and floats; non-finite floats to None (valid JSON)."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.bool_ | bool):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating | float):
        x = float(value)
        return x if math.isfinite(x) else None
    if isinstance(value, complex):
        return {"re": to_jsonable(value.real), "im": to_jsonable(value.imag)}
    return value


def write_json(path: Path, data: Any) -> Path:
    """Write `data` as indented JSON (exclusive create: never overwrite)."""
    with open(path, "x", encoding="utf-8") as fh:
        json.dump(to_jsonable(data), fh, indent=2, allow_nan=False)
        fh.write("\n")
    return path


def write_csv(path: Path, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> Path:
    """Write a CSV table (exclusive create)."""
    with open(path, "x", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        for row in rows:
            writer.writerow([_cell(v) for v in row])
    return path


def _cell(value: Any) -> Any:
    if isinstance(value, float | np.floating):
        return f"{float(value):.6g}"
    return value


def software_versions() -> dict[str, str]:
    """The git revision of the source tree (if any) and the main library versions."""
    import matplotlib
    import pinocchio
    import scipy
    try:
        rev = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=Path(__file__).parent,
                             capture_output=True, text=True, timeout=10, check=False)
        git = rev.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        git = "unknown"
    return {"git": git, "python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "pinocchio": pinocchio.__version__,
            "matplotlib": matplotlib.__version__}
