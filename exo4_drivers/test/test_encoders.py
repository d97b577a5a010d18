"""Layer 1: the encoder core inverts the plant's encoding (eq. 1) and estimates dq."""

from __future__ import annotations

import numpy as np
import pytest
from exo4_description.model import ExoModel
from exo4_drivers.encoders import (
    EncoderParams,
    JointEncoders,
    counts_from_q_m,
    q_from_counts,
    q_m_from_counts,
)
from exo4_drivers.errors import DriversConfigError, SampleError
from hypothesis import given, settings
from hypothesis import strategies as st
from testkit.rig import RIG

CPR = RIG.joints.counts_per_rad
T_S = RIG.t_s


def params(cutoff: float = 0.0) -> EncoderParams:
    return EncoderParams.from_rig(RIG, velocity_cutoff=cutoff)


def test_counts_per_rad_from_table_c4() -> None:
    """One output radian is lines * 4 * eta / (2 pi) counts (encoder on the motor shaft)."""
    expected = np.array([1024 * 4 * 43, 1600 * 4 * 81, 1600 * 4 * 81, 1024 * 4 * 43]) / (2 * np.pi)
    np.testing.assert_allclose(CPR, expected)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4))
def test_decoding_inverts_floor_encoding_within_one_count(u: list[float]) -> None:
    """q from floor(q_m * cpr) is within one count below the true q, for q in range."""
    q_true = RIG.joints.q_min + np.asarray(u) * (RIG.joints.q_max - RIG.joints.q_min)
    q_m = q_true - RIG.q_0
    counts = counts_from_q_m(q_m, CPR)
    q = q_from_counts(counts, params())
    err = q_true - q
    assert np.all(err >= -1e-12)
    assert np.all(err < 1.0 / CPR + 1e-12)


def test_eq1_offsets_match_the_model() -> None:
    """q = q_m + q_0, the same as ExoModel.q_from_measured."""
    counts = np.array([1000.0, -2000.0, 30000.0, -5.0])
    q_m = q_m_from_counts(counts, CPR)
    np.testing.assert_allclose(q_from_counts(counts, params()),
                               ExoModel(RIG).q_from_measured(q_m), rtol=0, atol=1e-15)


def test_velocity_on_a_ramp_unfiltered() -> None:
    """Unfiltered dq on a ramp is the slope within the one-count quantisation per period."""
    w = np.array([0.5, -0.3, 1.0, -1.5])         # rad/s
    enc = JointEncoders(params(0.0))
    q_m0 = np.array([0.2, -0.1, 0.3, 0.4])
    enc.update(counts_from_q_m(q_m0, CPR), None)
    for k in range(1, 200):
        est = enc.update(counts_from_q_m(q_m0 + w * k * T_S, CPR), T_S)
        assert np.all(np.abs(est.dq - w) <= 1.0 / (CPR * T_S) + 1e-9)


def test_velocity_on_a_ramp_filtered_converges() -> None:
    """With the low-pass, dq on a ramp settles at the slope, far inside one count/period."""
    w = np.array([0.5, -0.3, 1.0, -1.5])
    cutoff = 314.16
    enc = JointEncoders(params(cutoff))
    q_m0 = np.zeros(4)
    enc.update(counts_from_q_m(q_m0, CPR), None)
    history = []
    for k in range(1, 301):
        history.append(enc.update(counts_from_q_m(q_m0 + w * k * T_S, CPR), T_S).dq)
    # after ~90 time constants the filter's transient is gone; what is left is quantisation
    np.testing.assert_allclose(history[-1], w, atol=0.3 / (CPR * T_S).min())
    # the first step is the filter's: alpha * w, not w (the lag the docstring states)
    alpha = 1 - np.exp(-cutoff * T_S)
    np.testing.assert_allclose(history[0], alpha * w, atol=1.0 / (CPR * T_S).min())


def test_velocity_uses_the_actual_interval() -> None:
    """A missed sample (dt = 2 t_s) does not double the velocity estimate."""
    w = np.full(4, 0.8)
    enc = JointEncoders(params(0.0))
    enc.update(counts_from_q_m(np.zeros(4), CPR), None)
    est = enc.update(counts_from_q_m(w * 2 * T_S, CPR), 2 * T_S)
    assert np.all(np.abs(est.dq - w) <= 1.0 / (CPR * 2 * T_S))


def test_first_sample_gives_zero_velocity_and_bad_dt_raises() -> None:
    """The first sample has no history (dq = 0); dt <= 0 raises and leaves the state."""
    enc = JointEncoders(params(100.0))
    assert np.all(enc.update(np.zeros(4), None).dq == 0)
    with pytest.raises(SampleError, match="interval"):
        enc.update(np.full(4, 10.0), 0.0)
    est = enc.update(np.full(4, 10.0), T_S)
    assert np.all(est.dq > 0)


def test_cutoff_change_keeps_the_filter_state() -> None:
    """Changing velocity_cutoff at run time does not step dq (the state is kept)."""
    w = np.full(4, 1.0)
    enc = JointEncoders(params(50.0))
    enc.update(counts_from_q_m(np.zeros(4), CPR), None)
    for k in range(1, 50):
        before = enc.update(counts_from_q_m(w * k * T_S, CPR), T_S).dq
    enc.params = params(500.0)
    after = enc.update(counts_from_q_m(w * 50 * T_S, CPR), T_S).dq
    assert np.all(np.abs(after - before) < 0.5 * np.abs(w - before) + 0.1)
    assert np.all(after > 0.3)


def test_params_are_checked() -> None:
    """Negative cut-offs and wrong shapes are refused with the package's errors."""
    with pytest.raises(DriversConfigError, match="velocity_cutoff"):
        EncoderParams(counts_per_rad=CPR, q_0=RIG.q_0, velocity_cutoff=-1.0)
    with pytest.raises(Exception, match="shape"):
        EncoderParams(counts_per_rad=CPR[:3], q_0=RIG.q_0, velocity_cutoff=1.0)
