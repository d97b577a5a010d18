"""exo4-analyze: Table 2 metrics and Fig. 15 / Fig. 16 style plots from trial bags.

    exo4-analyze BAG [BAG ...] [--reference BAG] [--out DIR] [--namespace NS]
                 [--skip S] [--jitter-cutoff HZ] [--saturation-tol V] [--no-plots]

Reads the trial's topics from rosbag2 bags with rosbags alone (no ROS install needed),
computes the Table 2 numbers per bag (exo4_sim.metrics defines each) and writes
table2.json, table2.txt and the figures into a NEW folder.  Which topics, the time axis,
the reference circle and the outputs: docs/analysis.md.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rosbags.interfaces import Connection
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from exo4_description import topics

from . import metrics
from .errors import SimError

__all__ = ["AnalysisError", "Series", "TrialData", "AnalysisOptions", "TrialResult",
           "read_trial", "analyze_trial", "compare", "analyze", "format_table",
           "plot_fig15", "plot_fig16", "fresh_folder", "main"]

Vec = NDArray[np.float64]

METADATA_TOPIC = "trial/metadata"
_TYPES = {
    **{t: topics.TYPES[t] for t in (topics.LOWER_ARM_FORCE, topics.CURRENT_COMMAND,
                                    topics.HUMAN_POSITION_ESTIMATE, topics.TRUE_HUMAN_POSITION)},
    METADATA_TOPIC: "std_msgs/msg/String",
}
_PLANES = {"xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}
_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


class AnalysisError(SimError):
    """A bag cannot be analysed: missing, unreadable, a topic missing or malformed."""


@dataclass(frozen=True)
class Series:
    """Samples of one topic: t (N,) s from the trial's start, strictly increasing;
    values (N, m)."""

    t: Vec
    values: Vec

    def __post_init__(self) -> None:
        t = np.array(self.t, dtype=np.float64)
        v = np.array(self.values, dtype=np.float64)
        if t.ndim != 1 or v.ndim != 2 or v.shape[0] != t.size:
            raise AnalysisError(f"Series: expected t (N,) and values (N, m), got {t.shape} "
                                f"and {v.shape}")
        if t.size > 1 and np.any(np.diff(t) <= 0):
            raise AnalysisError("Series: sample times must increase strictly")
        t.setflags(write=False)
        v.setflags(write=False)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "values", v)

    def window(self, start: float) -> Series:
        """The samples at t >= start."""
        keep = self.t >= start
        return Series(self.t[keep], self.values[keep])


@dataclass(frozen=True)
class TrialData:
    """What one bag holds for the analysis."""

    bag: Path
    label: str
    namespace: str
    metadata: Mapping[str, Any]
    time_source: str              # "header" or "bag"
    force: Series                 # (N, 3) N, f_h_la in lower_arm_support
    current: Series               # (M, n) V, i_r
    x_hat: Series | None          # (K, 3) m, x_hat_h_la in base
    x_true: Series | None         # (L, 3) m, true x_h_la in base (simulation)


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


# -- reading ---------------------------------------------------------------------------------

def _open_reader(bag: Path) -> Reader:
    if not bag.exists():
        raise AnalysisError(f"{bag}: no such bag")
    if bag.is_dir() and not (bag / "metadata.yaml").exists():
        raise AnalysisError(
            f"{bag} has no metadata.yaml: the recording was not closed (was the recorder "
            f"killed?).  Recover it first with `trial_recorder --reindex {bag}`")
    try:
        reader = Reader(bag)
        reader.open()
    except Exception as exc:  # rosbags raises ReaderError, OSError, sqlite errors, ...
        raise AnalysisError(f"{bag}: not a readable rosbag2 bag (a directory with "
                            f"metadata.yaml and an .mcap or .db3 file): {exc}") from exc
    return reader


def _find(reader: Reader, bag: Path, rel: str, namespace: str | None, *,
          required: bool) -> Connection | None:
    """The connection of `rel` (relative topic) in the bag, or None if optional."""
    if namespace is not None:
        want = namespace.rstrip("/") + "/" + rel
        found = [c for c in reader.connections if c.topic == want]
    else:
        found = [c for c in reader.connections
                 if c.topic == "/" + rel or c.topic.endswith("/" + rel)]
    names = sorted({c.topic for c in found})
    if len(names) > 1:
        raise AnalysisError(f"{bag}: several topics match {rel!r}: {names}; choose one with "
                            f"--namespace")
    if not found:
        if required:
            have = sorted({c.topic for c in reader.connections})
            raise AnalysisError(f"{bag}: no topic {rel!r}"
                                + (f" in namespace {namespace}" if namespace else "")
                                + f" (the bag has {have})")
        return None
    conn = found[0]
    if conn.msgtype != _TYPES[rel]:
        raise AnalysisError(f"{bag}: topic {conn.topic} is {conn.msgtype}, expected "
                            f"{_TYPES[rel]}")
    return conn


def _messages(reader: Reader, conn: Connection) -> list[tuple[int, Any]]:
    return [(t, _TYPESTORE.deserialize_cdr(raw, conn.msgtype))
            for _c, t, raw in reader.messages(connections=[conn])]


def _stamp(msg: Any) -> int:
    """Header stamp, integer ns (exact: float seconds of a 1e9 s epoch lose 0.2 us)."""
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _ordered(t: Vec, values: Vec) -> tuple[Vec, Vec]:
    """Sorted by time, a repeated time keeping its last sample (strictly increasing t)."""
    order = np.argsort(t, kind="stable")
    t, values = t[order], values[order]
    keep = np.append(np.diff(t) > 0, True)
    return t[keep], values[keep]


def read_trial(bag: str | Path, *, namespace: str | None = None) -> TrialData:
    """Read one bag's force, current, position and metadata topics (AnalysisError if a
    required one is missing or empty)."""
    path = Path(bag)
    reader = _open_reader(path)
    try:
        c_f = _find(reader, path, topics.LOWER_ARM_FORCE, namespace, required=True)
        c_i = _find(reader, path, topics.CURRENT_COMMAND, namespace, required=True)
        c_x = _find(reader, path, topics.HUMAN_POSITION_ESTIMATE, namespace, required=False)
        c_xt = _find(reader, path, topics.TRUE_HUMAN_POSITION, namespace, required=False)
        c_m = _find(reader, path, METADATA_TOPIC, namespace, required=False)
        assert c_f is not None and c_i is not None
        raw = {"force": _messages(reader, c_f), "current": _messages(reader, c_i),
               "x_hat": _messages(reader, c_x) if c_x else [],
               "x_true": _messages(reader, c_xt) if c_xt else []}
        meta_msgs = _messages(reader, c_m) if c_m else []
    finally:
        reader.close()
    for key, conn in (("force", c_f), ("current", c_i)):
        if not raw[key]:
            raise AnalysisError(f"{path}: topic {conn.topic} has no messages")
    metadata: dict[str, Any] = {}
    if meta_msgs:
        try:
            parsed = json.loads(meta_msgs[-1][1].data)
        except json.JSONDecodeError as exc:
            raise AnalysisError(f"{path}: trial/metadata is not JSON: {exc}") from exc
        if isinstance(parsed, dict):
            metadata = parsed

    def values(key: str, msgs: list[tuple[int, Any]]) -> Vec:
        if key == "force":
            return np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z]
                             for _, m in msgs], dtype=np.float64)
        if key == "current":
            widths = {len(m.effort) for _, m in msgs}
            if len(widths) != 1 or 0 in widths:
                raise AnalysisError(f"{path}: current_command efforts have lengths "
                                    f"{sorted(widths)}; expected one fixed number of joints")
            return np.array([np.asarray(m.effort, dtype=np.float64) for _, m in msgs])
        return np.array([[m.point.x, m.point.y, m.point.z] for _, m in msgs],
                        dtype=np.float64)

    # One time source for the whole trial, so that the topics line up.
    used = {k: v for k, v in raw.items() if v}
    header_ok = all(
        all(_stamp(m) > 0 for _, m in msgs)
        and np.all(np.diff([_stamp(m) for _, m in msgs]) > 0) for msgs in used.values())
    source = "header" if header_ok else "bag"
    stamped: dict[str, tuple[NDArray[np.int64], Vec]] = {}
    for key, msgs in used.items():
        t_ns = np.array([_stamp(m) if header_ok else ts for ts, m in msgs], dtype=np.int64)
        vals = values(key, msgs)
        if not np.all(np.isfinite(vals)):
            raise AnalysisError(f"{path}: non-finite values on the {key} topic")
        stamped[key] = (t_ns, vals)
    t0 = min(int(stamped[k][0].min()) for k in ("force", "current"))
    shifted = {}
    for key, (t_ns, vals) in stamped.items():
        t, v = _ordered((t_ns - t0).astype(np.float64) * 1e-9, vals)
        shifted[key] = Series(t, v)
    ns = c_f.topic[: -len(topics.LOWER_ARM_FORCE) - 1] or "/"
    return TrialData(bag=path, label=path.name, namespace=ns, metadata=metadata,
                     time_source=source, force=shifted["force"], current=shifted["current"],
                     x_hat=shifted.get("x_hat"), x_true=shifted.get("x_true"))


# -- metrics -----------------------------------------------------------------------------------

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
    """Table 2's numbers of one trial (see the module docstring); no reference needed."""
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


