"""The human arm: registration, alignment with the exoskeleton, velocities, impedance."""

from __future__ import annotations

import numpy as np
import pytest
from exo4_description.model import ExoModel
from exo4_sim.errors import SimError
from exo4_sim.human import MAN_75KG, HumanArm, HumanImpedance
from testkit.rig import RIG

MODEL = ExoModel(RIG)
Q0 = MODEL.mid_range()


def _random_q(rng: np.random.Generator) -> np.ndarray:
    return MODEL.q_min + rng.uniform(0.05, 0.95, 4) * (MODEL.q_max - MODEL.q_min)


def test_contacts_are_registered_at_the_supports_at_the_start_pose():
    """At q_h = q_start the human contacts coincide with both supports: zero force."""
    for kwargs in ({}, {"anthropometric_elbow": True},
                   {"shoulder_offset": (0.01, -0.02, 0.005), "elbow_offset": (0.02, 0, -0.01)}):
        arm = HumanArm.registered(MODEL, Q0, **kwargs)
        x_ua, x_la = MODEL.support_positions(Q0)
        h_ua, h_la = arm.contact_positions(Q0)
        np.testing.assert_allclose(h_ua, x_ua, atol=1e-14)
        np.testing.assert_allclose(h_la, x_la, atol=1e-14)


def test_aligned_arm_moves_its_contacts_exactly_like_the_supports():
    """Aligned human (hand-written chain) vs pinocchio: q_h = q gives x_h = x, any pose."""
    arm = HumanArm.registered(MODEL, Q0)
    rng = np.random.default_rng(11)
    for _ in range(20):
        q = _random_q(rng)
        x_ua, x_la = MODEL.support_positions(q)
        h_ua, h_la = arm.contact_positions(q)
        np.testing.assert_allclose(h_ua, x_ua, atol=1e-12)
        np.testing.assert_allclose(h_la, x_la, atol=1e-12)


def test_pinocchio_and_numpy_chains_agree():
    """The fast (pinocchio) contact positions equal the plain rotation chain's."""
    arm = HumanArm.registered(MODEL, Q0, shoulder_offset=(0.01, 0.02, -0.01),
                              elbow_offset=(0.02, -0.01, 0.03))
    rng = np.random.default_rng(12)
    for _ in range(20):
        q = _random_q(rng) + rng.normal(scale=0.5, size=4)
        for fast, ref in zip(arm.contact_positions(q), arm.contact_positions_reference(q),
                             strict=True):
            np.testing.assert_allclose(fast, ref, atol=1e-14)


def test_shoulder_centre_is_where_the_q1_q2_q3_axes_meet():
    """S lies on the z axes of base, Sigma_1 and Sigma_2 (the q1, q2, q3 axes)."""
    arm = HumanArm.registered(MODEL, Q0)
    for frame, (p, R) in (("base", (np.zeros(3), np.eye(3))),
                          ("sigma_1", MODEL.frame_placement(Q0, "sigma_1")),
                          ("sigma_2", MODEL.frame_placement(Q0, "sigma_2"))):
        axis = R[:, 2]
        r = arm.shoulder - p
        dist = np.linalg.norm(r - (r @ axis) * axis)
        assert dist < 1e-12, f"shoulder is {dist} m off the {frame} z axis"
    np.testing.assert_allclose(arm.shoulder, [0.0, 0.0, RIG.dh[0].d], atol=1e-12)


def test_elbow_lies_on_the_q4_axis_and_the_anthropometric_option_sets_the_length():
    """Aligned E is on the q4 axis; anthropometric_elbow moves it to 0.326 m from S."""
    arm = HumanArm.registered(MODEL, Q0)
    p3, R3 = MODEL.frame_placement(Q0, "sigma_3")
    _, _, E = arm.frames(Q0)
    r = E - p3
    axis = R3[:, 2]
    assert np.linalg.norm(r - (r @ axis) * axis) < 1e-12
    assert 0.27 < np.linalg.norm(E - arm.shoulder) < 0.30
    anthro = HumanArm.registered(MODEL, Q0, anthropometric_elbow=True)
    _, _, E2 = anthro.frames(Q0)
    assert np.linalg.norm(E2 - anthro.shoulder) == pytest.approx(MAN_75KG.upper_arm_length)
    # A misaligned elbow: a pure elbow motion now moves the forearm contact differently.
    dq = np.array([0.0, 0.0, 0.0, 0.3])
    a = arm.contact_positions(Q0 + dq)[1]
    b = anthro.contact_positions(Q0 + dq)[1]
    assert np.linalg.norm(a - b) > 5e-3


def test_contact_velocities_match_finite_differences():
    """dx_h/dt = J_h(q_h) dq_h, checked by central differences (misaligned arm too)."""
    rng = np.random.default_rng(5)
    for arm in (HumanArm.registered(MODEL, Q0),
                HumanArm.registered(MODEL, Q0, shoulder_offset=(0.02, 0.01, -0.03),
                                    elbow_offset=(0.03, -0.01, 0.02))):
        for _ in range(5):
            q, dq = _random_q(rng), rng.normal(size=4)
            eps = 1e-6
            plus, minus = arm.contact_positions(q + eps * dq), arm.contact_positions(q - eps * dq)
            v_ua, v_la = arm.contact_velocities(q, dq)
            np.testing.assert_allclose(v_ua, (plus[0] - minus[0]) / (2 * eps), atol=1e-8)
            np.testing.assert_allclose(v_la, (plus[1] - minus[1]) / (2 * eps), atol=1e-8)


def test_impedance_settles_where_its_spring_balances_the_support_force():
    """A constant force on a compliant contact displaces it by f/k (implicit, stable)."""
    imp = HumanImpedance()
    x, v = np.zeros(3), np.zeros(3)
    f = np.array([4.0, -2.0, 1.0])
    for _ in range(20000):
        x, v = imp.step("la", x, v, np.zeros(3), np.zeros(3), f, 2.5e-4)
    np.testing.assert_allclose(x, f / imp.k_la, rtol=1e-6)
    with pytest.raises(SimError):
        HumanImpedance(m_la=0.0)


def test_bad_joint_vectors_are_refused():
    """q_h of the wrong length raises SimError."""
    arm = HumanArm.registered(MODEL, Q0)
    with pytest.raises(SimError, match="q_h"):
        arm.contact_positions(np.zeros(3))
