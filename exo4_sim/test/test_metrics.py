"""Unit tests of exo4_sim.metrics on synthetic signals with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from exo4_description.errors import InputError
from hypothesis import given, settings
from hypothesis import strategies as st

from exo4_sim import metrics

FS = 1000.0   # Hz, the loop's rate
RNG_SEED = 20240517


def _trial(duration: float = 2 * np.pi / 1.0 * 2, fs: float = FS) -> np.ndarray:
    """Sample times of two laps of the 1 rad/s circle."""
    return np.arange(int(duration * fs)) / fs


def _force(t: np.ndarray, *, slow: float, fast: float, f_fast: float = 25.0) -> np.ndarray:
    """(N, 3) force whose magnitude is 5 + slow sin(1 t) + fast sin(2 pi f_fast t) N."""
    mag = 5.0 + slow * np.sin(1.0 * t) + fast * np.sin(2 * np.pi * f_fast * t)
    direction = np.stack([np.cos(0.3 * t), np.sin(0.3 * t) * 0.6, np.sin(0.3 * t) * 0.8], 1)
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    return mag[:, None] * direction


def test_force_magnitude_is_the_vector_norm_and_frame_independent():
    """|f| per sample equals the norm, and a rotation of the frame leaves it unchanged."""
    rng = np.random.default_rng(RNG_SEED)
    f = rng.normal(size=(50, 3))
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    np.testing.assert_allclose(metrics.force_magnitude(f), np.sqrt((f ** 2).sum(1)))
    np.testing.assert_allclose(metrics.force_magnitude(f @ q.T), metrics.force_magnitude(f))


def test_rms_of_a_sine_over_whole_periods():
    """RMS of A sin over whole periods is A / sqrt(2); of a constant c it is |c|."""
    t = np.arange(10000) / FS
    assert metrics.rms(3.0 * np.sin(2 * np.pi * 2.0 * t)) == pytest.approx(3 / math.sqrt(2),
                                                                             rel=1e-6)
    assert metrics.rms(np.full(7, -2.5)) == pytest.approx(2.5)


def test_doubling_the_force_adds_6_02_db():
    """attenuation_db(2 f, f) = 20 log10(2) = +6.0206 dB; halving gives -6.0206 dB."""
    f = _force(_trial(), slow=2.0, fast=0.3)
    assert metrics.attenuation_db(2 * f, f) == pytest.approx(20 * math.log10(2), abs=1e-9)
    assert metrics.attenuation_db(f / 2, f) == pytest.approx(-20 * math.log10(2), abs=1e-9)
    assert metrics.attenuation_db(f, f) == pytest.approx(0.0, abs=1e-12)


def test_attenuation_uses_means_so_unequal_lengths_compare_levels():
    """A trial twice as long at the same level is 0 dB (means, not raw sums)."""
    assert metrics.attenuation_db(np.full(2000, 3.0), np.full(1000, 3.0)) == pytest.approx(0)
    # Known ratio of constants: 20 log10(1/4).
    assert metrics.attenuation_db(np.full(10, 1.0), np.full(30, 4.0)) == pytest.approx(
        20 * math.log10(0.25))


def test_attenuation_accepts_vectors_or_magnitudes_alike():
    """(N, 3) vectors and their (N,) magnitudes give the same dB."""
    rng = np.random.default_rng(RNG_SEED)
    f, g = rng.normal(size=(200, 3)), rng.normal(size=(300, 3)) * 3
    assert metrics.attenuation_db(f, g) == pytest.approx(
        metrics.attenuation_db(metrics.force_magnitude(f), metrics.force_magnitude(g)))


@settings(max_examples=40, deadline=None)
@given(k=st.floats(min_value=1e-3, max_value=1e3), seed=st.integers(0, 2 ** 31))
def test_attenuation_of_a_scaled_copy_is_20_log10_k(k, seed):
    """For any gain k > 0, attenuation_db(k f, f) = 20 log10 k."""
    f = np.random.default_rng(seed).normal(size=(64, 3))
    assert metrics.attenuation_db(k * f, f) == pytest.approx(20 * math.log10(k), abs=1e-9)


def test_attenuation_rejects_a_zero_reference_and_bad_shapes():
    """A zero reference, a zero signal, (N, 2) arrays and NaN are InputErrors."""
    with pytest.raises(InputError, match="reference"):
        metrics.attenuation_db(np.ones(5), np.zeros(5))
    with pytest.raises(InputError, match="zero"):
        metrics.attenuation_db(np.zeros(5), np.ones(5))
    with pytest.raises(InputError, match=r"\(N, 3\)"):
        metrics.attenuation_db(np.ones((5, 2)), np.ones(5))
    with pytest.raises(InputError, match="finite"):
        metrics.attenuation_db(np.array([1.0, np.nan]), np.ones(5))
    with pytest.raises(InputError, match=">= 0"):
        metrics.attenuation_db(np.array([1.0, -1.0]), np.ones(5))


def test_jitter_keeps_the_fast_part_and_removes_the_trial_rate_part():
    """|f| = 5 + 2 sin(t) + 0.3 sin(2 pi 25 t): the jitter is the 25 Hz term, within 2 %."""
    t = _trial()
    mag = metrics.force_magnitude(_force(t, slow=2.0, fast=0.3))
    jit = metrics.jitter(mag, fs=FS)
    fast = 0.3 * np.sin(2 * np.pi * 25.0 * t)
    inner = slice(2000, -2000)   # away from the filter's edge transients
    assert metrics.rms(jit[inner]) == pytest.approx(0.3 / math.sqrt(2), rel=0.02)
    assert np.max(np.abs(jit[inner] - fast[inner])) < 0.02
    # Without a fast part there is (next to) no jitter, whatever the slow swing.
    quiet = metrics.jitter(metrics.force_magnitude(_force(t, slow=4.0, fast=0.0)), fs=FS)
    assert metrics.rms(quiet[inner]) < 1e-3


def test_jitter_db_measures_the_fast_part_only():
    """Doubling the 25 Hz term gives +6.02 dB of jitter even if the slow part also changes;
    the force level in dB moves differently."""
    t = _trial()
    ref = _force(t, slow=2.0, fast=0.3)
    more_jitter = _force(t, slow=1.0, fast=0.6)
    j_db = metrics.jitter_db(more_jitter, ref, fs=FS)
    assert j_db == pytest.approx(20 * math.log10(2), abs=0.1)
    assert metrics.attenuation_db(more_jitter, ref) < 0.0


def test_jitter_db_with_different_sample_rates():
    """The reference may be sampled at another rate: same signals -> 0 dB."""
    t1, t2 = _trial(fs=1000.0), _trial(fs=500.0)
    a = _force(t1, slow=2.0, fast=0.3)
    b = _force(t2, slow=2.0, fast=0.3)
    assert metrics.jitter_db(a, b, fs=1000.0, fs_ref=500.0) == pytest.approx(0.0, abs=0.1)


def test_lowpass_rejects_a_cutoff_above_nyquist_and_too_short_series():
    """cutoff >= fs/2 and a series shorter than the filter's padding are InputErrors."""
    with pytest.raises(InputError, match="cutoff"):
        metrics.lowpass(np.ones(100), fs=10.0, cutoff=5.0)
    with pytest.raises(InputError, match="at least"):
        metrics.lowpass(np.ones(5), fs=1000.0)


