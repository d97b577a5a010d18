"""Table 2 as text, JSON-ready values and fresh (never overwritten) output folders."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .reading import AnalysisError

__all__ = ["format_table", "fresh_folder", "jsonable"]


def _fmt(value: Any, scale: float = 1.0, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value * scale:.{digits}f}"


def format_table(result: Mapping[str, Any]) -> str:
    """Table 2 as text: one row per trial (the reference marked with *)."""
    head = (f"{'trial':<22} {'k_s_la':>7} {'m_vd':>5} {'|f| RMS':>8} {'|f| dB':>7} "
            f"{'jit dB':>7} {'sat %':>6} {'circ mm':>8} {'est mm':>7}")
    units = (f"{'':<22} {'[N/m]':>7} {'[kg]':>5} {'[N]':>8} {'':>7} {'':>7} {'':>6} "
             f"{'RMS':>8} {'RMS':>7}")
    lines = [head, units, "-" * len(head)]
    rows = list(result["trials"])
    ref = result.get("reference")
    if ref is not None and not any(r["is_reference"] for r in rows):
        rows.insert(0, ref)
    for row in rows:
        m, meta = row["metrics"], row["metadata"]
        label = ("* " if row["is_reference"] else "  ") + row["label"]
        stiffness = meta.get("stiffness")
        mvd = meta.get("impedance")
        lines.append(
            f"{label[:22]:<22} {_fmt(stiffness, digits=0) if stiffness else '-':>7} "
            f"{_fmt(mvd, digits=2) if mvd else '-':>5} {_fmt(m['f_rms_n']):>8} "
            f"{_fmt(m.get('f_db')):>7} {_fmt(m.get('jitter_db')):>7} "
            f"{_fmt(m['saturation_fraction'], 100.0, 1):>6} "
            f"{_fmt(m.get('circle_error_rms_m'), 1000.0, 1):>8} "
            f"{_fmt(m.get('estimate_error_rms_m'), 1000.0, 1):>7}")
    if ref is not None:
        lines.append(f"* reference: {ref['label']} (dB are relative to it)")
    return "\n".join(lines)


def fresh_folder(path: Path, *, numbered: bool) -> Path:
    """`path` if free; else with `numbered` the first free path_1, path_2...; else an
    AnalysisError (an output folder is never overwritten)."""
    if not path.exists():
        return path
    if not numbered:
        raise AnalysisError(f"{path} exists already; refusing to overwrite an output folder")
    for k in range(1, 10000):
        cand = path.with_name(f"{path.name}_{k}")
        if not cand.exists():
            return cand
    raise AnalysisError(f"no free numbered folder next to {path}")


def jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value

