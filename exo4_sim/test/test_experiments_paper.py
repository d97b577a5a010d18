"""The paper's Section 5 claims as tests, under the paper's own conditions, on the quick sweeps.

The Section 5 runs use the "paper" plant profile (exo4_sim.profiles, rig.yaml
sim_profiles.paper: pure springs, no gear loss, nominal plant, 10 V = Table C4's rated
torque, same-tick q_r), rig.yaml's current-loop design, no noise, no trips (the Simulink
study had neither; the 10 V saturation always acts), --quick sweeps.  A claim is checked
only on runs that SETTLED (runs.summary "settled": over the last 0.3 s no command
saturates and no joint moves faster than 0.1 rad/s, the human being still): a run that
ends in a limit cycle says nothing about the steady behaviour the figures show.  Fig. 10
and Fig. 11 also ask for no saturation at all, as the paper says.

At the paper's 20 deg step every claim fails on that condition (strict xfails with the
numbers measured when they were written; the assertion prints the current ones).  The
mechanism, measured (docs/section5.md): c(s) designed for drive + link at 130 rad/s
(needed by the impedance law at m_vd 0.5 kg, min_joint_bandwidth) is ~2.3e4 Nm/rad
stiff on q1, so ~0.8 mrad of tracking error asks for the rated 18 Nm; the 20 deg step
of all four human joints in 0.4 s (1.75 rad/s peak) saturates q1, the saturated joint
loop falls below the bandwidth the position-form impedance law needs, and the loop
falls into a ~4 Hz limit cycle (q1 bang-bang at +/-10 V) that outlasts the step.  It
persists with 1.3x and 2x the rated torque and without the same-tick q_r; at 15 deg
(1245 N/m, m_vd 0.5 kg, the one run checked) and at 10 and 5 deg the runs settle.  At
5 deg (OPT5) every claim holds.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pytest
from exo4_sim.experiments import EXPERIMENTS, Options, RunResult, RunSpec, run_specs
from exo4_sim.experiments.catalogue import IMPEDANCE_TOLERANCE, QUICK, _step

from exo4_description.config import load_rig

# Generous: the module's ~35 quick runs take ~2 min on 2 idle cores, far longer when the
# machine is shared; the timeout only ends a hung run.
pytestmark = pytest.mark.timeout(3600)

OPT = Options(quick=True)                 # 20 deg, the paper's step
OPT5 = Options(quick=True, step_deg=5.0)
_NAMES = ("fig7", "fig8", "fig9", "fig11")   # fig10's runs are fig7's
RATED = load_rig().joints.tau_rated


@pytest.fixture(scope="module")
def results() -> Mapping[RunSpec, RunResult]:
    """Every run the claims below need, once, on two worker processes."""
    specs = [spec for opt in (OPT, OPT5) for name in _NAMES
             for spec in EXPERIMENTS[name].specs(opt)]
    specs += EXPERIMENTS["impedance"].specs(OPT)
    return run_specs(list(dict.fromkeys(specs)), jobs=2, progress=False)


def _valid(r: RunResult, *, no_saturation: bool = False) -> bool:
    s = r.summary
    ok = s["settled"] and not (s["hit_stop_la"] or s["hit_stop_ua"])
    return bool(ok and (s["sat_fraction"] == 0 or not no_saturation))


def _describe(runs: Mapping[str, RunResult], key: str) -> str:
    return "; ".join(f"{name}: peak {r.summary[key + '_peak']:.4f} N, "
                     f"{'settled' if r.summary['settled'] else 'NOT SETTLED'}, "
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
    assert all(_valid(r) for r in runs.values()), text
    peak = {name: r.summary["f_la_peak"] for name, r in runs.items()}
    for m in (lo_m, hi_m):
        assert peak[f"k{lo_k:g}/m{m:g}"] < peak[f"k{hi_k:g}/m{m:g}"], text
    for k in (lo_k, hi_k):
        assert peak[f"k{k:g}/m{lo_m:g}"] < peak[f"k{k:g}/m{hi_m:g}"], text


def fig8_claim(results: Mapping[RunSpec, RunResult], opt: Options) -> None:
    """Fig. 8: for a given k_f, |f_h_ua| hardly depends on m_vd, and k_s_ua has the much
    stronger effect: at every m_vd the softer k_s_ua gives the lower peak, and the spread
    (max/min) over m_vd at a fixed k_s_ua is smaller than that over k_s_ua at a fixed m_vd."""
    ks, ms = QUICK.k_s_ua, QUICK.m_vd
    runs = {f"k{k:g}/m{m:g}": results[_step(opt, k_s_ua=k, m_vd=m)] for k in ks for m in ms}
    text = _describe(runs, "f_ua")
    print(f"Fig. 8, {opt.step_deg:g} deg step: {text}")
    assert all(_valid(r) for r in runs.values()), text
    peak = {name: r.summary["f_ua_peak"] for name, r in runs.items()}
    over_m = max(max(peak[f"k{k:g}/m{m:g}"] for m in ms) / min(peak[f"k{k:g}/m{m:g}"]
                                                             for m in ms) for k in ks)
    over_k = min(max(peak[f"k{k:g}/m{m:g}"] for k in ks) / min(peak[f"k{k:g}/m{m:g}"]
                                                             for k in ks) for m in ms)
    for m in ms:
        assert peak[f"k{min(ks):g}/m{m:g}"] < peak[f"k{max(ks):g}/m{m:g}"], text
    assert over_m < over_k, f"spread over m_vd {over_m:.2f}, over k_s_ua {over_k:.2f}; {text}"


def fig9_claim(results: Mapping[RunSpec, RunResult], opt: Options) -> None:
    """Fig. 9: |f_h_ua| falls as k_f rises, and is lower for the lower k_s_ua."""
    lo_k, hi_k = min(QUICK.k_s_ua_fig9), max(QUICK.k_s_ua_fig9)
    lo_f, hi_f = min(QUICK.k_f), max(QUICK.k_f)
    runs = {f"k{k:g}/kf{kf:g}": results[_step(opt, k_s_ua=k, k_f=kf)]
            for k in (lo_k, hi_k) for kf in (lo_f, hi_f)}
    text = _describe(runs, "f_ua")
    print(f"Fig. 9, {opt.step_deg:g} deg step: {text}")
    assert all(_valid(r) for r in runs.values()), text
    peak = {name: r.summary["f_ua_peak"] for name, r in runs.items()}
    for k in (lo_k, hi_k):
        assert peak[f"k{k:g}/kf{hi_f:g}"] < peak[f"k{k:g}/kf{lo_f:g}"], text
    for kf in (lo_f, hi_f):
        assert peak[f"k{lo_k:g}/kf{kf:g}"] < peak[f"k{hi_k:g}/kf{kf:g}"], text


def fig10_claim(results: Mapping[RunSpec, RunResult], opt: Options) -> None:
    """Fig. 10: every joint's peak load torque under Table C4's rated torque at every
    k_s_la of the quick sweep, without saturating."""
    lines = []
    for k in QUICK.k_s_la:
        r = results[_step(opt, k_s_la=k)]
        peak = np.asarray(r.summary["tau_L_peak"])
        lines.append((k, r, peak))
    text = "; ".join(f"k_s_la {k:g}: peak tau_L {peak.round(1).tolist()} Nm, "
                     f"{'settled' if r.summary['settled'] else 'NOT SETTLED'}, sat "
                     f"{100 * r.summary['sat_fraction']:.0f} %" for k, r, peak in lines)
    print(f"Fig. 10, {opt.step_deg:g} deg step: {text} (rated {RATED.tolist()})")
    for _, r, peak in lines:
        assert _valid(r, no_saturation=True), text
        assert np.all(peak < RATED), text


def fig11_claim(results: Mapping[RunSpec, RunResult], opt: Options) -> None:
    """Fig. 11: DOB-DLTC gives a lower |f_h_la| than the SLTC, the SLTC lower than no
    compensator, at every k_s_la, without saturating."""
    for k in QUICK.k_s_la:
        runs = {mode: results[_step(opt, k_s_la=k, mode=mode)]
                for mode in ("dob_dltc", "sltc", "none")}
        text = f"k_s_la {k:g}, {opt.step_deg:g} deg step: " + _describe(runs, "f_la")
        print(f"Fig. 11: {text}")
        assert all(_valid(r, no_saturation=True) for r in runs.values()), text
        peak = {mode: r.summary["f_la_peak"] for mode, r in runs.items()}
        assert peak["dob_dltc"] < peak["sltc"] < peak["none"], text


_AT_20 = ("paper profile, 20 deg (module docstring): every quick run ends in the q1 limit "
          "cycle (not settled, 45-64 % of the ticks at 10 V, q1 bang-bang at ~4 Hz)")


@pytest.mark.xfail(strict=True, reason=_AT_20 + "; the orderings themselves hold in the "
                   "peaks (312/1245 N/m: 10.1/27.5 N at m_vd 0.5, 11.4/34.8 N at 2)")
def test_fig7_at_20_deg(results) -> None:  # type: ignore[no-untyped-def]
    fig7_claim(results, OPT)


@pytest.mark.xfail(strict=True, reason=_AT_20 + "; 11.7/10.8 N at 312 N/m, 32.5/31.7 N at "
                   "1245 N/m for m_vd 0.5/2")
def test_fig8_at_20_deg(results) -> None:  # type: ignore[no-untyped-def]
    fig8_claim(results, OPT)


@pytest.mark.xfail(strict=True, reason=_AT_20 + "; k_f = 2 lowers |f_ua| (10.7 against "
                   "12.9 N at 312 N/m, 25.7 against 45.2 N at 1245 N/m)")
def test_fig9_at_20_deg(results) -> None:  # type: ignore[no-untyped-def]
    fig9_claim(results, OPT)


@pytest.mark.xfail(strict=True, reason=_AT_20 + "; q1 peaks at its rated 18 Nm (18.6), q2 "
                   "at 28-37 Nm against 40")
def test_fig10_at_20_deg(results) -> None:  # type: ignore[no-untyped-def]
    fig10_claim(results, OPT)


@pytest.mark.xfail(strict=True, reason=_AT_20 + "; the three compensators end in the same "
                   "limit cycle (peak |f_la| 10.0-10.1 N at 312 N/m, 27.5-27.9 N at 1245)")
def test_fig11_at_20_deg(results) -> None:  # type: ignore[no-untyped-def]
    fig11_claim(results, OPT)


def test_fig7_at_5_deg(results) -> None:  # type: ignore[no-untyped-def]
    """Measured: peak |f_la| 1.71/2.05 N at m_vd 0.5 and 2.29/6.56 N at 2, 312/1245 N/m."""
    fig7_claim(results, OPT5)


def test_fig8_at_5_deg(results) -> None:  # type: ignore[no-untyped-def]
    """Measured: peak |f_ua| 2.49/2.72 N at 312 N/m, 7.11/7.89 N at 1245 N/m, m_vd 0.5/2."""
    fig8_claim(results, OPT5)


def test_fig9_at_5_deg(results) -> None:  # type: ignore[no-untyped-def]
    """Measured: peak |f_ua| 2.90 -> 2.20 N at 312 N/m, 11.6 -> 5.1 N at 1245 N/m, k_f 0 -> 2."""
    fig9_claim(results, OPT5)


def test_fig10_at_5_deg(results) -> None:  # type: ignore[no-untyped-def]
    """Measured: 7.0-7.1, 23.9, 13.5-13.6, 2.3-2.4 Nm against 18, 40, 40, 18 Nm."""
    fig10_claim(results, OPT5)


def test_fig11_at_5_deg(results) -> None:  # type: ignore[no-untyped-def]
    """Measured: none 1.78/5.43 N; the SLTC and the DOB-DLTC within 1 % of each other
    (1.71/2.06 against 1.71/2.05 N; at 312 N/m the DOB-DLTC is lower in the third
    decimal only): with rig.yaml's DLTC cut-off of 30 rad/s, n_Dc q_Dc is its static gain
    across the band, so the two differ by the DOB only.  The margin is that narrow; a
    change of the design that swaps them is a finding, not noise (the runs are
    deterministic)."""
    fig11_claim(results, OPT5)


def test_apparent_impedance_stays_below_support_stiffness(results) -> None:  # type: ignore[no-untyped-def]
    """Sec. 8, eq. (29) (rig profile): |z_app| <= k_s_la (5 % tolerance) at every
    measured frequency."""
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
