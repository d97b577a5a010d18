"""Table 2's numbers of trials (exo4_sim.metrics defines each) and the dB comparisons."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import metrics
from .reading import AnalysisError, TrialData, read_trial

__all__ = ["AnalysisOptions", "TrialResult", "analyze_trial", "compare", "analyze"]

Vec = NDArray[np.float64]

_PLANES = {"xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}


@dataclass(frozen=True)
class AnalysisOptions:
    """Analysis settings (keyword-only at the CLI)."""

    skip: float = 0.0                                # s dropped at the start (settling)
    jitter_cutoff: float = metrics.JITTER_CUTOFF_HZ  # Hz
    saturation_tol: float = metrics.SATURATION_TOL   # V
    limit: tuple[float, ...] = (metrics.I_R_LIMIT,)  # V, one value or one per joint

    def __post_init__(self) -> None:
        if not (math.isfinite(self.skip) and self.skip >= 0):
            raise AnalysisError(f"skip: expected a time >= 0 s, got {self.skip}")
        if not (math.isfinite(self.jitter_cutoff) and self.jitter_cutoff > 0):
            raise AnalysisError(f"jitter cut-off: expected > 0 Hz, got {self.jitter_cutoff}")
        if not (self.limit and all(v > 0 for v in self.limit)):
            raise AnalysisError(f"limit: expected values > 0 V, got {self.limit}")
        if not 0 <= self.saturation_tol < min(self.limit):
            raise AnalysisError(f"saturation tolerance: expected 0 <= tol < limit, got "
                                f"{self.saturation_tol}")


@dataclass(frozen=True)
class TrialResult:
    """The numbers of one trial and the uniform |f| series the dB comparisons need."""

    trial: TrialData
    numbers: Mapping[str, Any]   # the JSON "metrics" of the trial
    f_mag: Vec                   # (K,) N, |f_h_la| on a uniform grid
    fs_force: float              # Hz, that grid's rate
    circle: metrics.Circle | None
    extra: dict[str, Any] = field(default_factory=dict)


def _rate(t: Vec, what: str, bag: Path) -> float:
    if t.size < 3:
        raise AnalysisError(f"{bag}: {what} has {t.size} samples after the skipped start; "
                            f"too few to analyse")
    return float(1.0 / np.median(np.diff(t)))


def _circle_from_metadata(meta: Mapping[str, Any], bag: Path) -> metrics.Circle | None:
    spec = meta.get("reference_circle")
    if not isinstance(spec, Mapping) or "center" not in spec or "radius" not in spec:
        return None
    try:
        plane = _PLANES[str(spec.get("plane", "xz")).lower()]
        return metrics.Circle(center=np.asarray(spec["center"], dtype=np.float64),
                              radius=float(spec["radius"]), plane=plane)
    except (KeyError, TypeError, ValueError) as exc:
        raise AnalysisError(f"{bag}: bad reference_circle in the metadata: {spec!r}") from exc


def analyze_trial(trial: TrialData, options: AnalysisOptions | None = None) -> TrialResult:
    """Table 2's numbers of one trial (exo4_sim.metrics defines each); no reference needed."""
    opts = options if options is not None else AnalysisOptions()
    bag = trial.bag
    force = trial.force.window(opts.skip)
    current = trial.current.window(opts.skip)
    fs_f = _rate(force.t, "lower_arm_support/force", bag)
    if opts.jitter_cutoff >= fs_f / 2:
        raise AnalysisError(f"{bag}: the jitter cut-off {opts.jitter_cutoff} Hz is not "
                            f"below half the force sample rate ({fs_f:.1f} Hz)")
    _, f_mag = metrics.resample_uniform(force.t, metrics.force_magnitude(force.values),
                                        fs=fs_f)
    jit = metrics.jitter(f_mag, fs=fs_f, cutoff=opts.jitter_cutoff)
    fs_i = _rate(current.t, "current_command", bag)
    _, i_r = metrics.resample_uniform(current.t, current.values, fs=fs_i)
    limit = np.asarray(opts.limit, dtype=np.float64)
    if limit.size not in (1, i_r.shape[1]):
        raise AnalysisError(f"{bag}: {limit.size} saturation limits for {i_r.shape[1]} "
                            f"joints")
    sat = metrics.saturation_fraction(i_r, limit=limit if limit.size > 1 else float(limit[0]),
                                      tol=opts.saturation_tol)
    duration_i = float(current.t[-1] - current.t[0])
    out: dict[str, Any] = {
        "duration_s": float(force.t[-1] - force.t[0]),
        "force_samples": int(force.t.size), "force_rate_hz": fs_f,
        "f_rms_n": metrics.rms(f_mag), "f_mean_n": float(np.mean(f_mag)),
        "f_max_n": float(np.max(metrics.force_magnitude(force.values))),
        "f_jitter_rms_n": metrics.rms(jit),
        "current_samples": int(current.t.size), "current_rate_hz": fs_i,
        "i_r_max_abs_v": np.max(np.abs(current.values), axis=0).tolist(),
        "saturation_fraction": sat, "saturation_time_s": sat * duration_i,
    }
    circle: metrics.Circle | None = _circle_from_metadata(trial.metadata, bag)
    source = "metadata" if circle is not None else None
    x_hat = trial.x_hat.window(opts.skip) if trial.x_hat is not None else None
    x_true = trial.x_true.window(opts.skip) if trial.x_true is not None else None
    for name, s in (("true x_h_la", x_true), ("x_hat_h_la", x_hat)):
        if circle is None and s is not None and s.t.size >= 3:
            try:
                circle, source = metrics.fit_circle(s.values), f"fit to {name}"
            except Exception:  # a still contact has no circle: try the next source
                circle = None
    if circle is not None:
        out["circle"] = {"center_m": circle.center.tolist(), "radius_m": circle.radius,
                         "plane": next(k for k, v in _PLANES.items() if v == circle.plane),
                         "source": source}
    if x_hat is not None and x_hat.t.size and circle is not None:
        d = metrics.circle_distance(x_hat.values, circle)
        out["circle_error_rms_m"] = metrics.rms(d)
        out["circle_error_max_m"] = float(np.max(d))
    if x_hat is not None and x_true is not None and x_true.t.size >= 2:
        inside = (x_hat.t >= x_true.t[0]) & (x_hat.t <= x_true.t[-1])
        if np.any(inside):
            truth = np.stack([np.interp(x_hat.t[inside], x_true.t, x_true.values[:, j])
                              for j in range(3)], axis=1)
            e = metrics.tracking_error(x_hat.values[inside], truth)
            out["estimate_error_rms_m"] = metrics.rms(e)
            out["estimate_error_max_m"] = float(np.max(e))
    return TrialResult(trial=trial, numbers=out, f_mag=f_mag, fs_force=fs_f, circle=circle)


