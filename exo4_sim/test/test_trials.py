"""The trials: step band limit and amplitude, the KUKA circle and its reachability."""

from __future__ import annotations

import math

import numpy as np
import pytest
from exo4_description.model import ExoModel
from exo4_sim.errors import TrialError
from exo4_sim.trials import (
    STEP_AMPLITUDE,
    SmoothStep,
    Trial,
    kuka_trial,
    step_trial,
    step_trials,
    task_circle_trial,
    track_ik,
)

MODEL = ExoModel()
Q0 = MODEL.mid_range()


def test_step_reaches_20_degrees_and_is_band_limited_to_5_hz():
    """The step ends at exactly 20 deg; < 1 % of its velocity's energy lies above 5 Hz."""
    trial = step_trial(1, model=MODEL)
    motion = trial.motion
    fs = 2000.0
    t = np.arange(0.0, 20.0, 1 / fs)               # zero-padded: fine frequency resolution
    q = np.array([motion.joints(tt)[0] for tt in t])
    dq = np.array([motion.joints(tt)[1] for tt in t])
    np.testing.assert_allclose(q[-1] - Q0, [0.0, STEP_AMPLITUDE, 0.0, 0.0], atol=1e-15)
    assert math.degrees(q[-1, 1] - Q0[1]) == pytest.approx(20.0)
    spec = np.abs(np.fft.rfft(dq[:, 1])) ** 2
    f = np.fft.rfftfreq(len(t), 1 / fs)
    fraction = spec[f > 5.0].sum() / spec.sum()
    assert fraction < 0.01, f"{fraction:.2%} of the step's energy is above 5 Hz"
    # A raw (unfiltered) step would put much more there: the check can fail.
    raw = np.abs(np.fft.rfft(np.diff(np.where(t > 0.5, 1.0, 0.0), prepend=0.0))) ** 2
    assert raw[f > 5.0].sum() / raw.sum() > 0.5


def test_step_profile_derivatives_are_consistent():
    """SmoothStep: s from 0 to 1, ds and dds match finite differences, C1 at both ends."""
    s = SmoothStep(t0=0.5, T=0.4)
    eps = 1e-6
    for t in np.linspace(0.4, 1.0, 61):
        v, dv, ddv = s(t)
        assert s(t + eps)[0] - s(t - eps)[0] == pytest.approx(2 * eps * dv, abs=1e-10)
        assert s(t + eps)[1] - s(t - eps)[1] == pytest.approx(2 * eps * ddv, abs=1e-7)
    assert s(0.5) == (0.0, 0.0, 0.0) and s(0.9)[0] == 1.0
    assert abs(s(0.5 + 1e-9)[1]) < 1e-6 and abs(s(0.9 - 1e-9)[1]) < 1e-6


def test_the_five_step_trials_start_at_zero_force_and_move_the_right_joints():
    """q_h1..q_h4 alone and all four: contacts at the supports at t = 0, both attached."""
    trials = step_trials(model=MODEL)
    assert [t.name for t in trials] == ["step_q1", "step_q2", "step_q3", "step_q4", "step_all"]
    x_ua, x_la = MODEL.support_positions(Q0)
    for k, trial in enumerate(trials):
        assert trial.attach_ua and trial.attach_la
        h_ua, h_la = trial.human_positions(0.0)
        np.testing.assert_allclose(h_ua, x_ua, atol=1e-14)
        np.testing.assert_allclose(h_la, x_la, atol=1e-14)
        moved = trial.motion.joints(trial.duration)[0] - Q0
        expected = np.full(4, STEP_AMPLITUDE) if k == 4 else np.eye(4)[k] * STEP_AMPLITUDE
        np.testing.assert_allclose(moved, expected, atol=1e-15)
        # The aligned human's end contacts are the supports' at the end pose.
        e_ua, e_la = MODEL.support_positions(Q0 + expected)
        np.testing.assert_allclose(trial.human_positions(trial.duration)[1], e_la, atol=1e-12)
        np.testing.assert_allclose(trial.human_positions(trial.duration)[0], e_ua, atol=1e-12)


