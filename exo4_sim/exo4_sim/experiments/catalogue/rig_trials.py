"""The rig experiments: the KUKA trial (Figs. 15, 16, Table 2), Table 2 per rig
imperfection, the circle of Fig. 17."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from exo4_description.errors import InputError

from ...imperfections import IMPERFECTIONS
from ...metrics import Circle, attenuation_db, jitter_db
from .. import plots
from ..runs import RunSpec, nominal_rig
from .base import (
    MODES,
    Options,
    Report,
    Results,
    Vec,
    _flags,
    _get,
    _runs_json,
)


# -- Figs. 15, 16, Table 2 --------------------------------------------------------------
def _kuka_spec(o: Options, k: float, m: float, imperfections: tuple[str, ...] | None = None
               ) -> RunSpec:
    sw = o.sweeps
    base = o.common(noise=True, supervise=True)
    base.update(k_s_la=k, m_vd=m)
    if imperfections is not None:
        base["imperfections"] = imperfections
    return RunSpec(kind="kuka", turns=sw.kuka_turns, ramp=sw.kuka_ramp, **base)


def _kuka_specs(o: Options) -> list[RunSpec]:
    sw = o.sweeps
    return [_kuka_spec(o, k, m) for m in sw.kuka_m_vd for k in sw.kuka_k_s]


def _kuka_report(results: Results, o: Options, out: Path) -> Report:
    sw = o.sweeps
    rig = nominal_rig()
    fs = 1.0 / rig.t_s
    k_ref = sw.kuka_k_s[0]
    rows, table, used = [], {}, []
    paths: dict[str, dict[str, Vec]] = {}
    f_lines: dict[str, tuple[str, dict[str, tuple[Vec, Vec]]]] = {}
    i_lines: dict[str, tuple[str, dict[str, tuple[Vec, Vec]]]] = {}
    circle: Circle | None = None
    notes = []
    for m in sw.kuka_m_vd:
        ref = _get(results, _kuka_spec(o, k_ref, m))
        paths[f"m_vd = {m:g} kg"] = {}
        f_lines[f"|f_h_la| (measured), m_vd = {m:g} kg"] = ("|f_h_la| (N)", {})
        i_lines[f"|i_r|, m_vd = {m:g} kg"] = ("|i_r| (V), norm of the 4 commands", {})
        for k in sw.kuka_k_s:
            r = _get(results, _kuka_spec(o, k, m))
            used.append(r)
            s = r.summary
            circle = Circle(center=np.array(s["circle_center"]), radius=s["circle_radius"])
            entry = {"f_rms_meas": float(np.sqrt(np.mean(r.series["f_la_meas"] ** 2))),
                     "f_rms_true": s["f_la_rms"], "sat_fraction": s["sat_fraction"],
                     "defl_la_peak": s["defl_la_peak"], "hit_stop": s["hit_stop_la"],
                     "x_hat_err_rms": s["x_hat_err_rms"], "x_hat_err_max": s["x_hat_err_max"],
                     "trips": s["trips"]}
            for tag, key in (("meas", "f_la_meas"), ("true", "f_la")):
                try:
                    entry[f"db_{tag}"] = attenuation_db(r.series[key], ref.series[key])
                    entry[f"jitter_db_{tag}"] = jitter_db(r.series[key], ref.series[key], fs=fs)
                except InputError as exc:   # a zero series: report, do not invent a number
                    entry[f"db_{tag}"] = entry[f"jitter_db_{tag}"] = math.nan
                    notes.append(f"m_vd {m:g}, k_s {k:g}: {tag} dB undefined ({exc})")
            table[f"{m:g}/{k:g}"] = entry
            rows.append((m, k, entry["f_rms_meas"], entry["db_meas"], entry["jitter_db_meas"],
                         entry["db_true"], entry["jitter_db_true"], 100 * s["sat_fraction"],
                         1e3 * s["defl_la_peak"], "yes" if s["hit_stop_la"] else "no",
                         1e3 * s["x_hat_err_rms"], _flags(s)))
            tr = r.traces
            paths[f"m_vd = {m:g} kg"][f"x_hat_h_la, k_s_la = {k:g} N/m"] = tr["x_hat_h_la"]
            label = f"k_s_la = {k:g} N/m"
            f_lines[f"|f_h_la| (measured), m_vd = {m:g} kg"][1][label] = (tr["t"],
                                                                           tr["f_la_meas"])
            i_lines[f"|i_r|, m_vd = {m:g} kg"][1][label] = (tr["t"], tr["i_r_norm"])
    assert circle is not None
    files = [
        plots.kuka_paths_plot(out / "fig15.png", title="Fig. 15: reference circle and "
                              "estimated human position x_hat_h_la (eq. 22), base X-Z",
                              circle=circle.points(), panels=paths).name,
        plots.kuka_time_plot(out / "fig16.png", title="Fig. 16: |f_h_la| and |i_r| over time, "
                             "KUKA trial (stiff contact)", panels={**f_lines, **i_lines}).name]
    title = (f"Table 2 / Figs. 15-16: KUKA circle trial, dB relative to k_s_la = {k_ref:g} N/m "
             "(measured force, as the rig measures it; true force beside it)")
    return Report(name="kuka", title=title,
                  header=("m_vd kg", "k_s_la N/m", "rms|f| N", "|f|_dB", "jitter_dB",
                          "|f|_dB true", "jitter_dB true", "sat %", "defl mm", "stop",
                          "x_hat err mm", "flags"),
                  rows=rows, data={"table2": table, "reference_k_s_la": k_ref,
                                   "definitions": "exo4_sim.metrics (means for sums; jitter = "
                                                  "|f| minus a 2 Hz zero-phase low-pass)",
                                   "runs": _runs_json(used)},
                  files=files, notes=notes)


# -- Table 2 with each imperfection of a real rig ------------------------------------------
def _imperfection_sets(o: Options) -> list[tuple[str, ...]]:
    """(), each imperfection alone, then all of them (no_quantization is a switch-off and
    is left out of 'all')."""
    adding = tuple(n for n in IMPERFECTIONS if n != "no_quantization")
    return [(), *((n,) for n in IMPERFECTIONS), adding]


def _imperfection_cells(o: Options) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(m_vd, k_s_la) of the study: Table 2's m_vd = 0.5 kg rows (where the paper finds the
    larger effect) with their reference, to keep the 7 sets affordable."""
    sw = o.sweeps
    return sw.kuka_m_vd[:1], sw.kuka_k_s