def compare(result: TrialResult, reference: TrialResult,
            options: AnalysisOptions | None = None) -> dict[str, float]:
    """|f_h_la|_dB and |f_h_la|_jitter_dB of `result` relative to `reference` (Sec. 7)."""
    opts = options if options is not None else AnalysisOptions()
    return {"f_db": metrics.attenuation_db(result.f_mag, reference.f_mag),
            "jitter_db": metrics.jitter_db(result.f_mag, reference.f_mag,
                                           fs=result.fs_force, fs_ref=reference.fs_force,
                                           cutoff=opts.jitter_cutoff)}


def _row(result: TrialResult, reference: TrialResult | None, opts: AnalysisOptions,
         is_reference: bool) -> dict[str, Any]:
    row: dict[str, Any] = {"bag": str(result.trial.bag), "label": result.trial.label,
                           "namespace": result.trial.namespace,
                           "time_source": result.trial.time_source,
                           "is_reference": is_reference,
                           "metadata": dict(result.trial.metadata),
                           "metrics": dict(result.numbers)}
    if reference is not None:
        row["metrics"].update(compare(result, reference, opts))
    return row


def analyze(bags: Sequence[str | Path], *, reference: str | Path | None = None,
            namespace: str | None = None,
            options: AnalysisOptions | None = None) -> tuple[dict[str, Any],
                                                             list[TrialResult]]:
    """The whole analysis: (JSON-ready result, the per-trial results for plotting).

    The reference bag may also be one of `bags` (it is read once).
    """
    opts = options if options is not None else AnalysisOptions()
    if not bags:
        raise AnalysisError("no bag given")
    cache: dict[Path, TrialResult] = {}

    def load(bag: str | Path) -> TrialResult:
        key = Path(bag).resolve()
        if key not in cache:
            cache[key] = analyze_trial(read_trial(bag, namespace=namespace), opts)
        return cache[key]

    ref = load(reference) if reference is not None else None
    results = [load(b) for b in bags]
    ref_key = Path(reference).resolve() if reference is not None else None
    rows = [_row(r, ref, opts, Path(r.trial.bag).resolve() == ref_key) for r in results]
    out: dict[str, Any] = {
        "settings": {"skip_s": opts.skip, "jitter_cutoff_hz": opts.jitter_cutoff,
                     "jitter_filter": f"Butterworth order {metrics.JITTER_ORDER}, "
                                      "forward-backward (zero phase)",
                     "saturation_limit_v": list(opts.limit),
                     "saturation_tol_v": opts.saturation_tol,
                     "db_definition": "20 log10 sqrt(mean|f|^2 / mean|f_ref|^2) on uniform "
                                      "grids (means: windows may differ in length)"},
        "reference": (_row(ref, ref, opts, True) if ref is not None else None),
        "trials": rows,
    }
    plot_set = list(results)
    if ref is not None and all(r is not ref for r in plot_set):
        plot_set.insert(0, ref)
    return out, plot_set