def test_kuka_circle_radius_plane_and_rate():
    """After the ramp: radius 0.1 m in the base X-Z plane at 1 rad/s; start at x_la."""
    trial = kuka_trial(model=MODEL)
    assert trial.attach_la and not trial.attach_ua
    c = trial.motion
    _, x_la0 = MODEL.support_positions(Q0)
    np.testing.assert_allclose(trial.human_positions(0.0)[1], x_la0, atol=1e-15)
    assert np.all(np.isnan(trial.human_positions(3.0)[0]))   # upper arm not attached
    t_after = c.t0 + c.ramp
    ts = np.linspace(t_after, trial.duration, 500)
    pts = np.array([c.state(t)[0] for t in ts])
    vel = np.array([c.state(t)[1] for t in ts])
    np.testing.assert_allclose(pts[:, 1], x_la0[1], atol=1e-15)        # stays in an X-Z plane
    np.testing.assert_allclose(np.linalg.norm(pts - c.centre, axis=1), 0.1, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(vel, axis=1) / 0.1, 1.0, atol=1e-12)
    # Angular rate from the positions themselves (unwrapped angle about the centre).
    ang = np.unwrap(np.arctan2(pts[:, 2] - c.centre[2], pts[:, 0] - c.centre[0]))
    rate = np.polyfit(ts, ang, 1)[0]
    assert rate == pytest.approx(1.0, abs=1e-9)


def test_kuka_ramp_starts_without_velocity_or_acceleration_jumps():
    """At rest until t0, the rate rises smoothly; velocities match finite differences."""
    trial = kuka_trial(model=MODEL)
    c = trial.motion
    x, v, a = c.state(c.t0)
    np.testing.assert_allclose(v, 0.0, atol=1e-15)
    np.testing.assert_allclose(a, 0.0, atol=1e-15)
    eps = 1e-6
    for t in np.linspace(0.0, c.t0 + c.ramp + 1.0, 41):
        xp, xm = c.state(t + eps)[0], c.state(t - eps)[0]
        np.testing.assert_allclose(c.state(t)[1], (xp - xm) / (2 * eps), atol=1e-8)
        vp, vm = c.state(t + eps)[1], c.state(t - eps)[1]
        np.testing.assert_allclose(c.state(t)[2], (vp - vm) / (2 * eps), atol=1e-6)
    # The acceleration is continuous across the ramp's end.
    np.testing.assert_allclose(c.state(c.t0 + c.ramp - 1e-7)[2],
                               c.state(c.t0 + c.ramp + 1e-7)[2], atol=1e-5)


def test_kuka_circle_is_reachable_with_joint_margin():
    """Damped least-squares IK along the whole circle: error < 1 um, >= 20 deg margin."""
    trial = kuka_trial(model=MODEL)
    c = trial.motion
    ts = np.linspace(0.0, c.t0 + c.ramp + 2 * math.pi, 300)
    pts = np.array([c.state(t)[0] for t in ts])
    path, err = track_ik(MODEL, trial.q_start, pts)
    assert err.max() < 1e-6
    margin = np.degrees(np.minimum(path - MODEL.q_min, MODEL.q_max - path)).min()
    assert margin > 20.0, f"joint margin along the circle only {margin:.1f} deg"


def test_task_circle_reference_is_0_32_hz_and_consistent():
    """Fig. 17 reference: 0.32 Hz after the ramp, nothing attached, dx/ddx consistent."""
    trial = task_circle_trial(model=MODEL)
    assert not (trial.attach_ua or trial.attach_la) and trial.motion is None
    ref = trial.reference
    assert ref.omega == pytest.approx(2 * math.pi * 0.32)
    t = ref.t0 + ref.ramp + 0.7
    x, v, a = ref.state(t)
    assert np.linalg.norm(v) == pytest.approx(0.1 * 2 * math.pi * 0.32)
    assert np.linalg.norm(a) == pytest.approx(0.1 * (2 * math.pi * 0.32) ** 2)
    eps = 1e-6
    np.testing.assert_allclose(v, (ref.state(t + eps)[0] - ref.state(t - eps)[0]) / (2 * eps),
                               atol=1e-8)
    assert all(np.isnan(p).all() for p in trial.human_positions(1.0))


def test_invalid_trials_are_refused():
    """An attached support without motion, a start outside the ranges, a bad joint."""
    with pytest.raises(TrialError, match="contact motion"):
        Trial(name="x", q_start=Q0, duration=1.0, attach_ua=True, attach_la=False)
    with pytest.raises(TrialError, match="outside"):
        step_trial(0, model=MODEL, q_start=MODEL.q_max + 0.1)
    with pytest.raises(TrialError, match="joint"):
        step_trial(4, model=MODEL)
    with pytest.raises(TrialError, match="outside the joint ranges"):
        step_trial(0, model=MODEL, q_start=MODEL.q_max - 0.1)
