"""Layer 1: torque and force conversions invert the sensor models of rig.yaml; tare; limit."""

from __future__ import annotations

import numpy as np
import pytest
from exo4_drivers.errors import DriversConfigError, SampleError
from exo4_drivers.force_sensing import (
    ForceCalibration,
    ForceSensorParams,
    SupportForceSensor,
    SupportMotion,
    force_from_volts,
    volts_from_force,
)
from exo4_drivers.torque_sensing import TorqueCalibration, tau_from_volts, volts_from_tau
from hypothesis import given, settings
from hypothesis import strategies as st
from testkit.rig import RIG

finite = st.floats(-200.0, 200.0, allow_nan=False)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(st.lists(finite, min_size=4, max_size=4), st.lists(st.floats(-1, 1), min_size=4,
                                                          max_size=4))
def test_torque_inverts_the_sensor_model(tau: list[float], offset: list[float]) -> None:
    """tau_L = gain (v - offset) inverts v = tau/gain + offset, with any offsets."""
    cal = TorqueCalibration(gain=RIG.torque_sensors.gain, offset=np.asarray(offset))
    v = volts_from_tau(tau, cal)
    np.testing.assert_allclose(tau_from_volts(v, cal), tau, atol=1e-9)


def test_torque_calibration_from_rig_and_by_hand() -> None:
    """rig.yaml gains (Nm/V): 1 V on q2 is 8 Nm; offsets are subtracted first."""
    cal = TorqueCalibration(gain=RIG.torque_sensors.gain, offset=[0.1, 0.0, 0.0, -0.1])
    np.testing.assert_allclose(tau_from_volts([1.1, 1.0, 0.0, 0.9], cal), [4.0, 8.0, 0.0, 4.0])
    with pytest.raises(DriversConfigError):
        TorqueCalibration(gain=[4.0, 0.0, 8.0, 4.0], offset=np.zeros(4))


@pytest.mark.parametrize("support", [RIG.upper_arm, RIG.lower_arm], ids=["ua", "la"])
def test_force_inverts_each_supports_sensor_model(support) -> None:  # type: ignore[no-untyped-def]
    """f = gain (v - offset) inverts v = f/gain + offset per axis, per support."""
    cal = ForceCalibration(gain=support.force_gain, offset=[0.05, -0.02, 0.0])
    f = np.array([12.0, -40.0, 3.5])
    np.testing.assert_allclose(force_from_volts(volts_from_force(f, cal), cal), f, atol=1e-12)


def sensor(limit: float = 150.0, limit_samples: int = 3, cutoff: float = 0.0,
           window: int = 10) -> SupportForceSensor:
    return SupportForceSensor(ForceSensorParams(
        name="upper_arm_force", calibration=ForceCalibration.from_support(RIG.upper_arm),
        limit=limit, limit_samples=limit_samples, cutoff=cutoff, tare_window=window))


def test_tare_zeroes_the_current_reading() -> None:
    """tare() sets offsets to the mean of the last window of volts: the force then reads 0."""
    s = sensor(window=10)
    rng = np.random.default_rng(3)
    bias = np.array([0.3, -0.2, 0.1])
    for _ in range(30):
        s.update(bias + rng.normal(0, 0.005, 3), 1e-3)
    cal = s.tare()
    np.testing.assert_allclose(cal.offset, bias, atol=0.005)
    np.testing.assert_array_equal(cal.gain, RIG.upper_arm.force_gain)
    s.params = ForceSensorParams(name="upper_arm_force", calibration=cal, limit=150.0,
                                 tare_window=10)
    f = s.update(bias, 1e-3)
    assert np.linalg.norm(f) < 20.0 * 0.005 * 3
    # before tare the same volts read gain * bias, i.e. several newtons
    assert np.linalg.norm(force_from_volts(bias, ForceCalibration.from_support(RIG.upper_arm))) > 5


def test_tare_uses_only_the_last_window() -> None:
    """Old readings (outside the window) do not enter the tare."""
    s = sensor(window=5)
    for _ in range(20):
        s.update([1.0, 1.0, 1.0], 1e-3)
    for _ in range(5):
        s.update([0.2, 0.0, -0.2], 1e-3)
    np.testing.assert_allclose(s.tare().offset, [0.2, 0.0, -0.2])
    with pytest.raises(SampleError, match="before the first sample"):
        sensor().tare()


def test_limit_trips_after_limit_samples_consecutive_samples() -> None:
    """|f| > limit trips only after limit_samples samples in a row; a glitch does not."""
    s = sensor(limit=150.0, limit_samples=3)
    over = volts_from_force([100.0, 100.0, 60.0], ForceCalibration.from_support(RIG.upper_arm))
    under = volts_from_force([100.0, 100.0, 0.0], ForceCalibration.from_support(RIG.upper_arm))
    s.update(over, None)
    s.update(over, 1e-3)
    assert s.limit_trip() is None
    s.update(under, 1e-3)          # |f| = 141 N < 150 N: the count restarts
    s.update(over, 1e-3)
    s.update(over, 1e-3)
    assert s.limit_trip() is None
    s.update(over, 1e-3)
    trip = s.limit_trip(sample=7)
    assert trip is not None and trip.name == "upper_arm_force" and trip.sample == 7
    assert trip.value == pytest.approx(np.sqrt(100.0**2 * 2 + 60.0**2))
    assert trip.unit == "N"


def test_filter_is_optional_and_limit_uses_the_raw_force() -> None:
    """With a slow filter the output lags, but the limit check sees the raw force at once."""
    s = sensor(limit=150.0, limit_samples=1, cutoff=10.0)
    cal = ForceCalibration.from_support(RIG.upper_arm)
    s.update(volts_from_force(np.zeros(3), cal), None)
    f = s.update(volts_from_force([0.0, 0.0, 180.0], cal), 1e-3)
    assert f[2] < 5.0
    assert s.limit_trip() is not None
    with pytest.raises(SampleError):
        s.update([np.nan, 0.0, 0.0], 1e-3)


def test_support_motion_is_the_deflection_speed_inside_the_travel_and_in_the_stop() -> None:
    """SupportMotion reads a constant force as 0 m/s and a support deflecting at v as v,
    both inside the travel (force rate k v) and in the hard stop (rate (k + k_stop) v);
    inf until its window is full."""
    la = RIG.lower_arm
    k, travel, k_stop = float(la.k_s[0]), la.travel, la.k_stop
    v, t_s, n = 0.05, RIG.t_s, 10

    def force(delta: float) -> np.ndarray:
        over = max(abs(delta) - travel, 0.0) * np.sign(delta)
        return np.array([k * delta + k_stop * over, 0.0, 0.0])

    for start in (0.002, travel + 1e-4):          # inside the travel, in the stop
        m = SupportMotion(la, window=n, t_s=t_s)
        speeds = [m.update(force(start + v * t_s * i)) for i in range(n + 5)]
        assert all(s == np.inf for s in speeds[:n])
        assert speeds[n:] == pytest.approx([v] * 5, rel=1e-6), start
    m = SupportMotion(la, window=n, t_s=t_s)
    assert [m.update(force(0.005)) for _ in range(n + 3)][-1] == 0.0
    with pytest.raises(DriversConfigError, match="settle_window"):
        SupportMotion(la, window=0, t_s=t_s)
