"""Appendix C: Table C2 by hand, the block-diagram quotients and the corrections to (C.2)/(C.3)."""

from __future__ import annotations

import numpy as np
import pytest
from exo4_control.drive_model import DriveModel
from exo4_control.transfer_function import TransferFunction
from testkit.rig import RIG

W = np.logspace(-2, 5, 200)  # rad/s

# Table C2 computed by hand from the data sheets (rig-data.md), not from rig.yaml:
# 24 V RE 40 (148867) + GP 42 C 43:1, 48 V RE 40 (148877) + GP 52 C 81:1.
HAND = {
    0: dict(k_a=1 / 0.299, tau_a=0.082e-3 / 0.299, k_b=1 / (317 * 2 * np.pi / 60),
            tau_f=0.137 * 0.0302, f_m=0.137 * 0.0302 / (7580 * 2 * np.pi / 60),
            f_n=0.137 * 0.0302 / (7580 * 2 * np.pi / 60) + 0.5 / 43**2,
            j_n=142e-7 + 0.0031 / 43**2),
    1: dict(k_a=1 / 1.13, tau_a=0.33e-3 / 1.13, k_b=1 / (158 * 2 * np.pi / 60),
            tau_f=0.0686 * 0.0603, f_m=0.0686 * 0.0603 / (7590 * 2 * np.pi / 60),
            f_n=0.0686 * 0.0603 / (7590 * 2 * np.pi / 60) + 0.5 / 81**2,
            j_n=137e-7 + 0.0110 / 81**2),
}


def models() -> list[DriveModel]:
    return [DriveModel.from_params(d, t_s=RIG.t_s) for d in RIG.drives]


@pytest.mark.parametrize("joint", [0, 1])
def test_table_c2_matches_hand_computation(joint: int) -> None:
    """Every Table C2 entry equals the value computed by hand from the data sheets."""
    m = models()[joint]
    hand = HAND[joint]
    for key, value in hand.items():
        assert getattr(m, key) == pytest.approx(value, rel=2e-3), key
    assert m.k_m == pytest.approx(1 / hand["f_m"], rel=2e-3)
    assert m.tau_m == pytest.approx(m.params.j_m / hand["f_m"], rel=2e-3)
    assert m.k_n == pytest.approx(1 / hand["f_n"], rel=2e-3)
    assert m.tau_n == pytest.approx(hand["j_n"] / hand["f_n"], rel=2e-3)


def test_joints_with_the_same_motor_share_a_model() -> None:
    """q1/q4 use the 24 V drive and q2/q3 the 48 V drive (Table C4)."""
    ms = models()
    assert ms[0].tau_A == ms[3].tau_A and ms[1].tau_A == ms[2].tau_A
    assert ms[0].tau_A != ms[1].tau_A


def _block_quotients(m: DriveModel) -> tuple[TransferFunction, TransferFunction]:
    """g_A, g_B straight from Fig. 6, written out here independently of drive_model."""
    s = TransferFunction.s()
    p = m.params
    g_c = TransferFunction([p.k_c], [1.0, 0.0])
    g_r = TransferFunction([p.V_dc / p.v_c_max], [0.5 / p.f_c, 1.0])
    g_a = TransferFunction([1 / p.r_a], [p.l_a / p.r_a, 1.0])
    f_n = p.i_0 * p.k_t / p.dq_max_motor + p.f_g / p.eta**2
    j_n = p.j_m + p.j_g / p.eta**2
    g_m = TransferFunction([1.0], [j_n, f_n])           # 1/(j s + f) = k_n/(1 + tau_n s)
    g_zoh = TransferFunction([1.0], [RIG.t_s / 2, 1.0])
    h_c = p.v_c_max / p.i_s_max
    d_f = 1 + h_c * g_c * g_r * g_a
    den = d_f + g_m * p.k_t * g_a * (1 / p.k_s)
    assert s.relative_degree == -1
    return g_zoh * g_c * g_r * g_a * p.k_t * g_m / den, g_m * d_f / den


@pytest.mark.parametrize("joint", [0, 1])
def test_g_A_g_B_are_the_block_diagram_quotients(joint: int) -> None:
    """drive_model's minimal g_A, g_B have the frequency response of Fig. 6's quotients."""
    m = models()[joint]
    g_A, g_B = _block_quotients(m)
    np.testing.assert_allclose(m.g_A().freqresp(W), g_A.freqresp(W), rtol=1e-9)
    np.testing.assert_allclose(m.g_B().freqresp(W), g_B.freqresp(W), rtol=1e-9)
    assert m.g_A().den.size - 1 == 5  # ZOH, PWM, armature, current integrator, mechanics


@pytest.mark.parametrize("joint", [0, 1])
def test_n_dc_is_g_B_over_g_A_with_the_corrected_denominator(joint: int) -> None:
    """(C.2) with 4 k_c k_r k_a k_t below equals g_B/g_A; as printed it is 4x too large."""
    m = models()[joint]
    g_A, g_B = _block_quotients(m)
    ratio = (g_B / g_A).freqresp(W)
    np.testing.assert_allclose(m.n_Dc().freqresp(W), ratio, rtol=1e-9)
    assert m.n_Dc().dc_gain == pytest.approx(m.h_c / m.k_t, rel=1e-12)
    printed = TransferFunction(m.n_Dc().num * 4.0, [1.0])  # the typeset denominator
    assert printed.dc_gain == pytest.approx(4 * m.h_c / m.k_t, rel=1e-12)


@pytest.mark.parametrize("joint", [0, 1])
def test_g_T_is_the_dominant_pole_of_G_A(joint: int) -> None:
    """(C.3) corrected: g_T = k_n/(1 + tau_A s) matches g_A h_c/k_t up to 100 rad/s.

    In magnitude to 1 %; in phase to 6 deg (what g_T leaves out, the ZOH, PWM and
    current-loop lags, is about 1.1 ms of delay).
    """
    m = models()[joint]
    w = np.logspace(-2, 2, 50)
    ratio = m.g_T().freqresp(w) / (m.g_A().freqresp(w) * m.h_c / m.k_t)
    assert np.max(np.abs(np.abs(ratio) - 1)) < 0.01
    assert np.max(np.abs(np.degrees(np.angle(ratio)))) < 6.0
    assert np.max(np.abs(ratio[w <= 10] - 1)) < 0.015
    # tau_A is a time: (a + K tau_n)/K; the typeset extra tau_n in the denominator is not.
    K = m.loop_gain
    assert m.tau_A == pytest.approx(m.a / K + m.tau_n, rel=1e-12)
    slow = np.min(np.abs(m.g_A_second_order().poles()))
    assert 1 / slow == pytest.approx(m.tau_A, rel=0.02)
    assert m.omega_n == pytest.approx(1 / m.tau_A)
    assert m.g_T().dc_gain == pytest.approx(m.k_A * m.h_c / m.k_t, rel=1e-12)


def test_current_loop_gain_is_the_technical_optimum() -> None:
    """rig.yaml's k_c gives K = h_c k_c k_r k_a = 1/(2 tau_a) (its stated ASSUMPTION)."""
    for m in models():
        assert m.loop_gain == pytest.approx(1 / (2 * m.tau_a), rel=2e-3)
