"""The stiffness-impedance design map (Sec. 7): which k_s_la x m_vd a rig can realise.

Each cell is Table 2's KUKA trial at one k_s_la and m_vd (b_vd = 40 m_vd, K_hat_s_la =
k_s_la), classed unstable, saturated, beyond travel or feasible; per m_vd the summary
gives the lower and limiting k_s_la beside `min_joint_bandwidth`'s bound.  The cell
classes: docs/design/catalogue.design_map.md; the reasoning: docs/design/design-map.md.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from exo4_control.impedance import min_joint_bandwidth
from scipy.optimize import brentq

from ...metrics import jitter
from .. import plots
from ..errors import ExperimentError
from ..runs import RunResult, RunSpec, nominal_rig
from .base import FULL, MODES, Options, Report, Results, _get, _runs_json
from .rig_trials import _kuka_spec

__all__ = ["MapGrid", "map_specs", "map_report", "bandwidth_bound", "STATUSES"]

FEASIBLE, SATURATED, UNSTABLE, TRAVEL = "feasible", "saturated", "unstable", "beyond travel"
STATUSES = (FEASIBLE, SATURATED, UNSTABLE, TRAVEL)
DEFAULT_N_K, DEFAULT_N_M = 12, 8      # cells per axis (issue 25: at least 12 x 8)


def _axis(values: Sequence[float], name: str) -> tuple[float, ...]:
    try:
        arr = np.asarray(values, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ExperimentError(f"map grid {name}: expected numbers, got {values!r}") from None
    if arr.size == 0:
        raise ExperimentError(f"map grid {name}: empty; expected at least one value")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ExperimentError(f"map grid {name}: expected finite values > 0, got "
                              f"{arr.tolist()}")
    return tuple(sorted(set(arr.tolist())))


@dataclass(frozen=True)
class MapGrid:
    """The map's axes: k_s_la (N/m), m_vd (kg), compensators (current-loop modes)."""

    k_s_la: tuple[float, ...]
    m_vd: tuple[float, ...]
    modes: tuple[str, ...] = (nominal_rig().current_loop.mode,)

    def __post_init__(self) -> None:
        object.__setattr__(self, "k_s_la", _axis(self.k_s_la, "k_s_la"))
        object.__setattr__(self, "m_vd", _axis(self.m_vd, "m_vd"))
        modes = tuple(dict.fromkeys(self.modes))
        if not modes or set(modes) - set(MODES):
            raise ExperimentError(f"map grid modes: expected some of {MODES}, got "
                                  f"{list(self.modes)}")
        object.__setattr__(self, "modes", modes)

    @classmethod
    def log_spaced(cls, *, k_range: tuple[float, float] | None = None,
                   m_range: tuple[float, float] | None = None, n_k: int = DEFAULT_N_K,
                   n_m: int = DEFAULT_N_M, modes: Sequence[str] | None = None) -> MapGrid:
        """n_k x n_m log-spaced cells; default ranges the paper's (Fig. 7's sweep:
        k_s_la 150 to 4980 N/m, m_vd 0.25 to 2 kg)."""
        k_lo, k_hi = k_range or (min(FULL.k_s_la), max(FULL.k_s_la))
        m_lo, m_hi = m_range or (min(FULL.m_vd), max(FULL.m_vd))
        for name, n in (("n_k", n_k), ("n_m", n_m)):
            if not (isinstance(n, int) and n >= 1):
                raise ExperimentError(f"map grid {name}: expected an integer >= 1, got {n!r}")
        for name, (lo, hi) in (("k_s_la", (k_lo, k_hi)), ("m_vd", (m_lo, m_hi))):
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
                raise ExperimentError(f"map grid {name} range: expected 0 < min <= max, "
                                      f"finite, got {lo}, {hi}")
        return cls(k_s_la=tuple(np.geomspace(k_lo, k_hi, n_k).tolist()),
                   m_vd=tuple(np.geomspace(m_lo, m_hi, n_m).tolist()),
                   modes=tuple(modes) if modes is not None else cls.modes)

    @property
    def n_cells(self) -> int:
        return len(self.k_s_la) * len(self.m_vd) * len(self.modes)


