"""The issue's verification tests: the paper's simulation claims, on the quick sweeps.

All runs use the configured controllers (rig.yaml: DOB-based DLTC with c(s) designed for
drive + link, m_vd 0.5, ...) on the
default plant (documented mismatch), the experiments' own settings (no noise, no trips
for the Section 5 studies), with --quick sweeps.  A claim is checked only in the regime
it is about: a run whose lower- or upper-arm spring went past its 10 mm travel into the
hard stop no longer has the stiffness k_s the claim varies, so every run a claim uses
must stay inside the travel (Fig. 11 also asks for no saturation, as the paper says).

Where the simulation disagrees with the paper the test is xfail(strict=True) with the
numbers measured when it was written and the physical reason; the assertion message
prints the numbers of the current run.  The cause, measured (README "Status"):

   The 20 deg step of all four human joints in 0.4 s asks for more torque than the
   stand-in drives give (q1: ~14 Nm at i_s_max and 72 % gear efficiency); the support
   springs pass their 10 mm travel whatever the compensator, and in the hard stop (a
   spring far stiffer than k_s) the impedance loop needs far more joint bandwidth than
   c(s) has, so the drives then chatter at saturation.

The same claims are also checked at a 5 deg step (OPT5, `exo4-experiment --step-deg 5`),
which the drives follow without saturating and the supports within their travel: there
Figs. 7, 8-9 and 10 hold, and of Fig. 11 DOB-DLTC against none holds while the SLTC
saturates (it is unstable on this arm, README "Status").

With the paper's own design (rig.yaml paper_design, c(s) on the drive alone) the
DOB-DLTC loop is unstable even at rest (the sensed tau_L holds the link's inertial
torque, ~40x the reflected rotor inertia on q1, cancelled ~5/omega_c late); the
apparent-impedance claim failed with it and holds with rig.yaml's design.
"""

from __future__ import annotations

from collections.abc import Mapping

import pytest
from exo4_sim.experiments import EXPERIMENTS, Options, RunResult, RunSpec, run_specs
from exo4_sim.experiments.catalogue import IMPEDANCE_TOLERANCE, QUICK, _step

OPT = Options(quick=True)
# The same Section 5 claims at a 5 deg step: small enough for the stand-in drives (no
# saturation) and for the upper-arm support's travel (~1 mm per degree at k_f = 1:
# 5.2-5.5 mm at 5 deg, past 10 mm from ~10 deg, measured).
OPT5 = Options(quick=True, step_deg=5.0)
_NAMES = ("fig7", "fig9", "fig11", "impedance")
_NAMES5 = ("fig7", "fig9", "fig10", "fig11")


@pytest.fixture(scope="module")
def results() -> Mapping[RunSpec, RunResult]:
    """Every run the claims below need, once, on two worker processes."""
    specs = [spec for name in _NAMES for spec in EXPERIMENTS[name].specs(OPT)]
    specs += [spec for name in _NAMES5 for spec in EXPERIMENTS[name].specs(OPT5)]
    return run_specs(list(dict.fromkeys(specs)), jobs=2, progress=False)


def _in_travel(r: RunResult) -> bool:
    return not (r.summary["hit_stop_la"] or r.summary["hit_stop_ua"])


def _describe(runs: Mapping[str, RunResult], key: str) -> str:
    return "; ".join(f"{name}: peak {r.summary[key + '_peak']:.1f} N, "
                     f"{'in travel' if _in_travel(r) else 'HARD STOP'}, "
                     f"sat {100 * r.summary['sat_fraction']:.0f} %"
                     for name, r in runs.items())


def fig7_claim(results: Mapping[RunSpec, RunResult], opt: Options) -> None:
    """Fig. 7: |f_h_la| falls as k_s_la falls and as m_vd falls (peak over the trial)."""
    lo_k, hi_k = min(QUICK.k_s_la), max(QUICK.k_s_la)
    lo_m, hi_m = min(QUICK.m_vd), max(QUICK.m_vd)
    runs = {f"k{k:g}/m{m:g}": results[_step(opt, k_s_la=k, m_vd=m)]
            for k in (lo_k, hi_k) for m in (lo_m, hi_m)}
    text = _describe(runs, "f_la")
    print(f"Fig. 7, {opt.step_deg:g} deg step: {text}")
    assert all(_in_travel(r) for r in runs.values()), text
    peak = {name: r.summary["f_la_peak"] for name, r in runs.items()}
    for m in (lo_m, hi_m):
        assert peak[f"k{lo_k:g}/m{m:g}"] < peak[f"k{hi_k:g}/m{m:g}"], text
    for k in (lo_k, hi_k):
        assert peak[f"k{k:g}/m{lo_m:g}"] < peak[f"k{k:g}/m{hi_m:g}"], text


