"""Layer 1: the first-order low-pass is the exact discretisation of 1/(s/omega + 1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from exo4_drivers.errors import DriversConfigError, SampleError
from exo4_drivers.lowpass import FirstOrderLowPass, smoothing_factor


def test_step_response_matches_the_continuous_filter() -> None:
    """At the sample times a step response is 1 - exp(-omega t), exactly."""
    omega, dt = 60.0, 1e-3
    f = FirstOrderLowPass(omega, 2)
    f.update([0.0, 0.0], dt)
    for k in range(1, 100):
        y = f.update([1.0, -2.0], dt)
        expected = 1.0 - math.exp(-omega * k * dt)
        np.testing.assert_allclose(y, [expected, -2.0 * expected], rtol=1e-12)


def test_two_half_steps_equal_one_step_for_a_held_input() -> None:
    """dt-invariance: the result does not depend on how a held input is sampled."""
    a, b = FirstOrderLowPass(200.0, 1), FirstOrderLowPass(200.0, 1)
    a.update([0.0], 1.0)
    b.update([0.0], 1.0)
    a.update([1.0], 2e-3)
    b.update([1.0], 1e-3)
    np.testing.assert_allclose(a.update([1.0], 1e-3), b.update([1.0], 2e-3), rtol=1e-12)


def test_zero_cutoff_passes_the_input_and_bad_values_raise() -> None:
    """omega = 0 is 'off'; negative/NaN cut-offs and dt <= 0 are refused."""
    assert smoothing_factor(0.0, 1e-3) == 1.0
    f = FirstOrderLowPass(0.0, 1)
    f.update([0.0], 1e-3)
    assert f.update([5.0], 1e-3)[0] == 5.0
    with pytest.raises(DriversConfigError):
        FirstOrderLowPass(-1.0, 1)
    with pytest.raises(DriversConfigError):
        FirstOrderLowPass(float("nan"), 1)
    with pytest.raises(SampleError):
        f.update([1.0], 0.0)
