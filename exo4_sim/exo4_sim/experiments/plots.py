"""Matplotlib figures of the experiments (Agg backend: files only, no display).

Every function takes plain arrays and a path, writes one PNG and returns the path.  Runs
that saturated the drives, hit a spring's hard stop, tripped the supervisor or did not
settle are marked apart (sweep_plot: unstable runs in their own panel, saturated ones
hollow), so a reader sees at once which points are not the controller's small-signal
behaviour.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import ticker  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

__all__ = ["sweep_plot", "torque_plot", "kuka_paths_plot", "kuka_time_plot",
           "circle_tracking_plot", "impedance_plot", "design_map_plot"]

Vec = NDArray[np.float64]
_DPI = 120


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path


OK, SATURATED, UNSTABLE = "ok", "saturated", "unstable"
STATUSES = (OK, SATURATED, UNSTABLE)


def _log_ticks(ax: plt.Axes, axis: str = "y") -> None:
    """A log axis labelled at 1-2-5 in plain numbers, with no minor labels (which overlap)."""
    target = ax.yaxis if axis == "y" else ax.xaxis
    target.set_major_locator(ticker.LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    target.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    target.set_minor_formatter(ticker.NullFormatter())


def sweep_plot(path: Path, *, title: str, xlabel: str, ylabel: str,
               lines: Mapping[str, tuple[Sequence[float], Sequence[float], Sequence[str]]],
               logx: bool = True, note: str = "") -> Path:
    """One line per key: (x, y, status), status per point one of STATUSES.

    Settled runs are the lines of the main panel (hollow markers where a command
    saturated on the way); its y axis goes logarithmic when they span more than a
    decade.  Unstable runs (not settled, hard stop, trip) are left out of the lines and
    drawn as crosses in a panel of their own above, so they cannot flatten the others;
    when no run settled that panel is the only one.
    """
    statuses = {name: [str(v) for v in st] for name, (_, _, st) in lines.items()}
    for name, st in statuses.items():
        if set(st) - set(STATUSES):
            raise ValueError(f"sweep_plot {name}: status must be one of {STATUSES}, got {st}")
    flat = [v for st in statuses.values() for v in st]
    any_unstable, any_stable = UNSTABLE in flat, any(v != UNSTABLE for v in flat)
    top: plt.Axes | None
    ax: plt.Axes | None
    if any_unstable and any_stable:
        fig, (top, ax) = plt.subplots(2, 1, figsize=(7.0, 6.0), sharex=True,
                                      gridspec_kw={"height_ratios": (1, 2.6)})
    elif any_unstable:
        fig, top = plt.subplots(figsize=(7.0, 4.6))
        ax = None
    else:
        fig, ax = plt.subplots(figsize=(7.0, 4.6))
        top = None
    bottom = ax if ax is not None else top
    assert bottom is not None
    stable_y: list[float] = []
    any_sat = False
    crosses = ("x", "+", "1", "2", "3", "4")   # distinct, so coinciding runs stay visible
    dots = ("o", "s", "^", "D", "v", "P")
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (name, (x, y, _)) in enumerate(lines.items()):
        xs, ys = np.asarray(x, float), np.asarray(y, float)
        status = np.array(statuses[name])
        good = status != UNSTABLE
        color = colors[i % len(colors)]
        if ax is not None:
            dot = dots[i % len(dots)]
            size = 8 - 1.5 * (i % 3)      # shrinking, so coinciding points stay visible
            ax.plot(xs[good], ys[good], "-" + dot, color=color, label=name, markersize=size)
            sat = status == SATURATED
            if sat.any():
                any_sat = True
                ax.plot(xs[sat], ys[sat], dot, mfc="white", color=color, mew=1.5,
                        markersize=size)
            stable_y += ys[good].tolist()
        if top is not None and (~good).any():
            top.plot(xs[~good], ys[~good], crosses[i % len(crosses)], color=color,
                     markersize=11, mew=2, label=name)
    if ax is not None:
        positive = [v for v in stable_y if v > 0]
        if positive and max(positive) > 10 * min(positive):
            ax.set_yscale("log")
            _log_ticks(ax)
        if any_sat:
            ax.plot([], [], "o", mfc="none", color="k", label="saturated on the way, settled")
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    if top is not None:
        top.set_yscale("log")
        top.margins(y=0.25)           # crosses at the extremes stay inside the frame
        _log_ticks(top)
        top.set_ylabel(ylabel if ax is None else "unstable runs")
        top.grid(True, which="both", alpha=0.3)
        top.legend(fontsize=7, title="not settled / stop / trip" if ax is not None
                   else "no run settled: not settled / stop / trip", title_fontsize=7)
    (top if top is not None else bottom).set_title(title, fontsize=10)
    if logx and all(v > 0 for x, _, _ in lines.values() for v in x):   # k_f = 0: linear
        bottom.set_xscale("log")
        _log_ticks(bottom, "x")
    bottom.set_xlabel(xlabel)
    if note:
        fig.text(0.01, 0.005, note, fontsize=7, alpha=0.7)
    return _save(fig, path)


def torque_plot(path: Path, *, title: str, k_s: Sequence[float], peaks: Vec,
                rated: Sequence[float], flags: Sequence[bool], bound: Vec | None = None,
                clamped: Vec | None = None) -> Path:
    """Fig. 10: peak |tau_L_j| (N, 4) against k_s_la, beside the rated torques; bound (4,):
    the exact-following demand (exo4_sim.exact_following); clamped (N, 4): the same runs
    clamped at the rated torques (profile paper_rated)."""
    fig, axes = plt.subplots(2, 2, figsize=(8.0, 6.0), sharex=True)
    ks = np.asarray(k_s, float)
    bad = np.asarray(flags, bool)
    for j, ax in enumerate(axes.flat):
        ax.plot(ks, peaks[:, j], "o-", label=f"peak |tau_L{j + 1}|")
        if bad.any():
            ax.plot(ks[bad], peaks[bad, j], "x", color="k", markersize=10, mew=2,
                    label="saturated / not settled / stop / trip")
        ax.axhline(rated[j], color="r", ls="--", label=f"rated {rated[j]:g} Nm (Table C4)")
        top = max(float(rated[j]), float(np.max(peaks[:, j])))
        if bound is not None:
            ax.axhline(bound[j], color="g", ls=":",
                       label=f"exact following {bound[j]:.1f} Nm (eq. 2, f_h = 0)")
            top = max(top, float(bound[j]))
        if clamped is not None:
            ax.plot(ks, clamped[:, j], "s--", color="0.5", label="clamped at the rated torques")
        ax.set_xscale("log")
        _log_ticks(ax, "x")
        # From zero, so the distance to the rated torque reads true.
        ax.set_ylim(0.0, 1.15 * top)
        ax.set_title(f"joint q{j + 1}")
        ax.set_ylabel("torque (Nm)")
        ax.set_xlabel("k_s_la (N/m)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title)
    return _save(fig, path)


def kuka_paths_plot(path: Path, *, title: str, circle: Vec,
                    panels: Mapping[str, Mapping[str, Vec]]) -> Path:
    """Fig. 15: x_hat_h_la in the base X-Z plane per stiffness, beside the circle.

    panels: {panel title: {line label: (N, 3) points}}; circle: (M, 3) reference points.
    """
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 5.0), squeeze=False)
    for ax, (name, lines) in zip(axes.flat, panels.items(), strict=True):
        ax.plot(circle[:, 0], circle[:, 2], "k--", lw=2, label="reference circle (KUKA)")
        for label, pts in lines.items():
            ax.plot(pts[:, 0], pts[:, 2], lw=1, label=label)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x (m), base")
        ax.set_ylabel("z (m), base")
        ax.set_title(name)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title)
    return _save(fig, path)


def kuka_time_plot(path: Path, *, title: str,
                   panels: Mapping[str, tuple[str, Mapping[str, tuple[Vec, Vec]]]]) -> Path:
    """Fig. 16: time series; panels {title: (ylabel, {label: (t, y)})}, laid out 2 x 2."""
    n = len(panels)
    cols = 2 if n > 1 else 1
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6.0 * cols, 3.4 * rows), squeeze=False)
    for ax, (name, (ylabel, lines)) in zip(axes.flat, panels.items(), strict=False):
        for label, (t, y) in lines.items():
            ax.plot(t, y, lw=0.8, label=label)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(ylabel)
        ax.set_title(name, fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.suptitle(title)
    return _save(fig, path)


def circle_tracking_plot(path: Path, *, title: str, runs: Mapping[str, Mapping[str, Vec]]) -> Path:
    """Fig. 17: (a) 3-D path, (b) 3-D error, (c) tau_L, (d) i_r for each compensator.

    runs: {compensator: {"t", "x_la" (N,3), "x_ref" (N,3), "err" (N,), "tau_L" (N,4),
    "i_r" (N,4)}}.
    """
    fig = plt.figure(figsize=(12.0, 9.0))
    ax3 = fig.add_subplot(2, 2, 1, projection="3d")
    first = next(iter(runs.values()))
    ref = first["x_ref"]
    ax3.plot(ref[:, 0], ref[:, 1], ref[:, 2], "k--", lw=2, label="reference")
    for name, r in runs.items():
        ax3.plot(r["x_la"][:, 0], r["x_la"][:, 1], r["x_la"][:, 2], lw=1, label=name)
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax3.set_title("(a) lower-arm support path, base frame")
    ax3.legend(fontsize=7)
    ax = fig.add_subplot(2, 2, 2)
    for name, r in runs.items():
        ax.plot(r["t"], 1e3 * r["err"], lw=0.8, label=name)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("|x_la - x_ref| (mm)")
    ax.set_title("(b) 3-D tracking error")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    styles = ("-", "--", ":", "-.")
    for idx, (key, ylabel, tag) in enumerate((("tau_L", "tau_L (Nm)", "(c) joint load torques"),
                                              ("i_r", "i_r (V)", "(d) current commands"))):
        ax = fig.add_subplot(2, 2, 3 + idx)
        for c, (name, r) in enumerate(runs.items()):
            for j in range(r[key].shape[1]):
                ax.plot(r["t"], r[key][:, j], lw=0.7, ls=styles[c % len(styles)],
                        color=f"C{j}", label=f"{name} q{j + 1}")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(ylabel)
        ax.set_title(tag + " (colour = joint, line style = compensator)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=6, ncol=3)
    fig.suptitle(title)
    return _save(fig, path)


def impedance_plot(path: Path, *, title: str, frequency: Vec,
                   measured: Mapping[str, NDArray[np.complex128]],
                   ideal: Mapping[str, tuple[Vec, NDArray[np.complex128]]],
                   bound: float, magnitudes: Mapping[str, Vec] | None = None) -> Path:
    """Sec. 8: |z| and phase against frequency (Hz); a horizontal line at the bound k_s.

    measured: {label: z at `frequency`}; ideal: {label: (frequencies, z)} drawn dashed;
    magnitudes: {label: |.| at `frequency`} drawn in the magnitude plot only.
    """
    fig, (ax_m, ax_p) = plt.subplots(2, 1, figsize=(7.5, 7.0), sharex=True)
    for name, z in measured.items():
        ax_m.plot(frequency, np.abs(z), "o-", label=name)
        ax_p.plot(frequency, np.degrees(np.angle(z)), "o-", label=name)
    for name, mag in (magnitudes or {}).items():
        ax_m.plot(frequency, mag, "s:", label=name)
    for name, (f, z) in ideal.items():
        ax_m.plot(f, np.abs(z), "--", label=name)
        ax_p.plot(f, np.degrees(np.angle(z)), "--", label=name)
    ax_m.axhline(bound, color="r", lw=1.5, label=f"bound k_s_la = {bound:g} N/m")
    ax_m.set_xscale("log")
    ax_m.set_yscale("log")
    ax_m.set_ylabel("|z_app| (N/m)")
    ax_m.grid(True, which="both", alpha=0.3)
    ax_m.legend(fontsize=7)
    ax_m.set_title(title)
    ax_p.set_xlabel("frequency (Hz)")
    ax_p.set_ylabel("phase (deg)")
    ax_p.grid(True, which="both", alpha=0.3)
    return _save(fig, path)


def _edges(values: Vec) -> Vec:
    """Cell edges of log-spaced centres: geometric midpoints, the ends mirrored."""
    v = np.asarray(values, dtype=np.float64)
    if v.size == 1:
        return np.array([v[0] / 1.2, v[0] * 1.2])
    mid = np.sqrt(v[1:] * v[:-1])
    return np.concatenate(([v[0] ** 2 / mid[0]], mid, [v[-1] ** 2 / mid[-1]]))


def design_map_plot(path: Path, *, title: str, k_s_la: Vec, m_vd: Vec,
                    status: Mapping[str, NDArray[np.object_]], statuses: Sequence[str],
                    limits: Mapping[str, Mapping[str, Mapping[str, object]]],
                    bound: tuple[Vec, Vec], travel_mm: float, bound_label: str) -> Path:
    """The design map, one panel per compensator: x m_vd, y k_s_la (both log), each cell
    coloured by its status (statuses[0] is the feasible one), the limiting-stiffness
    boundary (saturation or instability) and the travel's lower limit as step lines
    between cells, and the analytic bound (m, k) as a curve."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch
    colours = ["#4caf50", "#ffb300", "#e53935", "#8e99a8"][:len(statuses)]
    cmap = ListedColormap(colours)
    modes = list(status)
    fig, axes = plt.subplots(1, len(modes), figsize=(max(7.0, 5.4 * len(modes)), 5.0),
                             squeeze=False,
                             sharey=True)
    xe, ye = _edges(m_vd), _edges(k_s_la)
    for ax, mode in zip(axes[0], modes, strict=True):
        codes = np.vectorize(lambda s: statuses.index(s))(status[mode]).astype(float)
        ax.pcolormesh(xe, ye, codes.T, cmap=cmap, vmin=-0.5, vmax=len(statuses) - 0.5,
                      edgecolors="white", linewidth=0.5)
        up, low = [], []
        for m in m_vd:
            lim = limits[mode][f"{m:.6g}"]
            first_bad = lim["k_first_saturated_or_unstable"]
            j = (int(np.searchsorted(k_s_la, float(first_bad)))  # type: ignore[arg-type]
                 if first_bad is not None else len(k_s_la))
            up.append(ye[j])
            lower = lim["k_lower_travel"]
            low.append(ye[int(np.searchsorted(k_s_la, float(lower)))]  # type: ignore[arg-type]
                       if lower is not None else ye[-1])
        ax.stairs(up, xe, baseline=None, color="black", linewidth=2.2,
                  label="limit: saturation / instability")
        ax.stairs(low, xe, baseline=None, color="black", linewidth=2.2, linestyle="--",
                  label=f"limit: {travel_mm:g} mm travel")
        bm, bk = bound
        ax.plot(bm, bk, color="#1e40af", linewidth=2.0, label=bound_label)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlim(xe[0], xe[-1])
        ax.set_ylim(ye[0], ye[-1])
        _log_ticks(ax, "x")
        _log_ticks(ax, "y")
        ax.set_xlabel("m_vd (kg)")
        ax.set_title(mode, fontsize=10)
    axes[0][0].set_ylabel("k_s_la (N/m)")
    handles = [Patch(color=c, label=s) for c, s in zip(colours, statuses, strict=True)]
    line_handles, _ = axes[0][0].get_legend_handles_labels()
    fig.legend(handles=handles + line_handles, loc="lower center",
               ncol=3, fontsize=8, frameon=False)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout(rect=(0, 0.14, 1, 1))
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path