def test_saturation_fraction_counts_samples_with_any_joint_at_the_limit():
    """A known share of samples has one joint at +/-10 V (or a few mV under): that share."""
    rng = np.random.default_rng(RNG_SEED)
    i_r = rng.uniform(-9.0, 9.0, size=(1000, 4))
    idx = rng.choice(1000, size=137, replace=False)
    joints = rng.integers(0, 4, size=137)
    signs = rng.choice([-1.0, 1.0], size=137)
    i_r[idx, joints] = signs * rng.uniform(10.0 - 0.009, 10.0, size=137)
    assert metrics.saturation_fraction(i_r) == pytest.approx(0.137)
    assert metrics.saturation_fraction(i_r, tol=0.0) == pytest.approx(
        np.mean(np.any(np.abs(i_r) >= 10.0, axis=1)))
    assert metrics.saturation_fraction(np.zeros((3, 4))) == 0.0
    # Per-joint limits: only joint 0 limited at 5 V; samples with |i_r_0| >= 5 - tol count.
    lim = np.array([5.0, 100.0, 100.0, 100.0])
    assert metrics.saturation_fraction(i_r, limit=lim) == pytest.approx(
        np.mean(np.abs(i_r[:, 0]) >= 5.0 - 0.01))
    with pytest.raises(InputError):
        metrics.saturation_fraction(np.zeros(4))