def _cell_spec(o: Options, k: float, m: float, mode: str) -> RunSpec:
    return dataclasses.replace(_kuka_spec(o, k, m), mode=mode)


def map_specs(o: Options, grid: MapGrid) -> list[RunSpec]:
    """One KUKA trial per cell, in the grid's order."""
    return [_cell_spec(o, k, m, mode) for mode in grid.modes for m in grid.m_vd
            for k in grid.k_s_la]


def bandwidth_bound(m_vd: float) -> float | None:
    """N/m, the largest k_s_la that `min_joint_bandwidth` allows at rig.yaml's
    position_bandwidth (b_vd = 40 m_vd, k = k_s_la + k_vd); None if none does."""
    rig = nominal_rig()
    w = rig.current_loop.position_bandwidth
    b = rig.planner.b_vd_per_m_vd * m_vd
    k_vd = np.asarray(rig.planner.k_vd)

    def excess(k: float) -> float:
        return min_joint_bandwidth(m_vd, b, k + k_vd) - w
    if excess(0.0) >= 0:
        return None
    hi = 1.0
    while excess(hi) < 0:
        hi *= 2.0
    return float(brentq(excess, 0.0, hi, xtol=1e-9, rtol=1e-12))


def _cell(summary: dict[str, Any], series: dict[str, Any], fs: float,
          travel: float) -> dict[str, Any]:
    trips = [str(t).split(":", 1)[0] for t in summary["trips"]]
    stopped = summary["t_disabled"] is not None
    entry = {
        "trips": trips, "trip_lines": list(summary["trips"]),
        "t_disabled": summary["t_disabled"], "sat_fraction": summary["sat_fraction"],
        "defl_la_peak": summary["defl_la_peak"], "travel": travel,
        "beyond_travel": bool(summary["beyond_travel_la"]),
        "f_la_rms_true": summary["f_la_rms"], "f_la_rms_meas": summary["f_la_meas_rms"],
        "jitter_rms_true": float(np.sqrt(np.mean(jitter(series["f_la"], fs=fs) ** 2))),
        "jitter_rms_meas": float(np.sqrt(np.mean(jitter(series["f_la_meas"], fs=fs) ** 2))),
    }
    entry["stable"] = not (trips or stopped)
    if not entry["stable"]:
        entry["status"] = UNSTABLE
    elif entry["sat_fraction"] > 0:
        entry["status"] = SATURATED
    elif entry["beyond_travel"]:
        entry["status"] = TRAVEL
    else:
        entry["status"] = FEASIBLE
    return entry


def _limits(cells: Sequence[dict[str, Any]], ks: Sequence[float]) -> dict[str, Any]:
    """Per m_vd (cells in ascending k): the travel's lower limit and the limiting k."""
    within = [k for k, c in zip(ks, cells, strict=True) if not c["beyond_travel"]]
    lower = min(within) if within else None
    limiting = None
    first_bad = None
    for k, c in zip(ks, cells, strict=True):
        if c["status"] in (SATURATED, UNSTABLE):
            first_bad = k
            break
        limiting = k
    return {"k_lower_travel": lower, "k_limiting": limiting, "k_first_saturated_or_unstable":
            first_bad, "feasible_k": [k for k, c in zip(ks, cells, strict=True)
                                      if c["status"] == FEASIBLE]}


