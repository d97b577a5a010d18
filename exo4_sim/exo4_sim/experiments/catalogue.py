"""The experiments: which runs reproduce each of the paper's figures, and their reports.

Each `Experiment` turns `Options` into `RunSpec`s (`specs`) and the finished runs into a
`Report` (`report`: a summary table, a JSON-ready dict and PNG files in a folder).

Scalar per run for the magnitude plots (Figs. 7-9, 11): the PEAK of |f_h| over the
whole trial, as the paper's magnitude plots suggest; the RMS over the trial is kept
beside it in every table and JSON.  |f_h| is the norm of the true force on the human
(the plant's f_la / f_ua, base frame).  Fig. 10 plots the peak |tau_L_j| (true) per joint.

Defaults that differ between experiments (each can be overridden, see cli):

- Section 5 simulations (fig7 - fig11) and the impedance study: no sensor noise, no
  supervisor trips (the paper's Simulink model had neither; the 10 V saturation always
  acts);
- the rig experiments (kuka = Figs. 15, 16 and Table 2, fig17): sensor noise on (the
  jitter of Table 2 needs it) and the full supervisor, as the rig runs them.
- the plant profile (exo4_sim.profiles, --profile): the Section 5 simulations run the
  "paper" profile (the Simulink study's assumptions), the rest the "rig" profile.
Every run tares the support force sensors before the trial (the rig procedure).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from exo4_description.errors import InputError
from numpy.typing import NDArray

from ..imperfections import IMPERFECTIONS
from ..metrics import Circle, attenuation_db, jitter_db
from ..profiles import PROFILES
from . import plots
from .errors import ExperimentError
from .impedance import amplitude_for, apparent_impedance, ideal_impedance, series_with_support
from .runs import RunResult, RunSpec, check_imperfections, check_step_deg, nominal_rig

__all__ = ["Options", "Sweeps", "FULL", "QUICK", "Report", "Experiment", "EXPERIMENTS",
           "STUDIES", "NAMES", "IMPEDANCE_TOLERANCE"]

Vec = NDArray[np.float64]
Results = Mapping[RunSpec, RunResult]
_Pairs = tuple[tuple[str, Any], ...]
IMPEDANCE_TOLERANCE = 0.05   # |z_app| may exceed k_s_la by 5 % before it is called an excess
MODES = ("dob_dltc", "sltc", "none")


@dataclass(frozen=True)
class Sweeps:
    """The swept values and trial lengths (FULL for the figures, QUICK for tests)."""

    k_s_la: tuple[float, ...]        # N/m, Figs. 7, 10, 11
    m_vd: tuple[float, ...]          # kg, Figs. 7, 8
    k_s_ua: tuple[float, ...]        # N/m, Fig. 8
    k_f: tuple[float, ...]           # Fig. 9
    k_s_ua_fig9: tuple[float, ...]   # N/m, Fig. 9's lines
    kuka_k_s: tuple[float, ...]      # N/m, Table 2 (the first is the 1245 N/m reference)
    kuka_m_vd: tuple[float, ...]     # kg
    imp_k_s: tuple[float, ...]       # N/m
    imp_frequency: tuple[float, ...]  # Hz
    imp_axes: tuple[int, ...]        # base axes excited
    step_duration: float             # s
    t_step: float                    # s
    kuka_turns: float
    kuka_ramp: float                 # s
    circle_turns: float
    circle_ramp: float               # s


# rig-literals: begin. The paper's sweep points (Figs. 7-9, Table 2), not rig defaults.
FULL = Sweeps(k_s_la=(150.0, 312.0, 620.0, 1245.0, 2490.0, 4980.0),
              m_vd=(0.25, 0.5, 1.0, 2.0), k_s_ua=(150.0, 312.0, 620.0, 1245.0, 2490.0, 4980.0),
              k_f=(0.0, 0.5, 1.0, 2.0, 4.0), k_s_ua_fig9=(312.0, 620.0, 1245.0, 2490.0),
              kuka_k_s=(1245.0, 620.0, 312.0, 150.0), kuka_m_vd=(0.5, 1.0),
              imp_k_s=(1245.0, 312.0), imp_frequency=(0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0),
              imp_axes=(0, 1, 2), step_duration=3.0, t_step=0.5, kuka_turns=2.0,
              kuka_ramp=1.0, circle_turns=2.0, circle_ramp=1.0)
QUICK = Sweeps(k_s_la=(312.0, 1245.0), m_vd=(0.5, 2.0), k_s_ua=(312.0, 1245.0),
               k_f=(0.0, 2.0), k_s_ua_fig9=(312.0, 1245.0), kuka_k_s=(1245.0, 312.0),
               kuka_m_vd=(0.5,), imp_k_s=(1245.0,), imp_frequency=(0.5, 5.0), imp_axes=(0,),
               step_duration=1.3, t_step=0.3, kuka_turns=0.25, kuka_ramp=0.5,
               circle_turns=0.25, circle_ramp=0.5)
# rig-literals: end


@dataclass(frozen=True)
class Options:
    """What the command line sets for every experiment.

    noise / supervise: "default" (the experiment's own, module docstring), "on", "off".
    profile: "default" (the experiment's own: paper for Section 5, rig otherwise), "rig",
    "paper"; perturbation: "profile" (the profile's), "default", "nominal".
    mode: the current-loop mode of the experiments that do not sweep it (default: rig.yaml).
    step_joint: the human joint of the Section 5 step (-1: all four together, the default);
    step_deg: its amplitude (the paper's 20 deg by default).
    planner / current_loop: (name, value) overrides of the controller parameters.
    joint_loop: run the joint-level loop at rig.yaml joint_loop.t_s with its omega_c (the
    real-time target's rate; the planner stays at control.t_s), not at control.t_s as
    the ROS graph does.  About ten times the compute.
    """

    quick: bool = False
    seed: int = 0
    noise: str = "default"
    supervise: str = "default"
    perturbation: str = "profile"
    profile: str = "default"
    imperfections: tuple[str, ...] = ()
    mode: str | None = None
    step_joint: int = -1
    step_deg: float = RunSpec.step_deg
    planner: _Pairs = ()
    current_loop: _Pairs = ()
    joint_loop: bool = False

    def __post_init__(self) -> None:
        if self.step_joint not in (-1, 0, 1, 2, 3):
            raise ExperimentError(f"--step-joint: expected -1 (all) or 0..3, got "
                                  f"{self.step_joint}")
        check_step_deg(self.step_deg, "--step-deg")
        swept = {"m_vd", "b_vd", "k_hat_s_la", "k_f"} & {name for name, _ in self.planner}
        if swept:
            raise ExperimentError(f"planner overrides {sorted(swept)}: these are set per run "
                                  "(m_vd, b_vd = 40 m_vd, K_hat_s_la = k_s_la, k_f) by the "
                                  "experiments")
        for name in ("noise", "supervise"):
            if getattr(self, name) not in ("default", "on", "off"):
                raise ExperimentError(f"--{name}: expected default, on or off, got "
                                      f"{getattr(self, name)!r}")
        check_imperfections(self.imperfections, "--imperfections")
        if self.profile not in ("default", *PROFILES):
            raise ExperimentError(f"--profile: expected default or one of {PROFILES}, got "
                                  f"{self.profile!r}")
        if self.mode is not None and self.mode not in MODES:
            raise ExperimentError(f"--mode: expected one of {MODES}, got {self.mode!r}")

    @property
    def sweeps(self) -> Sweeps:
        return QUICK if self.quick else FULL

    def common(self, *, noise: bool, supervise: bool, profile: str = "rig") -> dict[str, Any]:
        """RunSpec fields shared by an experiment's runs, with its defaults."""
        def pick(choice: str, default: bool) -> bool:
            return default if choice == "default" else choice == "on"
        rig = nominal_rig()
        return {"seed": self.seed, "noise": pick(self.noise, noise),
                "k_s_la": float(rig.lower_arm.k_s[0]), "k_s_ua": float(rig.upper_arm.k_s[0]),
                "m_vd": float(rig.planner.m_vd[0]), "k_f": float(rig.planner.k_f[0]),
                "supervise": pick(self.supervise, supervise), "perturbation": self.perturbation,
                "profile": profile if self.profile == "default" else self.profile,
                "imperfections": tuple(self.imperfections),
                "mode": self.mode or nominal_rig().current_loop.mode,
                "planner": self.planner, "current_loop": self.current_loop_pairs(),
                "joint_t_s": rig.joint_loop.t_s if self.joint_loop else 0.0}

    def current_loop_pairs(self) -> _Pairs:
        """The current-loop overrides; with joint_loop, omega_c defaults to joint_loop's."""
        if not self.joint_loop or any(name == "omega_c" for name, _ in self.current_loop):
            return self.current_loop
        return (("omega_c", nominal_rig().joint_loop.omega_c), *self.current_loop)


@dataclass
class Report:
    """An experiment's outcome: a table (header, rows), JSON-ready data, files written."""

    name: str
    title: str
    header: tuple[str, ...]
    rows: list[tuple[Any, ...]]
    data: dict[str, Any]
    files: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Experiment:
    """A named reproduction: its runs and its report."""

    name: str
    title: str
    specs: Callable[[Options], list[RunSpec]]
    report: Callable[[Results, Options, Path], Report]


# -- helpers --------------------------------------------------------------------------
def _flags(s: Mapping[str, Any]) -> str:
    out = []
    if s["sat_fraction"] > 0:
        out.append(f"SAT{100 * s['sat_fraction']:.0f}%")
    if s["hit_stop_la"] or s["hit_stop_ua"]:
        out.append("STOP")
    if s.get("settled") is False:
        out.append("OSC")
    if s["trips"]:
        out.append("TRIP")
    return " ".join(out) or "ok"


def _flagged(s: Mapping[str, Any]) -> bool:
    return _flags(s) != "ok"


def _status(s: Mapping[str, Any]) -> str:
    """plots.STATUSES: unstable (not settled, hard stop, trip), saturated (on the way, but
    settled), ok."""
    if s["hit_stop_la"] or s["hit_stop_ua"] or s["trips"] or s.get("settled") is False:
        return plots.UNSTABLE
    return plots.SATURATED if s["sat_fraction"] > 0 else plots.OK


def _get(results: Results, spec: RunSpec) -> RunResult:
    try:
        return results[spec]
    except KeyError:
        raise ExperimentError(f"no result for run {spec.describe()}") from None


def _step(o: Options, **kw: Any) -> RunSpec:
    sw = o.sweeps
    base = o.common(noise=False, supervise=False, profile="paper")
    base.update(kw)
    return RunSpec(kind="step", duration=sw.step_duration, t_step=sw.t_step,
                   step_joint=o.step_joint, step_deg=o.step_deg, **base)


def _run_row(r: RunResult, *first: Any) -> tuple[Any, ...]:
    s = r.summary
    return (*first, s["f_la_peak"], s["f_la_rms"], s["f_ua_peak"], s["f_ua_rms"],
            100 * s["sat_fraction"], 1e3 * s["defl_la_peak"], 1e3 * s["defl_ua_peak"], _flags(s))


_RUN_COLS = ("peak|f_la| N", "rms|f_la| N", "peak|f_ua| N", "rms|f_ua| N", "sat %",
             "defl_la mm", "defl_ua mm", "flags")
# flags: SATn% = share of ticks at 10 V, STOP = into a hard stop, OSC = not settled at the
# end (saturating or moving over the last runs.TAIL s), TRIP = a supervisor trip.


def _runs_json(results: Sequence[RunResult]) -> list[dict[str, Any]]:
    return [{"spec": r.spec.as_dict(), "summary": r.summary, "wall_s": r.wall_s}
            for r in results]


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
def _fig10_specs(o: Options) -> list[RunSpec]:
    return [_step(o, k_s_la=k) for k in o.sweeps.k_s_la]


def _fig10_report(results: Results, o: Options, out: Path) -> Report:
    rig = nominal_rig()
    ks = o.sweeps.k_s_la
    runs = [_get(results, _step(o, k_s_la=k)) for k in ks]
    peaks = np.array([r.summary["tau_L_peak"] for r in runs])
    rated = [float(v) for v in rig.joints.tau_rated]
    flags = [_flagged(r.summary) for r in runs]
    title = (f"Fig. 10: peak joint load torques against k_s_la ({o.step_deg:g} deg step), rated "
             "torques dashed")
    png = plots.torque_plot(out / "fig10.png", title=title, k_s=ks, peaks=peaks, rated=rated,
                            flags=flags)
    rows = [(k, *peaks[i].tolist(), bool(np.all(peaks[i] < rated)), _flags(r.summary))
            for i, (k, r) in enumerate(zip(ks, runs, strict=True))]
    return Report(name="fig10", title=title,
                  header=("k_s_la N/m", "tau1 Nm", "tau2 Nm", "tau3 Nm", "tau4 Nm",
                          "all < rated", "flags"), rows=rows,
                  data={"k_s_la": list(ks), "tau_L_peak": peaks, "tau_rated": rated,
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


# -- Section 8: apparent impedance ------------------------------------------------------
def _sine_spec(o: Options, k: float, axis: int, f: float) -> RunSpec:
    base = o.common(noise=False, supervise=False)
    base["k_s_la"] = k
    return RunSpec(kind="sine", axis=axis, frequency=f, amplitude=amplitude_for(f), **base)


def _impedance_specs(o: Options) -> list[RunSpec]:
    sw = o.sweeps
    return [_sine_spec(o, k, a, f) for k in sw.imp_k_s for a in sw.imp_axes
            for f in sw.imp_frequency]


def _impedance_report(results: Results, o: Options, out: Path) -> Report:
    sw = o.sweeps
    rig = nominal_rig()
    freq = np.array(sw.imp_frequency)
    rows, data, files, notes, used = [], {}, [], [], []
    for k in sw.imp_k_s:
        spec0 = _sine_spec(o, k, sw.imp_axes[0], float(freq[0]))
        m = spec0.m_vd
        b = rig.planner.b_vd_per_m_vd * m
        k_vd = float(np.ravel([dict(o.planner).get("k_vd", rig.planner.k_vd[0])])[0])
        Z = np.full((len(freq), 3, 3), np.nan + 0j)
        for a in sw.imp_axes:
            for i, f in enumerate(freq):
                r = _get(results, _sine_spec(o, k, a, float(f)))
                used.append(r)
                s = r.summary
                F = np.array(s["F_re"]) + 1j * np.array(s["F_im"])
                Z[i, :, a] = apparent_impedance(F, complex(s["X_re"], s["X_im"]))
        f_fine = np.logspace(math.log10(freq.min()), math.log10(freq.max()), 200)
        z_d = ideal_impedance(f_fine, m, b, k_vd)
        z_series = series_with_support(z_d, k)
        measured = {f"|z_app| {'xyz'[a]}{'xyz'[a]} (simulated)": Z[:, a, a]
                    for a in sw.imp_axes}
        sigma = None
        magnitudes = {}
        if len(sw.imp_axes) == 3:
            sigma = np.array([np.linalg.svd(Z[i], compute_uv=False)[0] for i in range(len(freq))])
            magnitudes["largest singular value of Z_app"] = sigma
        ideal = {f"z_d = {m:g} s^2 + {b:g} s + {k_vd:g}": (f_fine, z_d),
                 "z_d k_s/(z_d + k_s), eq. (29)": (f_fine, z_series)}
        files.append(plots.impedance_plot(
            out / f"impedance_k{k:g}.png",
            title=f"Sec. 8: apparent impedance of the lower-arm support, k_s_la = {k:g} N/m",
            frequency=freq, measured=measured, ideal=ideal, bound=k,
            magnitudes=magnitudes).name)
        worst = 0.0
        for a in sw.imp_axes:
            for i, f in enumerate(freq):
                z = Z[i, a, a]
                zi = series_with_support(ideal_impedance(f, m, b, k_vd), k)
                ratio = abs(z) / k
                worst = max(worst, ratio)
                rows.append((k, "xyz"[a], f, abs(z), math.degrees(np.angle(z)), ratio,
                             abs(complex(zi)) / k,
                             "EXCESS" if ratio > 1 + IMPEDANCE_TOLERANCE else "ok"))
        ideal_peak = float(np.max(np.abs(z_series)) / k)
        if worst > 1 + IMPEDANCE_TOLERANCE:
            notes.append(f"k_s_la = {k:g} N/m: |z_app| reaches {worst:.3f} k_s_la (> bound + "
                         f"{100 * IMPEDANCE_TOLERANCE:.0f} %)")
        data[f"{k:g}"] = {"frequency_hz": freq, "Z_re": Z.real, "Z_im": Z.imag,
                          "sigma_max": sigma, "max_ratio_to_k_s": worst,
                          "ideal_series_max_ratio_to_k_s": ideal_peak,
                          "m_vd": m, "b_vd": b, "k_vd": k_vd}
    return Report(name="impedance",
                  title="Sec. 8: apparent impedance z_app(jw) of the lower-arm support "
                        "(eq. 29), |z|/k_s per axis",
                  header=("k_s_la N/m", "axis", "f Hz", "|z_app| N/m", "phase deg",
                          "|z|/k_s", "ideal |z_ser|/k_s", "bound"),
                  rows=rows, data={"by_k_s_la": data, "tolerance": IMPEDANCE_TOLERANCE,
                                   "sign": "Z_app = -F_h / X_h (force the human pushes against)",
                                   "runs": _runs_json(used)},
                  files=files, notes=notes)


EXPERIMENTS: dict[str, Experiment] = {
    "fig7": Experiment("fig7", "Fig. 7", _fig7_specs, _fig7_report),
    "fig8": Experiment("fig8", "Fig. 8", _fig8_specs, _fig8_report),
    "fig9": Experiment("fig9", "Fig. 9", _fig9_specs, _fig9_report),
    "fig10": Experiment("fig10", "Fig. 10", _fig10_specs, _fig10_report),
    "fig11": Experiment("fig11", "Fig. 11", _fig11_specs, _fig11_report),
    "kuka": Experiment("kuka", "Figs. 15, 16 and Table 2", _kuka_specs, _kuka_report),
    "fig17": Experiment("fig17", "Fig. 17", _fig17_specs, _fig17_report),
    "impedance": Experiment("impedance", "Section 8, eq. (29)", _impedance_specs,
                            _impedance_report),
}
# Studies run by name only, not by `all` (the figure set).
STUDIES: dict[str, Experiment] = {
    "imperfections": Experiment("imperfections", "Table 2 per rig imperfection",
                                _imperfections_specs, _imperfections_report),
}
NAMES = (*EXPERIMENTS, *STUDIES, "all")

