"""TransferFunction discretisations and FilterBank against scipy.signal."""

from __future__ import annotations

import numpy as np
import pytest
from exo4_control.errors import ControlError
from exo4_control.filterbank import FilterBank
from exo4_control.transfer_function import TransferFunction
from scipy import signal

T_S = 1e-3


def _tf_examples() -> list[TransferFunction]:
    return [TransferFunction([1.0], [0.01, 1.0]),
            TransferFunction([2.0, 3.0], [1e-4, 0.02, 1.0]),
            TransferFunction([0.5, 1.0, 7.0], [1.0, 30.0, 300.0, 1000.0])]


@pytest.mark.parametrize("index", [0, 1, 2])
def test_bilinear_matches_scipy(index: int) -> None:
    """Our exact-substitution Tustin equals scipy.signal.cont2discrete(method='bilinear')."""
    tf = _tf_examples()[index]
    num, den, _ = signal.cont2discrete((tf.num, tf.den), T_S, method="bilinear")
    ours = tf.bilinear(T_S)
    w = np.linspace(0.1, 0.9 * np.pi / T_S, 50)
    ref = TransferFunction(np.ravel(num), den, T_S).freqresp(w)
    np.testing.assert_allclose(ours.freqresp(w), ref, rtol=1e-7,
                               atol=1e-9 * np.max(np.abs(ref)))


@pytest.mark.parametrize("index", [0, 1, 2])
def test_zoh_matches_scipy_and_is_strictly_proper(index: int) -> None:
    """zoh() equals scipy's ZOH and keeps b0 = 0 for a strictly proper H(s)."""
    tf = _tf_examples()[index]
    ours = tf.zoh(T_S)
    num, den, _ = signal.cont2discrete((tf.num, tf.den), T_S, method="zoh")
    w = np.linspace(0.1, 0.9 * np.pi / T_S, 50)
    ref = TransferFunction(np.ravel(num), den, T_S)
    np.testing.assert_allclose(ours.freqresp(w), ref.freqresp(w), rtol=1e-8, atol=1e-14)
    if tf.relative_degree > 0:
        assert ours.z_inverse_coefficients()[0][0] == 0.0


def test_filterbank_equals_lfilter_per_channel() -> None:
    """Each channel of a mixed-order bank reproduces scipy.signal.lfilter."""
    tfs = [tf.bilinear(T_S) for tf in _tf_examples()]
    bank = FilterBank.from_transfer_functions(tfs)
    rng = np.random.default_rng(1)
    x = rng.normal(size=(500, 3))
    y = np.array([bank.step(row).copy() for row in x])
    for j, tf in enumerate(tfs):
        b, a = tf.z_inverse_coefficients()
        np.testing.assert_allclose(y[:, j], signal.lfilter(b, a, x[:, j]), rtol=1e-10,
                                   atol=1e-12)


def test_strictly_proper_bank_output_then_update_equals_lfilter() -> None:
    """output()/update() of a ZOH bank is the same recursion as lfilter (no feedthrough)."""
    tfs = [tf.zoh(T_S) for tf in _tf_examples()]
    bank = FilterBank.from_transfer_functions(tfs)
    assert bank.strictly_proper
    rng = np.random.default_rng(2)
    x = rng.normal(size=(300, 3))
    y = []
    for row in x:
        y.append(bank.output().copy())
        bank.update(row)
    y_arr = np.array(y)
    for j, tf in enumerate(tfs):
        b, a = tf.z_inverse_coefficients()
        np.testing.assert_allclose(y_arr[:, j], signal.lfilter(b, a, x[:, j]), rtol=1e-9,
                                   atol=1e-12)


def test_set_steady_gives_the_dc_output_at_once() -> None:
    """After set_steady(x) a constant input x gives H(1) x from the first step on."""
    tfs = [tf.bilinear(T_S) for tf in _tf_examples()]
    bank = FilterBank.from_transfer_functions(tfs)
    x = np.array([1.5, -2.0, 0.25])
    bank.set_steady(x)
    expected = np.array([tf.dc_gain for tf in tfs]) * x
    for _ in range(50):
        np.testing.assert_allclose(bank.step(x), expected, rtol=1e-9)


def test_bad_filters_are_refused() -> None:
    """Non-finite coefficients, improper discrete filters and mixed dt raise ControlError."""
    with pytest.raises(ControlError, match="finite"):
        TransferFunction([np.nan], [1.0])
    with pytest.raises(ControlError, match="proper"):
        FilterBank.from_transfer_functions([TransferFunction([1.0, 0.0, 0.0], [1.0, 0.5], T_S)])
    with pytest.raises(ControlError, match="dt"):
        FilterBank.from_transfer_functions([TransferFunction([1.0], [1.0, 0.5], T_S),
                                            TransferFunction([1.0], [1.0, 0.5], 2 * T_S)])
    bank = FilterBank.from_transfer_functions([TransferFunction([1.0], [1.0, -0.5], T_S)])
    with pytest.raises(ControlError, match="shape"):
        bank.step(np.zeros(2))
