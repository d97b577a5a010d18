"""The paper's Section 5 claims as tests, under the paper's own conditions, on the quick sweeps.

The Section 5 runs use the "paper" plant profile (exo4_sim.profiles, rig.yaml
sim_profiles.paper: pure springs, no gear loss, nominal plant, linear drives of eqs.
(10)-(11) with no command limit, 10 V = Table C4's rated torque, same-tick q_r),
rig.yaml's current-loop design, no noise, no trips, --quick sweeps (3 s trials).  The
default cell of the assumptions (docs/design/section5.md): the mid-range start pose, all four
human joints stepped together, the 0.4 s Hann-velocity rise (5 Hz).  A claim is checked
only on runs that SETTLED (runs.summary "settled": over the last 0.3 s no |i_r| at or
above 10 V and no joint faster than 0.1 rad/s).  Fig. 10 and Fig. 11 also ask that no
command reach 10 V (the rated torque) at all, as the paper says.

At 20 deg Figs. 7-9 hold.  Figs. 10 and 11 are strict xfails for a physical reason: to
follow the step exactly, q1 needs 21.3 Nm (eq. 2 along the human's motion, the
runs' tau_exact_peak) against its rated 18 Nm, so no controller that follows the human
stays under the rating; the law asks for 38-56 Nm.  At 5 deg (OPT5) every claim holds.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from exo4_sim.experiments import EXPERIMENTS, Options, RunResult, RunSpec, run_specs
from exo4_sim.experiments.catalogue import IMPEDANCE_TOLERANCE, QUICK
from exo4_sim.experiments.catalogue.base import _step
from testkit.rig import RIG

# Generous: the module's ~35 quick runs take ~2 min on 2 idle cores, far longer when the
# machine is shared; the timeout only ends a hung run.
pytestmark = pytest.mark.timeout(3600)
# The tests on `results`: its ~35 runs take minutes (the two step runs below, seconds).
SWEEP = pytest.mark.slow

OPT = Options(quick=True)                 # 20 deg, the paper's step
OPT5 = Options(quick=True, step_deg=5.0)
_NAMES = ("fig7", "fig8", "fig9", "fig11")   # fig10's runs are fig7's
RATED = RIG.joints.tau_rated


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


@dataclass(frozen=True)
class GridClaim:
    """A figure's claim on the peak support force over a grid of two swept parameters."""
    force: str                                   # "f_la" or "f_ua": the summary's *_peak
    grid: tuple[tuple[str, tuple[float, ...]], tuple[str, tuple[float, ...]]]
    rises: Mapping[str, bool]    # parameter -> the peak rises (True) or falls (False)
                                 # from its lowest to its highest value, at every value of
                                 # the other parameter
    flatter: tuple[str, str] | None = None       # (a, b): the spread of the peak (max/min)
                                                 # along a at any b is below that along b


def _ends(values: tuple[float, ...]) -> tuple[float, ...]:
    return (min(values), max(values))


# Fig. 7: |f_h_la| falls as k_s_la falls and as m_vd falls.
# Fig. 8: for a given k_f, |f_h_ua| hardly depends on m_vd and k_s_ua has the much stronger
#   effect: at every m_vd the softer k_s_ua gives the lower peak, and the spread over m_vd
#   at a fixed k_s_ua is smaller than that over k_s_ua at a fixed m_vd.
# Fig. 9: |f_h_ua| falls as k_f rises, and is lower for the lower k_s_ua.
CLAIMS = {
    "fig7": GridClaim("f_la", (("k_s_la", _ends(QUICK.k_s_la)), ("m_vd", _ends(QUICK.m_vd))),
                      rises={"k_s_la": True, "m_vd": True}),
    "fig8": GridClaim("f_ua", (("k_s_ua", QUICK.k_s_ua), ("m_vd", QUICK.m_vd)),
                      rises={"k_s_ua": True}, flatter=("m_vd", "k_s_ua")),
    "fig9": GridClaim("f_ua", (("k_s_ua", _ends(QUICK.k_s_ua_fig9)), ("k_f", _ends(QUICK.k_f))),
                      rises={"k_s_ua": True, "k_f": False}),
}


