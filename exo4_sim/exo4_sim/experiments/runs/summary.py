"""A run's summary numbers, full-rate series and decimated traces from its recording.

All from the plant's truth unless named `_meas`; the definitions: docs/design/runs.md.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...exact_following import exact_following_torque
from ...metrics import Circle, circle_distance, saturation_fraction
from ...trials import CircleMotion, Trial
from ..closed_loop import Recording
from .fit import fit_fundamental
from .spec import (
    DECIMATE,
    SETTLED_DQ,
    TAIL,
    RunSpec,
    nominal_model,
    nominal_rig,
    sine_window,
    spec_profile,
)

__all__ = ["summarise"]

Vec = NDArray[np.float64]
_SAT_TOL = 0.01      # V (exo4_sim.metrics.SATURATION_TOL)


def _norm(x: Vec) -> Vec:
    return np.asarray(np.linalg.norm(x, axis=1), dtype=np.float64)


def _peak_deflection(delta: Vec) -> float:
    finite = delta[np.all(np.isfinite(delta), axis=1)]
    return float(np.abs(finite).max()) if finite.size else 0.0


def summarise(spec: RunSpec, trial: Trial, rec: Recording) -> tuple[dict[str, Any],
                                                                   dict[str, Vec],
                                                                   dict[str, Vec]]:
    """(summary, series, traces) of a recording (docs/design/runs.md for the definitions)."""
    rig = nominal_rig()
    f_la, f_ua = _norm(rec.f_la), _norm(rec.f_ua)
    f_la_meas = _norm(rec.f_e_la)
    i_norm = _norm(rec.i_r)
    travel_la, travel_ua = rig.lower_arm.travel, rig.upper_arm.travel
    stops = spec_profile(spec).support_stops
    defl_la, defl_ua = _peak_deflection(rec.delta_la), _peak_deflection(rec.delta_ua)
    disabled = np.flatnonzero(~rec.drive_enabled)
    s: dict[str, Any] = {
        "duration_s": float(rec.n * rec.t_s),
        "f_la_peak": float(f_la.max()), "f_la_rms": float(np.sqrt(np.mean(f_la**2))),
        "f_ua_peak": float(f_ua.max()), "f_ua_rms": float(np.sqrt(np.mean(f_ua**2))),
        "f_la_meas_rms": float(np.sqrt(np.mean(f_la_meas**2))),
        "tau_L_peak": np.abs(rec.tau_L_true).max(axis=0).tolist(),
        "tau_L_meas_peak": np.abs(rec.tau_L).max(axis=0).tolist(),
        "i_r_peak": np.abs(rec.i_r).max(axis=0).tolist(),
        "sat_fraction": saturation_fraction(rec.i_r, limit=float(rig.drives[0].v_c_max),
                                            tol=_SAT_TOL),
        "dq_peak": np.abs(rec.dq_true).max(axis=0).tolist(),
        "defl_la_peak": defl_la, "defl_ua_peak": defl_ua,
        "hit_stop_la": bool(stops and defl_la > travel_la),
        "hit_stop_ua": bool(stops and defl_ua > travel_ua),
        "beyond_travel_la": bool(defl_la > travel_la),
        "beyond_travel_ua": bool(defl_ua > travel_ua),
        "trips": list(rec.trips),
        "t_disabled": float(rec.t[disabled[0]]) if disabled.size else None,
        "planner_invalid_ticks": int(np.sum(~rec.planner_valid)),
    }
    tail = rec.t >= rec.t[-1] - TAIL
    s["sat_fraction_tail"] = saturation_fraction(rec.i_r[tail],
                                                 limit=float(rig.drives[0].v_c_max),
                                                 tol=_SAT_TOL)
    s["dq_tail_peak"] = float(np.abs(rec.dq_true[tail]).max())
    # Only the step trials end at rest (the human still); elsewhere "settled" is None.
    s["settled"] = (bool(s["sat_fraction_tail"] == 0 and s["dq_tail_peak"] < SETTLED_DQ)
                    if spec.kind == "step" else None)
    series: dict[str, Vec] = {}
    dec = slice(None, None, DECIMATE * spec.planner_every(rig.t_s))
    traces: dict[str, Vec] = {"t": rec.t[dec]}
    if spec.kind == "kuka":
        motion = trial.motion
        assert isinstance(motion, CircleMotion)
        circle = Circle(center=motion.centre, radius=motion.radius)
        on = rec.t >= motion.t0
        s.update({"x_hat_err_rms": None, "x_hat_err_max": None, "x_h_err_max": None,
                  "circle_center": motion.centre.tolist(), "circle_radius": motion.radius})
        if on.any():          # None: the run ended before the circle started (at rest)
            dist = circle_distance(rec.x_hat_h_la[on], circle)
            dist_true = circle_distance(rec.x_h_la[on], circle)
            s.update({"x_hat_err_rms": float(np.sqrt(np.mean(dist**2))),
                      "x_hat_err_max": float(dist.max()),
                      "x_h_err_max": float(dist_true.max())})
        series.update({"f_la": f_la, "f_la_meas": f_la_meas, "i_r_norm": i_norm})
        traces.update({"x_hat_h_la": rec.x_hat_h_la[dec], "x_h_la": rec.x_h_la[dec],
                       "f_la": f_la[dec], "f_la_meas": f_la_meas[dec], "i_r_norm": i_norm[dec]})
    elif spec.kind == "circle":
        ref = trial.reference
        assert ref is not None
        x_ref = np.array([ref.state(float(t))[0] for t in rec.t])
        err = _norm(rec.x_la - x_ref)
        after = rec.t >= ref.t0 + ref.ramp
        s.update({"err_rms": float(np.sqrt(np.mean(err[after]**2))),
                  "err_max": float(err[after].max()), "err_mean": float(err[after].mean())})
        live = after & rec.drive_enabled     # until a trip, if any
        s["err_rms_enabled"] = float(np.sqrt(np.mean(err[live]**2))) if live.any() else None
        s["err_max_enabled"] = float(err[live].max()) if live.any() else None
        traces.update({"x_la": rec.x_la[dec], "x_ref": x_ref[dec], "err": err[dec],
                       "tau_L": rec.tau_L[dec], "i_r": rec.i_r[dec]})
    elif spec.kind == "sine":
        t_fit, _ = sine_window(spec)
        win = rec.t >= t_fit - 1e-9
        F = fit_fundamental(rec.t[win], rec.f_la[win], spec.frequency)          # (3,) N
        X = complex(fit_fundamental(rec.t[win], rec.x_h_la[win, spec.axis],
                                    spec.frequency))                            # m
        s.update({"F_re": F.real.tolist(), "F_im": F.imag.tolist(),
                  "X_re": X.real, "X_im": X.imag})
    else:
        traces.update({"f_la": f_la[dec], "f_ua": f_ua[dec], "tau_L": rec.tau_L_true[dec],
                       "i_r": rec.i_r[dec]})
        before = rec.t < spec.t_step
        # Fig. 10's physical bound (exo4_sim.exact_following), at the planner's rate.
        s["tau_exact_peak"] = np.abs(exact_following_torque(
            trial, nominal_model(), rec.t[dec])).max(axis=0).tolist()
        s["f_la_peak_before_step"] = float(f_la[before].max()) if before.any() else 0.0
        s["f_ua_peak_before_step"] = float(f_ua[before].max()) if before.any() else 0.0
    return s, series, traces


