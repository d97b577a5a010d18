"""The compliant supports: force law (eq. 20), hard stops, and the map to joint torques."""

from __future__ import annotations

import numpy as np
import pytest
from exo4_description.model import ExoModel
from exo4_sim.errors import SimError
from exo4_sim.rigid_body import ArmDynamics
from exo4_sim.supports import SupportSpring, cross, reaction
from testkit.rig import RIG

BODY = ArmDynamics(RIG, np.zeros(4))


def test_force_is_k_s_delta_inside_the_travel_and_much_stiffer_beyond():
    """Per axis: f = k_s delta for |delta| <= travel, slope k_s + k_stop beyond it."""
    spring = SupportSpring(k_s=np.array([620.0, 1245.0, 312.0]), travel=0.01, k_stop=1e5)
    for d in np.linspace(-0.01, 0.01, 21):
        delta = np.array([d, -d, 0.5 * d])
        np.testing.assert_allclose(spring.force(delta), spring.k_s * delta, rtol=1e-12)
    # Beyond the travel, per axis, only on the axis that is over.
    delta = np.array([0.012, -0.004, -0.015])
    f = spring.force(delta)
    assert f[0] == pytest.approx(620.0 * 0.012 + 1e5 * 0.002)
    assert f[1] == pytest.approx(1245.0 * -0.004)
    assert f[2] == pytest.approx(312.0 * -0.015 - 1e5 * 0.005)
    # The slope beyond the stop is more than 50x the spring's.
    eps = 1e-6
    for axis in range(3):
        e = np.zeros(3)
        e[axis] = eps
        d0 = np.zeros(3)
        d0[axis] = 0.013
        slope = (spring.force(d0 + e)[axis] - spring.force(d0 - e)[axis]) / (2 * eps)
        assert slope > 50 * spring.k_s[axis]


def test_sign_force_on_the_human_points_from_the_human_to_the_support(model: ExoModel):
    """Eq. (20): the support displaced along +axis from the human pushes the human that way."""
    q = model.mid_range()
    fr = BODY.supports(q)
    spring = SupportSpring.from_params(RIG.lower_arm)
    for axis in range(3):
        x_h = fr.x_la - 0.004 * fr.R_la[:, axis]   # support 4 mm along +axis from the human
        f_e = spring.force(fr.R_la.T @ (fr.x_la - x_h))
        expected = np.zeros(3)
        expected[axis] = RIG.lower_arm.k_s[axis] * 0.004
        np.testing.assert_allclose(f_e, expected, atol=1e-9)


def test_stiffness_override_and_validation():
    """A stiffness sweep overrides rig.yaml; bad stiffness or travel is refused."""
    spring = SupportSpring.from_params(RIG.lower_arm, k_s=312.0)
    np.testing.assert_array_equal(spring.k_s, [312.0] * 3)
    assert spring.travel == RIG.lower_arm.travel
    with pytest.raises(SimError, match="k_s"):
        SupportSpring(k_s=np.array([1.0, -1.0, 1.0]), travel=0.01, k_stop=1e5)
    with pytest.raises(SimError, match="travel"):
        SupportSpring(k_s=np.ones(3), travel=0.0, k_stop=1e5)


def _spring_energy(q: np.ndarray, x_h: np.ndarray, spring: SupportSpring, which: str) -> float:
    fr = BODY.supports(q)
    x, R = (fr.x_la, fr.R_la) if which == "la" else (fr.x_ua, fr.R_ua)
    return spring.energy(R.T @ (x - x_h))


@pytest.mark.parametrize("which", ["ua", "la"])
@pytest.mark.parametrize("offset_mm", [[3.0, -2.0, 5.0], [12.0, -4.0, 1.0], [-8.0, 15.0, -11.0]])
def test_joint_torque_is_the_virtual_work_of_the_springs(model: ExoModel, which, offset_mm):
    """tau_h = dU/dq by central finite differences, anisotropic springs, in and beyond travel."""
    rng = np.random.default_rng(7)
    spring = SupportSpring(k_s=np.array([400.0, 1245.0, 800.0]), travel=0.01, k_stop=1e5)
    for _ in range(3):
        q = model.q_min + rng.uniform(0.2, 0.8, 4) * (model.q_max - model.q_min)
        fr = BODY.supports(q)
        x, R, J = (fr.x_la, fr.R_la, fr.J_la) if which == "la" else (fr.x_ua, fr.R_ua, fr.J_ua)
        x_h = x - R @ (np.array(offset_mm) * 1e-3)   # deflection delta = offset in the frame
        f_e = spring.force(R.T @ (x - x_h))
        _, tau = reaction(J, R, x, x_h, f_e)
        eps = 1e-6
        fd = np.array([(_spring_energy(q + eps * e, x_h, spring, which)
                        - _spring_energy(q - eps * e, x_h, spring, which)) / (2 * eps)
                       for e in np.eye(4)])
        np.testing.assert_allclose(tau, fd, rtol=1e-5, atol=1e-7 * max(1.0, np.abs(fd).max()))


def test_isotropic_springs_inside_the_travel_give_eq_a3_exactly(model: ExoModel):
    """Equal k_s on all axes, |delta| <= travel: tau_h = Je_v^T f^e_h, eq. (A.3).

    With unequal stiffness the moment term the paper neglects appears, and stays within
    |r| |f| |J_w| (r = the 10 mm-scale deflection).
    """
    q = model.mid_range() + np.radians([5.0, -3.0, 8.0, 4.0])
    kin = model.kinematics(q)
    fr = BODY.supports(q)
    x_h = fr.x_la - fr.R_la @ np.array([0.004, -0.006, 0.007])
    iso = SupportSpring.from_params(RIG.lower_arm)
    f_e = iso.force(fr.R_la.T @ (fr.x_la - x_h))
    f, tau = reaction(fr.J_la, fr.R_la, fr.x_la, x_h, f_e)
    np.testing.assert_allclose(tau, kin.Je_v_la.T @ f_e, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(f, fr.R_la @ f_e, rtol=1e-12)
    aniso = SupportSpring(k_s=np.array([300.0, 1245.0, 600.0]), travel=0.01, k_stop=1e5)
    f_e2 = aniso.force(fr.R_la.T @ (fr.x_la - x_h))
    _, tau2 = reaction(fr.J_la, fr.R_la, fr.x_la, x_h, f_e2)
    a3 = kin.Je_v_la.T @ f_e2
    r = x_h - fr.x_la
    bound = np.linalg.norm(r) * np.linalg.norm(f_e2) * np.linalg.norm(fr.J_la[3:], 2)
    assert 0 < np.linalg.norm(tau2 - a3) <= bound


def test_cross_matches_numpy():
    """The small cross product helper equals np.cross."""
    rng = np.random.default_rng(3)
    for _ in range(10):
        a, b = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(cross(a, b), np.cross(a, b), rtol=1e-14, atol=1e-15)