def grid_claim(figure: str, results: Mapping[RunSpec, RunResult], opt: Options) -> None:
    """CLAIMS[figure] on the settled runs of its grid (peak over the trial)."""
    claim = CLAIMS[figure]
    (a, a_values), (b, b_values) = claim.grid
    runs = {(va, vb): results[_step(opt, **{a: va, b: vb})]
            for va in a_values for vb in b_values}
    text = _describe({f"{a} {va:g}/{b} {vb:g}": r for (va, vb), r in runs.items()}, claim.force)
    print(f"Fig. {figure[3:]}, {opt.step_deg:g} deg step: {text}")
    assert all(_valid(r) for r in runs.values()), text
    peak = {key: r.summary[claim.force + "_peak"] for key, r in runs.items()}

    def at(name: str, value: float, other: float) -> float:
        return peak[(value, other)] if name == a else peak[(other, value)]

    for name, rises in claim.rises.items():
        values, others = (a_values, b_values) if name == a else (b_values, a_values)
        for other in others:
            lo, hi = at(name, min(values), other), at(name, max(values), other)
            assert (lo < hi) if rises else (hi < lo), text
    if claim.flatter is not None:
        flat, steep = claim.flatter
        flat_values, steep_values = (a_values, b_values) if flat == a else (b_values, a_values)
        over_flat = max(max(at(flat, v, w) for v in flat_values) /
                        min(at(flat, v, w) for v in flat_values) for w in steep_values)
        over_steep = min(max(at(steep, w, v) for w in steep_values) /
                         min(at(steep, w, v) for w in steep_values) for v in flat_values)
        assert over_flat < over_steep, (f"spread over {flat} {over_flat:.2f}, over {steep} "
                                        f"{over_steep:.2f}; {text}")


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


_PHYSICAL = ("physics, not the controller: following the 20 deg step of all four joints in "
             "0.4 s from mid-range exactly needs 21.3 Nm of q1 (eq. 2 along the human's "
             "motion) against its rated 18 Nm, so a command at or above 10 V cannot be avoided")


# Measured (peaks over the trial, every run settled):
#   fig7 20 deg: |f_la| 6.31/9.24 N at 312 N/m and 11.9/24.2 N at 1245 N/m, m_vd 0.5/2
#   fig8 20 deg: |f_ua| 8.39/9.17 N at 312 N/m, 24.9/27.9 N at 1245 N/m, m_vd 0.5/2
#   fig9 20 deg: |f_ua| 9.45 -> 7.55 N at 312 N/m, 37.4 -> 18.5 N at 1245 N/m, k_f 0 -> 2
#   fig7 5 deg:  |f_la| 1.71/2.05 N at m_vd 0.5 and 2.29/6.56 N at 2, 312/1245 N/m
#   fig8 5 deg:  |f_ua| 2.49/2.72 N at 312 N/m, 7.11/7.89 N at 1245 N/m, m_vd 0.5/2
#   fig9 5 deg:  |f_ua| 2.90 -> 2.20 N at 312 N/m, 11.6 -> 5.1 N at 1245 N/m, k_f 0 -> 2
@SWEEP
@pytest.mark.parametrize("opt", [pytest.param(OPT, id="20deg"), pytest.param(OPT5, id="5deg")])
@pytest.mark.parametrize("figure", sorted(CLAIMS))
def test_the_peak_support_force_orders_as_the_figure_says(
        results: Mapping[RunSpec, RunResult], figure: str, opt: Options) -> None:
    """Figs. 7-9 at the paper's 20 deg step and at 5 deg: the peak support force over the
    figure's grid of settled runs orders as CLAIMS says."""
    grid_claim(figure, results, opt)


@SWEEP
@pytest.mark.xfail(strict=True, reason=_PHYSICAL + "; measured: q1 peaks at 38.3 / 55.6 Nm "
                   "(312 / 1245 N/m), q2-q4 at 29.4, 24.8, 4.1 Nm, under 40, 40, 18; 6 % of "
                   "the ticks at or above 10 V")
def test_fig10_at_20_deg(results) -> None:  # type: ignore[no-untyped-def]
    fig10_claim(results, OPT)


@SWEEP
@pytest.mark.xfail(strict=True, reason=_PHYSICAL + "; the paper's condition 'without "
                   "saturating' fails on every mode (6 % of the ticks at or above 10 V); the "
                   "peaks, 6.31 / 6.30 / 6.24 N at 312 N/m for DOB-DLTC / SLTC / none, do not "
                   "order as claimed either")