def _imperfections_specs(o: Options) -> list[RunSpec]:
    ms, ks = _imperfection_cells(o)
    return [_kuka_spec(o, k, m, on) for on in _imperfection_sets(o) for m in ms for k in ks]


def _imperfections_report(results: Results, o: Options, out: Path) -> Report:
    ms, ks = _imperfection_cells(o)
    fs = 1.0 / nominal_rig().t_s
    k_ref = ks[0]
    rows, data, used = [], {}, []
    for on in _imperfection_sets(o):
        label = "+".join(on) or "none"
        for m in ms:
            ref = _get(results, _kuka_spec(o, k_ref, m, on))
            for k in ks:
                r = _get(results, _kuka_spec(o, k, m, on))
                used.append(r)
                s = r.summary
                entry: dict[str, Any] = {"f_rms_meas": s["f_la_meas_rms"],
                                         "f_rms_true": s["f_la_rms"], "flags": _flags(s)}
                for tag, key in (("meas", "f_la_meas"), ("true", "f_la")):
                    try:
                        entry[f"db_{tag}"] = attenuation_db(r.series[key], ref.series[key])
                        entry[f"jitter_db_{tag}"] = jitter_db(r.series[key], ref.series[key],
                                                              fs=fs)
                    except InputError:
                        entry[f"db_{tag}"] = entry[f"jitter_db_{tag}"] = math.nan
                data[f"{label}/{m:g}/{k:g}"] = entry
                rows.append((label, m, k, entry["f_rms_meas"], entry["f_rms_true"],
                             entry["db_meas"], entry["db_true"], entry["jitter_db_meas"],
                             entry["jitter_db_true"], entry["flags"]))
    title = (f"Table 2 with each real-rig imperfection (exo4_sim.imperfections), dB relative "
             f"to k_s_la = {k_ref:g} N/m, measured and true force")
    return Report(name="imperfections", title=title,
                  header=("imperfections", "m_vd kg", "k_s_la N/m", "rms|f| meas N",
                          "rms|f| true N", "|f|_dB meas", "|f|_dB true", "jitter_dB meas",
                          "jitter_dB true", "flags"),
                  rows=rows, data={"table2": data, "reference_k_s_la": k_ref,
                                   "runs": _runs_json(used)})


# -- Fig. 17 --------------------------------------------------------------------------
def _circle_spec(o: Options, mode: str) -> RunSpec:
    sw = o.sweeps
    base = o.common(noise=True, supervise=True)
    base["mode"] = mode
    return RunSpec(kind="circle", turns=sw.circle_turns, ramp=sw.circle_ramp, **base)


def _fig17_specs(o: Options) -> list[RunSpec]:
    return [_circle_spec(o, mode) for mode in MODES]


def _fig17_report(results: Results, o: Options, out: Path) -> Report:
    runs = {mode: _get(results, _circle_spec(o, mode)) for mode in MODES}
    def mm(x: float | None) -> float:
        return math.nan if x is None else 1e3 * x
    rows = [(mode, mm(r.summary["err_rms"]), mm(r.summary["err_max"]),
             mm(r.summary["err_rms_enabled"]), mm(r.summary["err_max_enabled"]),
             r.summary["t_disabled"] if r.summary["t_disabled"] is not None else "-",
             100 * r.summary["sat_fraction"], *r.summary["tau_L_peak"], _flags(r.summary))
            for mode, r in runs.items()]
    title = "Fig. 17: open-loop circle tracking (10 cm, 0.32 Hz) per load-torque compensator"
    png = plots.circle_tracking_plot(out / "fig17.png", title=title,
                                     runs={m: r.traces for m, r in runs.items()})
    return Report(name="fig17", title=title,
                  header=("compensator", "err rms mm", "err max mm", "rms to trip mm",
                          "max to trip mm", "trip at s", "sat %", "tau1 Nm",
                          "tau2 Nm", "tau3 Nm", "tau4 Nm", "flags"), rows=rows,
                  data={"window": "error after the ramp (t >= t_start + ramp)",
                        "runs": _runs_json(list(runs.values()))}, files=[png.name])
