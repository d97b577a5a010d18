"""Raw sensor encoding: encoder quantisation (Table C4) and the analog gains/offsets."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from exo4_sim.perturbation import PlantPerturbation
from exo4_sim.sensors import ANALOG_RANGE, SensorModel
from testkit.rig import RIG


def test_encoder_counts_quantise_with_the_table_c4_resolution():
    """One count = 2 pi / (4 lines eta): a step of one resolution adds exactly one count."""
    sensors = SensorModel(RIG)
    lines = np.array([1024, 1600, 1600, 1024])
    eta = np.array([43, 81, 81, 43])
    resolution = 2 * math.pi / (4 * lines * eta)
    np.testing.assert_allclose(1 / sensors.counts_per_rad, resolution, rtol=1e-12)
    rng = np.random.default_rng(2)
    for _ in range(50):
        q = RIG.joints.q_min + rng.uniform(0, 1, 4) * (RIG.joints.q_max - RIG.joints.q_min)
        c = sensors.encoder_counts(q)
        assert c.dtype == np.int64
        np.testing.assert_array_equal(c, np.floor((q - RIG.q_0) * sensors.counts_per_rad))
        # The count's interval contains q: [angle(c), angle(c + 1)).
        lo, hi = sensors.joint_angles(c), sensors.joint_angles(c + 1)
        assert np.all(lo <= q + 1e-12) and np.all(q < hi)
        # Half a count further rarely changes the count; 1.5 counts always does.
        assert np.all(sensors.encoder_counts(q + 1.5 * resolution) - c >= 1)
    # q = q_0 reads zero counts; just below, -1 (floor, not truncation).
    np.testing.assert_array_equal(sensors.encoder_counts(np.array(RIG.q_0)), 0)
    np.testing.assert_array_equal(sensors.encoder_counts(np.array(RIG.q_0) - 1e-9), -1)


def test_torque_and_force_voltages_invert_with_the_configured_gains_and_offsets():
    """tau_L = gain (v - offset), f = force_gain (v - offset); clipped at +/- 10 V."""
    rig = PlantPerturbation(torque_offset=np.array([0.01, -0.02, 0.0, 0.03]),
                            force_offset=np.linspace(-0.05, 0.05, 6),
                            torque_gain=np.full(4, 0.01)).apply(RIG)
    sensors = SensorModel(rig)
    tau = np.array([3.0, -12.0, 25.0, -7.5])
    v = sensors.torque_voltage(tau)
    ts = rig.torque_sensors
    np.testing.assert_allclose(ts.gain * (v - ts.offset), tau, rtol=1e-12)
    f = np.array([5.0, -3.0, 12.0, -40.0, 0.5, 80.0])
    vf = sensors.force_voltage(f)
    gain = np.concatenate((rig.upper_arm.force_gain, rig.lower_arm.force_gain))
    offset = np.concatenate((rig.upper_arm.force_offset, rig.lower_arm.force_offset))
    np.testing.assert_allclose(gain * (vf - offset), f, rtol=1e-12)
    # The nominal conversion of a perturbed sensor is off by the calibration error.
    nominal = RIG.torque_sensors
    assert not np.allclose(nominal.gain * (v - nominal.offset), tau, rtol=1e-4)
    big = sensors.torque_voltage(np.array([1e3, -1e3, 0.0, 0.0]))
    assert big[0] == ANALOG_RANGE and big[1] == -ANALOG_RANGE


def test_noise_is_added_before_clipping():
    """A noise vector shifts the voltages one to one."""
    sensors = SensorModel(RIG)
    n = np.array([0.001, -0.002, 0.003, 0.0])
    np.testing.assert_allclose(sensors.torque_voltage(np.zeros(4), n) - sensors.torque_voltage(
        np.zeros(4)), n, atol=1e-15)
    assert sensors.n_noise == 10
    assert sensors.noise_std.shape == (10,)


@pytest.mark.parametrize("quad", [1, 4])
def test_counts_follow_the_configured_quadrature(quad):
    """counts_per_rad comes from the config: a x1 decoder gives a quarter of the counts."""
    rig = dataclasses.replace(RIG, joints=dataclasses.replace(RIG.joints,
                                                              encoder_quadrature=quad))
    s = SensorModel(rig)
    assert s.counts_per_rad[0] == pytest.approx(quad * 1024 * 43 / (2 * math.pi))