def map_report(results: Results, o: Options, grid: MapGrid, out: Path) -> Report:
    """The map's table (one row per cell), its JSON and its figure (module docstring)."""
    rig = nominal_rig()
    fs = 1.0 / rig.t_s
    travel = float(rig.lower_arm.travel)
    rows: list[tuple[Any, ...]] = []
    cells: dict[str, dict[str, Any]] = {}
    used: list[RunResult] = []
    summary: dict[str, dict[str, dict[str, Any]]] = {}
    status: dict[str, np.ndarray] = {}
    for mode in grid.modes:
        grid_status = np.empty((len(grid.m_vd), len(grid.k_s_la)), dtype=object)
        summary[mode] = {}
        for i, m in enumerate(grid.m_vd):
            per_k = []
            for j, k in enumerate(grid.k_s_la):
                r = _get(results, _cell_spec(o, k, m, mode))
                used.append(r)
                c = _cell(r.summary, r.series, fs, travel)
                per_k.append(c)
                cells[f"{mode}/{m:.6g}/{k:.6g}"] = {"mode": mode, "m_vd": m, "k_s_la": k, **c}
                grid_status[i, j] = c["status"]
                rows.append((mode, m, k, c["status"], "yes" if c["stable"] else "no",
                             " ".join(c["trips"]) or "-", 100 * c["sat_fraction"],
                             1e3 * c["defl_la_peak"], c["f_la_rms_meas"], c["f_la_rms_true"],
                             c["jitter_rms_meas"], c["jitter_rms_true"]))
            summary[mode][f"{m:.6g}"] = {"m_vd": m, **_limits(per_k, grid.k_s_la),
                                         "k_bandwidth_bound": bandwidth_bound(m)}
        status[mode] = grid_status
    bound_m = np.geomspace(min(grid.m_vd) / 2, max(grid.m_vd) * 2, 200)   # clipped by the axes
    bound_k = np.array([bandwidth_bound(float(m)) or np.nan for m in bound_m])
    png = plots.design_map_plot(
        out / "map.png", title=f"Design map: KUKA trial, rig profile, {grid.n_cells} cells",
        k_s_la=np.array(grid.k_s_la), m_vd=np.array(grid.m_vd), status=status,
        statuses=STATUSES, limits={mode: summary[mode] for mode in grid.modes},
        bound=(bound_m, bound_k), travel_mm=1e3 * travel,
        bound_label=(f"min_joint_bandwidth = {rig.current_loop.position_bandwidth:g} rad/s "
                     "(rig.yaml position_bandwidth)"))
    notes = []
    for mode in grid.modes:
        for s in summary[mode].values():
            def fmt(v: float | None) -> str:
                return "none" if v is None else f"{v:.0f}"
            top = "" if s["k_first_saturated_or_unstable"] is not None else ">= "
            low = "<= " if s["k_lower_travel"] == grid.k_s_la[0] else ""
            notes.append(f"{mode}, m_vd {s['m_vd']:.3g} kg: limiting k_s_la {top}"
                         f"{fmt(s['k_limiting'])} N/m (first saturated/unstable "
                         f"{fmt(s['k_first_saturated_or_unstable'])}), travel's lower limit "
                         f"{low}{fmt(s['k_lower_travel'])} N/m, bandwidth bound "
                         f"{fmt(s['k_bandwidth_bound'])} N/m")
    title = (f"Design map: {len(grid.k_s_la)} k_s_la x {len(grid.m_vd)} m_vd"
             f"{f' x {len(grid.modes)} compensators' if len(grid.modes) > 1 else ''}, "
             "KUKA trial in the rig profile")
    return Report(
        name="map", title=title,
        header=("mode", "m_vd kg", "k_s_la N/m", "status", "stable", "trips", "sat %",
                "defl mm", "rms|f| meas N", "rms|f| true N", "jitter meas N",
                "jitter true N"),
        rows=rows, files=[png.name], notes=notes,
        data={"grid": {"k_s_la": list(grid.k_s_la), "m_vd": list(grid.m_vd),
                       "modes": list(grid.modes)},
              "travel_m": travel, "statuses": list(STATUSES),
              "position_bandwidth": rig.current_loop.position_bandwidth,
              "limits": summary, "cells": cells,
              "definitions": "docs/design/design-map.md; jitter = |f| minus its 2 Hz zero-phase "
                             "low-pass (exo4_sim.metrics.jitter), RMS over the trial",
              "runs": _runs_json(used)})
