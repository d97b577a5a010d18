"""One simulated run: a plain, picklable `RunSpec` in, a `RunResult` of numbers out.

Roles: `spec` (RunSpec, RunResult, the nominal rig and model), `builder` (the closed
loop of a spec, `execute`), `fit` (fundamental fit), `summary` (the numbers of a run).
"""

from .builder import build_loop, build_trial, execute
from .fit import fit_fundamental
from .spec import (
    DECIMATE,
    KINDS,
    SETTLED_DQ,
    TAIL,
    TARE_SAMPLES,
    RunResult,
    RunSpec,
    check_imperfections,
    check_step_deg,
    nominal_model,
    nominal_rig,
    sine_window,
    spec_profile,
)
from .summary import summarise

__all__ = ["RunSpec", "RunResult", "execute", "build_trial", "build_loop", "nominal_rig",
           "nominal_model", "fit_fundamental", "KINDS", "TARE_SAMPLES", "DECIMATE", "TAIL",
           "SETTLED_DQ", "check_step_deg", "check_imperfections", "sine_window",
           "spec_profile", "summarise"]