def test_fig11_at_20_deg(results) -> None:  # type: ignore[no-untyped-def]
    fig11_claim(results, OPT)


@SWEEP
def test_fig10_at_5_deg(results) -> None:  # type: ignore[no-untyped-def]
    """Measured: 7.0-7.1, 23.9, 13.5-13.6, 2.3-2.4 Nm against 18, 40, 40, 18 Nm."""
    fig10_claim(results, OPT5)


@SWEEP
def test_fig11_at_5_deg(results) -> None:  # type: ignore[no-untyped-def]
    """Measured: none 1.78/5.43 N; the SLTC and the DOB-DLTC within 1 % of each other
    (1.71/2.06 against 1.71/2.05 N; at 312 N/m the DOB-DLTC is lower in the third
    decimal only): with rig.yaml's DLTC cut-off of 30 rad/s, n_Dc q_Dc is its static gain
    across the band, so the two differ by the DOB only.  The margin is that narrow; a
    change of the design that swaps them is a finding, not noise (the runs are
    deterministic)."""
    fig11_claim(results, OPT5)


@SWEEP
def test_apparent_impedance_stays_below_support_stiffness(results) -> None:  # type: ignore[no-untyped-def]
    """Sec. 8, eq. (29) (rig profile): |z_app| <= k_s_la (5 % tolerance) at every
    measured frequency."""
    from exo4_sim.experiments.catalogue.impedance_study import _sine_spec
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


@pytest.mark.parametrize("profile", ["rig", "paper_rated"])
def test_a_saturating_20_deg_step_settles(profile: str) -> None:
    """With its command clamp (10 V) and supervision off, the 20 deg step saturates during
    the rise and then recovers: the realizable reference (exo4_control.planner) leaves no
    sustained saturation after the rise, the run settles and the tail is at rest; without
    it (the paper's free-running q_r) the same runs ended in a ~4 Hz limit cycle at 10 V
    (83-98 % of the tail's ticks, docs/design/section5.md)."""
    spec = RunSpec(kind="step", profile=profile, supervise=False, duration=3.0)
    s = run_specs([spec], jobs=1, progress=False)[spec].summary
    text = (f"sat {100 * s['sat_fraction']:.1f} % overall, {100 * s['sat_fraction_tail']:.1f} "
            f"% in the tail, tail |dq| {s['dq_tail_peak']:.3f} rad/s")
    print(f"{profile}: {text}")
    assert s["sat_fraction"] > 0, "the step should saturate during the rise: " + text
    assert s["settled"] and s["sat_fraction_tail"] == 0, text


def _fake_results(figure: str, opt: Options, weight: Mapping[str, float]) -> dict[Any, Any]:
    """The runs of CLAIMS[figure]'s grid, settled, with the peak prod(value ** weight)."""
    claim = CLAIMS[figure]
    (a, a_values), (b, b_values) = claim.grid
    return {_step(opt, **{a: va, b: vb}): SimpleNamespace(summary={
        "settled": True, "hit_stop_la": False, "hit_stop_ua": False, "sat_fraction": 0.0,
        claim.force + "_peak": (1.0 + va) ** weight[a] * (1.0 + vb) ** weight[b]})
        for va in a_values for vb in b_values}


@pytest.mark.parametrize("figure", sorted(CLAIMS))
def test_each_grid_claim_holds_on_its_order_and_fails_on_any_other(figure: str) -> None:
    """grid_claim accepts peaks ordered as CLAIMS says and refuses each reversal, and a
    'flatter' parameter that is the steeper one (the table's assertions can fail)."""
    claim = CLAIMS[figure]
    (a, _), (b, _) = claim.grid
    good = {name: (1.0 if claim.rises[name] else -1.0) if name in claim.rises else 0.01
            for name in (a, b)}
    grid_claim(figure, _fake_results(figure, OPT, good), OPT)
    for name in claim.rises:
        with pytest.raises(AssertionError):
            grid_claim(figure, _fake_results(figure, OPT, {**good, name: -good[name]}), OPT)
    if claim.flatter is not None:
        flat, steep = claim.flatter
        swapped = {flat: 1.0, steep: 0.01 * good[steep]}
        with pytest.raises(AssertionError, match="spread"):
            grid_claim(figure, _fake_results(figure, OPT, swapped), OPT)
