"""The sweeps' result cache: one file per run, named by the run's content hash.

`run_key` = SHA-256 of the `RunSpec`, the rig.yaml bytes and the code version; an entry is
an .npz (no pickles) with its own SHA-256, renamed into place; a corrupt entry is
computed again.  What the code version covers: docs/design/cache.md.
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ExperimentError
from .runs import RunResult, RunSpec

__all__ = ["ResultCache", "run_key", "code_version", "config_version", "CacheMissError"]

_PACKAGES = ("exo4_description", "exo4_drivers", "exo4_control", "exo4_sim")
# The runner's report side: it turns specs and results into tables, never into a run.
_REPORT_SIDE = ("exo4_sim/experiments/catalogue/", "exo4_sim/experiments/plots.py",
                "exo4_sim/experiments/cli.py", "exo4_sim/experiments/sweep.py",
                "exo4_sim/experiments/cache.py", "exo4_sim/experiments/results.py")


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """SHA-256 over the exo4 packages' .py sources (but the runner's report side, which
    cannot change a run) and the numeric libraries' versions."""
    import importlib

    import numba
    import pinocchio
    import scipy
    h = hashlib.sha256()
    for name in _PACKAGES:
        root = Path(importlib.import_module(name).__file__ or "").parent
        for path in sorted(root.rglob("*.py")):
            rel = path.relative_to(root).as_posix()
            if f"{name}/{rel}".startswith(_REPORT_SIDE):
                continue
            h.update(f"{name}/{rel}".encode())
            h.update(path.read_bytes())
    for lib in (np, scipy, pinocchio, numba):
        h.update(f"{lib.__name__}={lib.__version__};".encode())
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def config_version() -> str:
    """SHA-256 of the installed rig.yaml (the configuration every run is built from)."""
    from exo4_description.config import default_rig_path
    return hashlib.sha256(Path(default_rig_path()).read_bytes()).hexdigest()


def run_key(spec: RunSpec) -> str:
    """The content hash of one run (docs/design/cache.md), 64 hex digits."""
    text = json.dumps({"spec": spec.as_dict(), "config": config_version(),
                       "code": code_version()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


class CacheMissError(Exception):
    """Internal: why an entry could not be used."""


def _digest(meta: bytes, arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256(meta)
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


@dataclass
class ResultCache:
    """Results by run key in the folder `root` (created when first written).

    `corrupt` lists (key, reason) of the entries found unusable in this session.
    """

    root: Path
    corrupt: list[tuple[str, str]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.root = Path(self.root)
        if self.root.exists() and not self.root.is_dir():
            raise ExperimentError(f"cache: {str(self.root)!r} exists and is not a folder")

    def path(self, spec: RunSpec) -> Path:
        """Where the entry of `spec` lives."""
        key = run_key(spec)
        return self.root / key[:2] / f"{key}.npz"

    def get(self, spec: RunSpec) -> RunResult | None:
        """The cached result of `spec`; None if there is none or it is corrupt."""
        path = self.path(spec)
        if not path.exists():
            return None
        try:
            return self._load(path, spec)
        except Exception as exc:  # any failure to read an entry: it is corrupt
            self.corrupt.append((path.stem, f"{type(exc).__name__}: {exc}"))
            return None

    def _load(self, path: Path, spec: RunSpec) -> RunResult:
        with np.load(path, allow_pickle=False) as z:
            arrays = {name: z[name] for name in z.files}
        digest = arrays.pop("digest").tobytes().decode()
        meta = arrays.pop("meta").tobytes()
        if _digest(meta, arrays) != digest:
            raise CacheMissError("digest mismatch")
        info = json.loads(meta)
        if info["spec"] != json.loads(json.dumps(spec.as_dict())):
            raise CacheMissError("the entry holds another spec")
        series = {k.split("/", 1)[1]: v for k, v in arrays.items() if k.startswith("series/")}
        traces = {k.split("/", 1)[1]: v for k, v in arrays.items() if k.startswith("traces/")}
        return RunResult(spec=spec, summary=info["summary"], series=series, traces=traces,
                         wall_s=float(info["wall_s"]))

    def put(self, result: RunResult) -> Path:
        """Store a result (atomically: a temporary file renamed into place)."""
        path = self.path(result.spec)
        arrays: dict[str, np.ndarray] = {f"series/{k}": np.asarray(v)
                                         for k, v in result.series.items()}
        arrays.update({f"traces/{k}": np.asarray(v) for k, v in result.traces.items()})
        meta = json.dumps({"spec": result.spec.as_dict(), "summary": result.summary,
                           "wall_s": result.wall_s}).encode()
        digest = _digest(meta, arrays)
        buf = io.BytesIO()
        members: dict[str, Any] = {"meta": np.frombuffer(meta, dtype=np.uint8),
                                   "digest": np.frombuffer(digest.encode(), dtype=np.uint8),
                                   **arrays}
        np.savez(buf, **members)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".npz")
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(buf.getvalue())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    def describe(self) -> dict[str, Any]:
        """JSON-ready: the folder and the corrupt entries found."""
        return {"root": str(self.root), "corrupt": [list(c) for c in self.corrupt]}