def fig9_claim(results: Mapping[RunSpec, RunResult], opt: Options) -> None:
    """Figs. 8, 9: |f_h_ua| falls as k_f rises, and is lower for the lower k_s_ua."""
    lo_k, hi_k = min(QUICK.k_s_ua_fig9), max(QUICK.k_s_ua_fig9)
    lo_f, hi_f = min(QUICK.k_f), max(QUICK.k_f)
    runs = {f"k{k:g}/kf{kf:g}": results[_step(opt, k_s_ua=k, k_f=kf)]
            for k in (lo_k, hi_k) for kf in (lo_f, hi_f)}
    text = _describe(runs, "f_ua")
    print(f"Fig. 9, {opt.step_deg:g} deg step: {text}")
    assert all(_in_travel(r) for r in runs.values()), text
    peak = {name: r.summary["f_ua_peak"] for name, r in runs.items()}
    for k in (lo_k, hi_k):
        assert peak[f"k{k:g}/kf{hi_f:g}"] < peak[f"k{k:g}/kf{lo_f:g}"], text
    for kf in (lo_f, hi_f):
        assert peak[f"k{lo_k:g}/kf{kf:g}"] < peak[f"k{hi_k:g}/kf{kf:g}"], text


def fig11_runs(results: Mapping[RunSpec, RunResult], opt: Options, k: float
               ) -> tuple[dict[str, float], str, bool]:
    """(peak |f_la| per mode, description, every run in travel without saturation)."""
    runs = {mode: results[_step(opt, k_s_la=k, mode=mode)]
            for mode in ("dob_dltc", "sltc", "none")}
    text = f"k_s_la {k:g}, {opt.step_deg:g} deg step: " + _describe(runs, "f_la")
    print(f"Fig. 11: {text}")
    clean = all(_in_travel(r) and r.summary["sat_fraction"] == 0 for r in runs.values())
    return {mode: r.summary["f_la_peak"] for mode, r in runs.items()}, text, clean


@pytest.mark.xfail(strict=True, reason=(
    "physics (module docstring): every quick Fig. 7 run hits the 10 mm hard stop and "
    "saturates (peak |f_la| 404-519 N, 71-73 % of the ticks at 10 V); at k_s_la = 1245 "
    "the m_vd = 0.5 run peaks at 459.2 N against 436.3 N for m_vd = 2"))
def test_fig7_force_falls_with_stiffness_and_desired_mass(results) -> None:  # type: ignore[no-untyped-def]
    fig7_claim(results, OPT)


def test_fig7_at_a_5_deg_step(results) -> None:  # type: ignore[no-untyped-def]
    """Fig. 7's claim holds where the drives and the supports' travel allow it (measured:
    peak |f_la| 1.7/2.7 N at m_vd 0.5 and 2.5/6.7 N at m_vd 2, for 312/1245 N/m)."""
    fig7_claim(results, OPT5)


@pytest.mark.xfail(strict=True, reason=(
    "physics (module docstring): every quick Fig. 9 run hits the hard stop (peak |f_ua| "
    "216-589 N, 72-73 % saturated); k_f = 2 lowers the peak (251/216 N against 569/589 "
    "N at k_f = 0) but k_s_ua = 312 is not below 1245 at k_f = 2 (251 against 216 N)"))
def test_fig9_upper_arm_force_falls_with_k_f_and_lower_stiffness(results) -> None:  # type: ignore[no-untyped-def]
    fig9_claim(results, OPT)


def test_fig9_at_a_5_deg_step(results) -> None:  # type: ignore[no-untyped-def]
    """Figs. 8-9's claim at 5 deg (measured: peak |f_ua| 2.9 -> 2.2 N at 312 N/m and
    11.6 -> 5.2 N at 1245 N/m from k_f = 0 to 2)."""
    fig9_claim(results, OPT5)