def test_resample_uniform_interpolates_linearly_on_a_grid():
    """Jittered sample times onto a 1 kHz grid: a linear signal is reproduced exactly."""
    rng = np.random.default_rng(RNG_SEED)
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, size=500))
    x = np.stack([2 * t + 1, -t], axis=1)
    t_u, x_u = metrics.resample_uniform(t, x, fs=FS)
    np.testing.assert_allclose(np.diff(t_u), 1 / FS, atol=1e-12)
    assert t_u[0] == t[0] and t_u[-1] <= t[-1]
    np.testing.assert_allclose(x_u, np.stack([2 * t_u + 1, -t_u], 1), atol=1e-12)
    with pytest.raises(InputError, match="increasing"):
        metrics.resample_uniform(t[::-1], x, fs=FS)


def test_circle_distance_of_known_points():
    """Points on the circle are at 0; its centre at R; a point above the rim at its height."""
    c = metrics.Circle(center=np.array([0.3, -0.1, 0.2]), radius=0.1)
    on = c.points(50)
    np.testing.assert_allclose(metrics.circle_distance(on, c), 0.0, atol=1e-12)
    assert metrics.circle_distance(c.center[None, :], c)[0] == pytest.approx(0.1)
    above_rim = c.center + np.array([0.1, 0.05, 0.0])  # y is the X-Z plane's normal
    assert metrics.circle_distance(above_rim[None, :], c)[0] == pytest.approx(0.05)
    outside = c.center + np.array([0.0, 0.0, 0.13])
    assert metrics.circle_distance(outside[None, :], c)[0] == pytest.approx(0.03)


def test_fit_circle_recovers_a_noisy_circle():
    """A 10 cm circle in X-Z with 1 mm noise: centre within 1 mm, radius within 1 mm."""
    rng = np.random.default_rng(RNG_SEED)
    truth = metrics.Circle(center=np.array([0.35, -0.2, -0.15]), radius=0.10)
    pts = truth.points(2000) + rng.normal(scale=1e-3, size=(2000, 3))
    fit = metrics.fit_circle(pts)
    np.testing.assert_allclose(fit.center, truth.center, atol=1e-3)
    assert fit.radius == pytest.approx(0.10, abs=1e-3)
    with pytest.raises(InputError, match="collinear"):
        metrics.fit_circle(np.stack([np.linspace(0, 1, 5), np.zeros(5), np.zeros(5)], 1))


def test_tracking_error_is_the_pointwise_distance():
    """|x - x_ref| per sample, and unequal shapes are rejected."""
    x = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    ref = np.array([[3.0, 4.0, 0.0], [1.0, 1.0, 1.0]])
    np.testing.assert_allclose(metrics.tracking_error(x, ref), [5.0, 0.0])
    with pytest.raises(InputError, match="equal shapes"):
        metrics.tracking_error(x, ref[:1])


def test_circle_rejects_bad_geometry():
    """A non-positive radius or a degenerate plane is an InputError."""
    with pytest.raises(InputError, match="radius"):
        metrics.Circle(center=np.zeros(3), radius=0.0)
    with pytest.raises(InputError, match="plane"):
        metrics.Circle(center=np.zeros(3), radius=1.0, plane=(0, 0))
