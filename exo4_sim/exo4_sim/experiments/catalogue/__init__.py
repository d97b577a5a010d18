"""The experiments: which runs reproduce each of the paper's figures, and their reports.

Each `Experiment` turns `Options` into `RunSpec`s (`specs`) and the finished runs into a
`Report` (a summary table, a JSON-ready dict and PNG files).  Roles: `base`, `section5`
(Figs. 7-11), `rig_trials` (KUKA trial, imperfections, Fig. 17), `impedance_study`
(Section 8).  Per-experiment defaults and the plotted scalars: docs/design/catalogue.md.
"""

from __future__ import annotations

from .base import FULL, IMPEDANCE_TOLERANCE, QUICK, Experiment, Options, Report, Sweeps
from .impedance_study import _impedance_report, _impedance_specs
from .rig_trials import (
    _fig17_report,
    _fig17_specs,
    _imperfections_report,
    _imperfections_specs,
    _kuka_report,
    _kuka_specs,
)
from .section5 import (
    _fig7_report,
    _fig7_specs,
    _fig8_report,
    _fig8_specs,
    _fig9_report,
    _fig9_specs,
    _fig10_report,
    _fig10_specs,
    _fig11_report,
    _fig11_specs,
)

__all__ = ["Options", "Sweeps", "FULL", "QUICK", "Report", "Experiment", "EXPERIMENTS",
           "STUDIES", "NAMES", "IMPEDANCE_TOLERANCE"]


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
