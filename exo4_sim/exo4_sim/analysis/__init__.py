"""exo4-analyze: Table 2 metrics and Fig. 15 / Fig. 16 style plots from trial bags.

Roles: `reading` (bags to time series), `table2` (the numbers), `formatting` (text, JSON,
output folders), `cli` (the command line).  Topics, time axis and outputs:
docs/reference/analysis.md.
"""

from ..analysis_plots import plot_fig15, plot_fig16
from .cli import build_parser, main
from .formatting import format_table, fresh_folder
from .reading import METADATA_TOPIC, AnalysisError, Series, TrialData, read_trial
from .table2 import AnalysisOptions, TrialResult, analyze, analyze_trial, compare

__all__ = ["AnalysisError", "Series", "TrialData", "AnalysisOptions", "TrialResult",
           "read_trial", "analyze_trial", "compare", "analyze", "format_table",
           "plot_fig15", "plot_fig16", "fresh_folder", "main", "build_parser",
           "METADATA_TOPIC"]
