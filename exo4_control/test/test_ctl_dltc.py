"""Test 4: the DLTC fits the drive model (eqs. 12-14); the SLTC gain is N_Dc_f(0)."""

from __future__ import annotations

import numpy as np
import pytest
from exo4_control.current_loop import CurrentLoop
from exo4_control.params import CurrentLoopParams
from testkit.rig import RIG

LOOP = CurrentLoop(RIG.drives, CurrentLoopParams.from_rig(RIG, design="paper"), t_s=RIG.t_s)
OMEGA_C = LOOP.params.omega_c


def _g_B_over_g_A(joint: int, w: np.ndarray) -> np.ndarray:
    """The model ratio from the exact Fig. 6 quotients (not from the closed form C.2)."""
    m = LOOP.models[joint]
    quotient = m.g_A_block_quotient()
    return m.g_B().freqresp(w) / quotient.freqresp(w)


@pytest.mark.parametrize("joint", range(4))
def test_continuous_dltc_is_the_model_ratio_times_the_filter(joint: int) -> None:
    """N_Dc_f / (g_B/g_A) is exactly q_Dc (eq. 14) at every frequency."""
    w = np.logspace(-2, 4, 300)
    tfs = LOOP.transfer_functions(joint)
    ratio = tfs["N_Dc_f"].freqresp(w) / _g_B_over_g_A(joint, w)
    q = (1j * w / (0.98 * OMEGA_C) + 1) / (1j * w / OMEGA_C + 1) ** 6
    np.testing.assert_allclose(ratio, q, rtol=1e-8)


@pytest.mark.parametrize("joint", range(4))
def test_dltc_matches_g_B_over_g_A_below_omega_c(joint: int) -> None:
    """Continuous and discrete N_Dc_f match g_B/g_A below omega_c.

    The match is what q_Dc allows (6 poles, one zero at omega_c): within 0.05 dB and
    3 deg up to omega_c/100, 0.5 dB and 30 deg up to omega_c/10, 2.5 dB up to omega_c/3.
    """
    tfs = LOOP.transfer_functions(joint)
    disc = LOOP.discrete_filters(joint)["N_Dc_f"]
    for hi, tol_db, tol_deg in ((OMEGA_C / 100, 0.05, 3.0), (OMEGA_C / 10, 0.5, 30.0),
                                (OMEGA_C / 3, 2.5, None)):
        w = np.logspace(-2, np.log10(hi), 80)
        model = _g_B_over_g_A(joint, w)
        for resp in (tfs["N_Dc_f"].freqresp(w), disc.freqresp(w)):
            ratio = resp / model
            assert np.max(np.abs(20 * np.log10(np.abs(ratio)))) < tol_db
            if tol_deg is not None:
                assert np.max(np.abs(np.degrees(np.angle(ratio)))) < tol_deg


@pytest.mark.parametrize("joint", range(4))
def test_tustin_dltc_follows_the_continuous_one(joint: int) -> None:
    """The discrete N_Dc_f is within 0.5 % of the continuous one up to omega_c/3 and
    within 3 % up to omega_c (Tustin's frequency warping, tan(w t_s/2) vs w t_s/2)."""
    w = np.logspace(-2, np.log10(OMEGA_C), 100)
    cont = LOOP.transfer_functions(joint)["N_Dc_f"].freqresp(w)
    disc = LOOP.discrete_filters(joint)["N_Dc_f"].freqresp(w)
    err = np.abs(disc / cont - 1)
    assert np.max(err[w <= OMEGA_C / 3]) < 0.005
    assert np.max(err) < 0.03


@pytest.mark.parametrize("joint", range(4))
def test_sltc_gain_is_the_dc_gain_of_the_dltc(joint: int) -> None:
    """h_c/k_t = N_Dc_f(0), continuous and discrete (and as the filter bank runs it)."""
    m = LOOP.models[joint]
    assert LOOP.transfer_functions(joint)["N_Dc_f"].dc_gain == pytest.approx(m.h_c / m.k_t)
    assert LOOP.discrete_filters(joint)["N_Dc_f"].dc_gain == pytest.approx(m.h_c / m.k_t,
                                                                          rel=1e-9)
    assert LOOP.dltc.bank.dc_gain[joint] == pytest.approx(m.h_c / m.k_t, rel=1e-9)


@pytest.mark.parametrize("joint", range(4))
def test_at_the_default_cut_off_the_dc_gain_holds_to_the_coefficients_rounding(joint: int
                                                                                ) -> None:
    """rig.yaml's omega_c (30 rad/s) puts N_Dc_f's six poles near z = 0.97: sum(a) is then
    ~1e-9 while the coefficients are O(10), so their rounding moves the bank's DC gain by
    ~1e-6 relative (a single DF2T section; second-order sections would keep 1e-12).  It
    stays within 1e-5 of h_c/k_t."""
    loop = CurrentLoop(RIG.drives, CurrentLoopParams.from_rig(RIG), t_s=RIG.t_s)
    m = loop.models[joint]
    assert loop.params.omega_c < OMEGA_C
    assert loop.dltc.bank.dc_gain[joint] == pytest.approx(m.h_c / m.k_t, rel=1e-5)


@pytest.mark.parametrize("joint", [0, 1])
def test_on_this_drive_q_dc_costs_more_than_n_dc_gains(joint: int) -> None:
    """A finding, not a wish: the cancellation residual of the load torque in the nominal
    model, |1 - g_A N / g_B| with N the compensator, over 0.1-1.6 Hz.  The current loop
    (~1 ms) is so fast that SLTC (N = h_c/k_t) leaves < 2 %, while q_Dc at omega_c = 50 Hz
    (group delay ~5/omega_c = 16 ms) leaves up to ~16 % for the DLTC (= |1 - q_Dc|)."""
    m = LOOP.models[joint]
    w = 2 * np.pi * np.array([0.1, 0.2, 0.4, 0.8, 1.6])
    plant = m.g_A().freqresp(w) / m.g_B().freqresp(w)
    sltc = np.abs(1 - plant * m.sltc_gain)
    dltc = np.abs(1 - plant * LOOP.transfer_functions(joint)["N_Dc_f"].freqresp(w))
    q = LOOP.transfer_functions(joint)["q_Dc"].freqresp(w)
    np.testing.assert_allclose(dltc, np.abs(1 - q), rtol=1e-6)
    assert np.all(sltc < 0.02)
    assert np.all(dltc > sltc)
    assert dltc[-1] == pytest.approx(0.16, abs=0.02)
