"""Section 5 simulations: Figs. 7-11 (step responses over k_s, m_vd and the loops)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import plots
from ..runs import RunSpec, nominal_rig
from .base import (
    _RUN_COLS,
    MODES,
    Options,
    Report,
    Results,
    _flagged,
    _flags,
    _get,
    _run_row,
    _runs_json,
    _status,
    _step,
)


# -- Fig. 7 ---------------------------------------------------------------------------
def _fig7_specs(o: Options) -> list[RunSpec]:
    sw = o.sweeps
    return [_step(o, k_s_la=k, m_vd=m) for m in sw.m_vd for k in sw.k_s_la]


def _grid_report(name: str, title: str, results: Results, o: Options, out: Path, *,
                 lines: Sequence[Any], xs: Sequence[float],
                 spec: Callable[[Any, float], RunSpec], line_label: str, x_label: str,
                 y_key: str, ylabel: str, line_fmt: Callable[[Any], str]) -> Report:
    rows, plot_lines, data_lines, used = [], {}, {}, []
    for ln in lines:
        ys, flags, rms = [], [], []
        for x in xs:
            r = _get(results, spec(ln, x))
            used.append(r)
            ys.append(r.summary[f"{y_key}_peak"])
            rms.append(r.summary[f"{y_key}_rms"])
            flags.append(_status(r.summary))
            rows.append(_run_row(r, ln, x))
        plot_lines[line_fmt(ln)] = (list(xs), ys, flags)
        data_lines[str(ln)] = {x_label: list(xs), "peak": ys, "rms": rms, "status": flags}
    profiles = sorted({r.spec.profile for r in used})
    png = plots.sweep_plot(out / f"{name}.png", title=title, xlabel=x_label,
                           ylabel=ylabel, lines=plot_lines,
                           note=f"peak over the whole trial; {' + '.join(profiles)} profile; "
                                f"{o.step_deg:g} deg step")
    return Report(name=name, title=title, header=(line_label, x_label, *_RUN_COLS), rows=rows,
                  data={"scalar": f"peak of |{y_key}| over the trial (N); rms kept beside it",
                        "lines": data_lines, "runs": _runs_json(used)},
                  files=[png.name])


def _fig7_report(results: Results, o: Options, out: Path) -> Report:
    sw = o.sweeps
    return _grid_report(
        "fig7", f"Fig. 7: |f_h_la| against k_s_la for increasing m_vd ({o.step_deg:g} deg step, "
        "stiff human)",
        results, o, out, lines=sw.m_vd, xs=sw.k_s_la,
        spec=lambda m, k: _step(o, k_s_la=k, m_vd=m), line_label="m_vd kg",
        x_label="k_s_la (N/m)", y_key="f_la", ylabel="peak |f_h_la| (N)",
        line_fmt=lambda m: (f"m_vd = {m:g} kg, "
                            f"b_vd = {nominal_rig().planner.b_vd_per_m_vd * m:g} N s/m"))


# -- Fig. 8 ---------------------------------------------------------------------------
def _fig8_specs(o: Options) -> list[RunSpec]:
    sw = o.sweeps
    return [_step(o, k_s_ua=k, m_vd=m) for m in sw.m_vd for k in sw.k_s_ua]


def _fig8_report(results: Results, o: Options, out: Path) -> Report:
    sw = o.sweeps
    return _grid_report(
        "fig8", "Fig. 8: |f_h_ua| against k_s_ua for increasing m_vd (k_f default)",
        results, o, out, lines=sw.m_vd, xs=sw.k_s_ua,
        spec=lambda m, k: _step(o, k_s_ua=k, m_vd=m), line_label="m_vd kg",
        x_label="k_s_ua (N/m)", y_key="f_ua", ylabel="peak |f_h_ua| (N)",
        line_fmt=lambda m: f"m_vd = {m:g} kg")


# -- Fig. 9 ---------------------------------------------------------------------------
def _fig9_specs(o: Options) -> list[RunSpec]:
    sw = o.sweeps
    return [_step(o, k_s_ua=k, k_f=kf) for k in sw.k_s_ua_fig9 for kf in sw.k_f]


def _fig9_report(results: Results, o: Options, out: Path) -> Report:
    sw = o.sweeps
    return _grid_report(
        "fig9", "Fig. 9: |f_h_ua| against the force-controller gain k_f for several k_s_ua",
        results, o, out, lines=sw.k_s_ua_fig9, xs=sw.k_f,
        spec=lambda k, kf: _step(o, k_s_ua=k, k_f=kf), line_label="k_s_ua N/m",
        x_label="k_f (N/N)", y_key="f_ua", ylabel="peak |f_h_ua| (N)",
        line_fmt=lambda k: f"k_s_ua = {k:g} N/m")


# -- Fig. 10 --------------------------------------------------------------------------
def _clamped(o: Options, k: float) -> RunSpec | None:
    """The Fig. 10 run clamped at the rated torques (profile paper_rated), beside a paper
    profile run; None under another profile."""
    spec = _step(o, k_s_la=k)
    return dataclasses.replace(spec, profile="paper_rated") if spec.profile == "paper" else None


def _fig10_specs(o: Options) -> list[RunSpec]:
    specs = [_step(o, k_s_la=k) for k in o.sweeps.k_s_la]
    return specs + [c for k in o.sweeps.k_s_la if (c := _clamped(o, k)) is not None]


def _fig10_report(results: Results, o: Options, out: Path) -> Report:
    rig = nominal_rig()
    ks = o.sweeps.k_s_la
    runs = [_get(results, _step(o, k_s_la=k)) for k in ks]
    peaks = np.array([r.summary["tau_L_peak"] for r in runs])
    # The demand depends on the human's motion only: the same in every run.
    bound = np.array(runs[0].summary["tau_exact_peak"])
    specs_c = [_clamped(o, k) for k in ks]
    clamped = (np.array([_get(results, c).summary["tau_L_peak"] for c in specs_c
                         if c is not None]) if all(c is not None for c in specs_c) else None)
    rated = [float(v) for v in rig.joints.tau_rated]
    flags = [_flagged(r.summary) for r in runs]
    title = (f"Fig. 10: peak load torques vs k_s_la ({o.step_deg:g} deg): rated dashed, exact "
             "following dotted")
    png = plots.torque_plot(out / "fig10.png", title=title, k_s=ks, peaks=peaks, rated=rated,
                            flags=flags, bound=bound, clamped=clamped)
    rows = [(k, *peaks[i].tolist(), bool(np.all(peaks[i] < rated)), _flags(r.summary))
            for i, (k, r) in enumerate(zip(ks, runs, strict=True))]
    rows.append(("exact following", *bound.tolist(), bool(np.all(bound < rated)), "bound"))
    if clamped is not None:
        rows += [(f"{k:g} clamped", *clamped[i].tolist(), bool(np.all(clamped[i] < rated)),
                  _flags(_get(results, c).summary))
                 for i, (k, c) in enumerate(zip(ks, specs_c, strict=True)) if c is not None]
    return Report(name="fig10", title=title,
                  header=("k_s_la N/m", "tau1 Nm", "tau2 Nm", "tau3 Nm", "tau4 Nm",
                          "all < rated", "flags"), rows=rows,
                  data={"k_s_la": list(ks), "tau_L_peak": peaks, "tau_rated": rated,
                        "tau_exact_peak": bound.tolist(),
                        "tau_L_peak_clamped": None if clamped is None else clamped,
                        "runs": _runs_json(runs)}, files=[png.name])


# -- Fig. 11 --------------------------------------------------------------------------
def _fig11_specs(o: Options) -> list[RunSpec]:
    return [_step(o, k_s_la=k, mode=mode) for mode in MODES for k in o.sweeps.k_s_la]


def _fig11_report(results: Results, o: Options, out: Path) -> Report:
    sw = o.sweeps
    labels = {"dob_dltc": "DOB-based DLTC", "sltc": "SLTC", "none": "no compensator"}
    m = float(nominal_rig().planner.m_vd[0])
    return _grid_report(
        "fig11", f"Fig. 11: |f_h_la| for the load-torque compensators (m_vd = {m:g} kg)",
        results, o, out, lines=MODES, xs=sw.k_s_la,
        spec=lambda mode, k: _step(o, k_s_la=k, mode=mode), line_label="compensator",
        x_label="k_s_la (N/m)", y_key="f_la", ylabel="peak |f_h_la| (N)",
        line_fmt=lambda mode: labels[mode])
