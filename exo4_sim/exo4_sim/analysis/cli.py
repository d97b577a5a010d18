"""exo4-analyze: Table 2 metrics and Fig. 15 / Fig. 16 style plots from trial bags.

    exo4-analyze BAG [BAG ...] [--reference BAG] [--out DIR] [--namespace NS]
                 [--skip S] [--jitter-cutoff HZ] [--saturation-tol V] [--no-plots]

Writes table2.json, table2.txt and the figures into a NEW folder (docs/reference/analysis.md).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from .. import metrics
from ..analysis_plots import plot_fig15, plot_fig16
from .formatting import format_table, fresh_folder, jsonable
from .reading import AnalysisError
from .table2 import AnalysisOptions, analyze

__all__ = ["build_parser", "main"]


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
        files["json"].write_text(json.dumps(jsonable(result), indent=2, sort_keys=True) + "\n")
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
