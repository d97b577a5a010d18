"""Fig. 15 / Fig. 16 style plots of analysed trials (exo4-analyze writes them)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import metrics

if TYPE_CHECKING:
    from .analysis import TrialResult

__all__ = ["plot_fig15", "plot_fig16"]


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