def test_fig10_at_a_5_deg_step_the_load_torques_stay_under_the_rated(results) -> None:  # type: ignore[no-untyped-def]
    """Fig. 10: every joint's peak load torque under Table C4's rated torque, at every
    k_s_la of the quick sweep (measured at 5 deg: 7.8-8.8, 25, 14.5-15.2, 2.6 Nm against
    18, 40, 40, 18 Nm; at 20 deg the drives saturate and the arm hits the stops)."""
    import numpy as np

    from exo4_description.config import load_rig
    rated = load_rig().joints.tau_rated
    for k in QUICK.k_s_la:
        r = results[_step(OPT5, k_s_la=k)]
        peak = np.asarray(r.summary["tau_L_peak"])
        print(f"Fig. 10, 5 deg step, k_s_la {k:g}: peak tau_L {peak.round(1).tolist()} Nm")
        assert _in_travel(r) and r.summary["sat_fraction"] == 0, r.summary["sat_fraction"]
        assert np.all(peak < rated), (k, peak.tolist(), rated.tolist())


@pytest.mark.xfail(strict=True, reason=(
    "physics (module docstring): with the configured gains no compensator keeps the "
    "quick step inside the travel without saturating (at k_s_la 312: DOB-DLTC 404 N, "
    "SLTC 432 N, none 416 N peak, all at the hard stop, 72-79 % saturated)"))
def test_fig11_dob_dltc_beats_sltc_beats_none(results) -> None:  # type: ignore[no-untyped-def]
    """Fig. 11: DOB-DLTC gives a lower |f_h_la| than SLTC, SLTC lower than none, at every
    k_s_la, without saturating the actuators."""
    for k in QUICK.k_s_la:
        peak, text, clean = fig11_runs(results, OPT, k)
        assert clean, text
        assert peak["dob_dltc"] < peak["sltc"] < peak["none"], text


def test_fig11_at_a_5_deg_step_dob_dltc_beats_no_compensator(results) -> None:  # type: ignore[no-untyped-def]
    """Fig. 11, the part that holds: at 5 deg the DOB-DLTC gives a lower |f_h_la| than no
    compensator at every k_s_la, both in travel without saturating (measured: 1.7/2.7 N
    against 1.8/4.7 N at 312/1245 N/m)."""
    for k in QUICK.k_s_la:
        peak, text, _ = fig11_runs(results, OPT5, k)
        for mode in ("dob_dltc", "none"):
            r = results[_step(OPT5, k_s_la=k, mode=mode)]
            assert _in_travel(r) and r.summary["sat_fraction"] == 0, text
        assert peak["dob_dltc"] < peak["none"], text


@pytest.mark.xfail(strict=True, reason=(
    "physics (README \"Status\"): the SLTC feeds the link's inertial torque back at full "
    "gain one sample late and is unstable on this arm; at 5 deg it saturates 72-73 % of "
    "the ticks (peak |f_la| 2.3/3.9 N at 312/1245 N/m, between DOB-DLTC and none only "
    "because the force is limited by the saturation)"))
def test_fig11_at_a_5_deg_step_sltc_sits_between(results) -> None:  # type: ignore[no-untyped-def]
    """Fig. 11's SLTC: between DOB-DLTC and no compensator, without saturating."""
    for k in QUICK.k_s_la:
        peak, text, clean = fig11_runs(results, OPT5, k)
        assert clean, text
        assert peak["dob_dltc"] < peak["sltc"] < peak["none"], text


def test_apparent_impedance_stays_below_support_stiffness(results) -> None:  # type: ignore[no-untyped-def]
    """Sec. 8, eq. (29): |z_app| <= k_s_la (5 % tolerance) at every measured frequency."""
    import numpy as np
    from exo4_sim.experiments.catalogue import _sine_spec
    from exo4_sim.experiments.impedance import apparent_impedance
    ratios = []
    for k in QUICK.imp_k_s:
        for a in QUICK.imp_axes:
            for f in QUICK.imp_frequency:
                s = results[_sine_spec(OPT, k, a, f)].summary
                F = np.array(s["F_re"]) + 1j * np.array(s["F_im"])
                z = apparent_impedance(F, complex(s["X_re"], s["X_im"]))[a]
                ratios.append((k, a, f, abs(z) / k, s["sat_fraction"]))
    text = "; ".join(f"k_s {k:g} axis {'xyz'[a]} {f:g} Hz: |z|/k_s {r:.3f} (sat {100 * sf:.0f} %)"
                     for k, a, f, r, sf in ratios)
    print(text)
    assert all(r <= 1 + IMPEDANCE_TOLERANCE for *_, r, _ in ratios), text