# -- output ------------------------------------------------------------------------------------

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


def _thin(n: int, most: int = 5000) -> slice:
    return slice(None, None, max(1, n // most))


def _legend_label(r: TrialResult) -> str:
    k = r.trial.metadata.get("stiffness")
    return f"{r.trial.label} (k_s_la = {k:g} N/m)" if isinstance(k, int | float) and k \
        else r.trial.label


def plot_fig15(results: Sequence[TrialResult], path: Path) -> Path:
    """Fig. 15 style: x_hat_h_la of each trial and the reference circle, base X-Z plane."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 6.0))
    circle = next((r.circle for r in results if r.circle is not None), None)
    a, b = circle.plane if circle is not None else metrics.XZ_PLANE
    if circle is not None:
        ring = circle.points(400)
        ax.plot(ring[:, a], ring[:, b], "k--", lw=1.2, label="reference circle")
    for r in results:
        if r.trial.x_hat is None:
            continue
        x = r.trial.x_hat.values[_thin(r.trial.x_hat.t.size)]
        ax.plot(x[:, a], x[:, b], lw=0.9, label="x_hat_h_la, " + _legend_label(r))
    names = "xyz"
    ax.set_xlabel(f"{names[a]} in base [m]")
    ax.set_ylabel(f"{names[b]} in base [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, loc="best")
    ax.set_title("Estimated human position at the lower-arm support (cf. Fig. 15)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_fig16(results: Sequence[TrialResult], path: Path, *,
               limit: Sequence[float] = (metrics.I_R_LIMIT,)) -> Path:
    """Fig. 16 style: |f_h_la| and max_j |i_r_j| over time for each trial."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_f, ax_i) = plt.subplots(2, 1, figsize=(8.0, 6.0), sharex=True)
    for r in results:
        f = r.trial.force
        s = _thin(f.t.size)
        ax_f.plot(f.t[s], metrics.force_magnitude(f.values)[s], lw=0.7,
                  label=_legend_label(r))
        c = r.trial.current
        s = _thin(c.t.size)
        ax_i.plot(c.t[s], np.max(np.abs(c.values), axis=1)[s], lw=0.7,
                  label=_legend_label(r))
    ax_i.axhline(min(limit), color="k", ls="--", lw=1.0, label="saturation")
    ax_f.set_ylabel("|f_h_la| [N]")
    ax_i.set_ylabel("max_j |i_r,j| [V]")
    ax_i.set_xlabel("time [s]")
    for ax in (ax_f, ax_i):
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=7, loc="best")
    ax_f.set_title("Interaction force and current command (cf. Fig. 16)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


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


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _default_limit() -> tuple[float, ...]:
    """Per-joint i_r saturation from the rig configuration (v_c_max of each drive)."""
    try:
        from exo4_description.config import load_rig
        return tuple(float(d.v_c_max) for d in load_rig().drives)
    except Exception:  # the analysis must work on a machine with only the bags
        return (metrics.I_R_LIMIT,)


def build_parser() -> argparse.ArgumentParser:
    """The exo4-analyze command line."""
    p = argparse.ArgumentParser(
        prog="exo4-analyze", description=(__doc__ or "").split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("bags", nargs="+", type=Path, metavar="BAG", help="trial bag(s)")
    p.add_argument("--reference", type=Path, metavar="BAG",
                   help="the reference trial for the dB columns (paper: k_s_la = 1245 N/m)")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="new output folder (refused if it exists); default "
                        "<first bag>_analysis, numbered if taken")
    p.add_argument("--namespace", metavar="NS", help="robot namespace if a bag holds several")
    p.add_argument("--skip", type=float, default=0.0, metavar="S",
                   help="seconds dropped at the start of each trial (default 0)")
    p.add_argument("--jitter-cutoff", type=float, default=metrics.JITTER_CUTOFF_HZ,
                   metavar="HZ", help=f"jitter low-pass cut-off (default "
                                      f"{metrics.JITTER_CUTOFF_HZ:g} Hz)")
    p.add_argument("--saturation-tol", type=float, default=metrics.SATURATION_TOL,
                   metavar="V", help=f"|i_r| within this of the limit counts as saturated "
                                     f"(default {metrics.SATURATION_TOL:g} V)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `exo4-analyze` (exit status 0, 1 on a bag problem, 2 on bad usage)."""
    ns = build_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        opts = AnalysisOptions(skip=ns.skip, jitter_cutoff=ns.jitter_cutoff,
                               saturation_tol=ns.saturation_tol, limit=_default_limit())
        out_dir = fresh_folder(ns.out, numbered=False) if ns.out is not None else \
            fresh_folder(ns.bags[0].with_name(ns.bags[0].name + "_analysis"), numbered=True)
        result, plotted = analyze(ns.bags, reference=ns.reference, namespace=ns.namespace,
                                  options=opts)
        table = format_table(result)
        out_dir.mkdir(parents=True, exist_ok=False)
        files = {"json": out_dir / "table2.json", "table": out_dir / "table2.txt"}
        files["json"].write_text(json.dumps(_jsonable(result), indent=2, sort_keys=True) + "\n")
        files["table"].write_text(table + "\n")
        if not ns.no_plots:
            files["fig15"] = plot_fig15(plotted, out_dir / "fig15_xz.png")
            files["fig16"] = plot_fig16(plotted, out_dir / "fig16_force_current.png",
                                        limit=opts.limit)
    except (AnalysisError, metrics.InputError) as exc:
        print(f"exo4-analyze: {exc}", file=sys.stderr)
        return 1
    except FileExistsError as exc:
        print(f"exo4-analyze: {exc}; refusing to overwrite an output folder", file=sys.stderr)
        return 1
    print(table)
    print(f"\nwrote {', '.join(p.name for p in files.values())} to {out_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
