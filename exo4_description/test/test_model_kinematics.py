"""ExoModel kinematics against the paper's Table A1 and against finite differences.

The reference is a hand-written numpy D-H chain (paper_tables.py) whose numbers are
typed from the paper, not read from rig.yaml, so the two are independent.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from paper_tables import Q_0, TABLE_C4_DEG, chain

from exo4_description import ExoModel

RNG_SEED = 20240611
Q_LO = np.radians([r[0] for r in TABLE_C4_DEG])
Q_HI = np.radians([r[1] for r in TABLE_C4_DEG])


_MODEL: list[ExoModel] = []


def _shared_model() -> ExoModel:
    # One model for the module; hypothesis tests cannot take function-scoped fixtures.
    if not _MODEL:
        _MODEL.append(ExoModel())
    return _MODEL[0]


@pytest.fixture()
def model() -> ExoModel:
    return _shared_model()


def random_q(n: int, *, seed: int = RNG_SEED, margin: float = 0.0) -> np.ndarray:
    """n configurations inside Table C4's ranges (shrunk by `margin` rad), fixed seed."""
    rng = np.random.default_rng(seed)
    return rng.uniform(Q_LO + margin, Q_HI - margin, size=(n, 4))


def test_forward_kinematics_matches_hand_written_dh_chain(model: ExoModel) -> None:
    """x_ua, x_la, R_ua, R_la equal Table A1's D-H chain to 1e-9 inside the joint ranges."""
    for q in random_q(200):
        ref = chain(q)
        kin = model.kinematics(q)
        np.testing.assert_allclose(kin.x_ua, ref["sigma_ua"][:3, 3], rtol=0, atol=1e-9)
        np.testing.assert_allclose(kin.x_la, ref["sigma_la"][:3, 3], rtol=0, atol=1e-9)
        np.testing.assert_allclose(kin.R_ua, ref["sigma_ua"][:3, :3], rtol=0, atol=1e-9)
        np.testing.assert_allclose(kin.R_la, ref["sigma_la"][:3, :3], rtol=0, atol=1e-9)
        x_ua, x_la = model.support_positions(q)
        np.testing.assert_allclose(x_ua, kin.x_ua, rtol=0, atol=1e-12)
        np.testing.assert_allclose(x_la, kin.x_la, rtol=0, atol=1e-12)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.lists(st.floats(-2 * np.pi, 2 * np.pi), min_size=4, max_size=4))
def test_forward_kinematics_matches_dh_chain_anywhere(q: list[float]) -> None:
    """The agreement holds for any angles, not only inside the limits (no clamping)."""
    model = _shared_model()
    ref = chain(np.array(q))
    kin = model.kinematics(q)
    np.testing.assert_allclose(kin.x_la, ref["sigma_la"][:3, 3], rtol=0, atol=1e-9)
    np.testing.assert_allclose(kin.x_ua, ref["sigma_ua"][:3, 3], rtol=0, atol=1e-9)
    np.testing.assert_allclose(kin.R_la, ref["sigma_la"][:3, :3], rtol=0, atol=1e-9)
    np.testing.assert_allclose(kin.R_ua, ref["sigma_ua"][:3, :3], rtol=0, atol=1e-9)


def test_intermediate_frames_match_dh_chain(model: ExoModel) -> None:
    """Every D-H frame of the URDF (Sigma_1, Sigma_2, Sigma'_2, Sigma_3) sits where Table A1
    puts it: a wrong parent for row 3 would pass the support test only by accident."""
    names = {"sigma_1": "sigma_1", "sigma_2": "sigma_2", "sigma_2p": "sigma_2p",
             "sigma_3": "sigma_3"}
    for q in random_q(20, seed=RNG_SEED + 1):
        ref = chain(q)
        for urdf_name, ref_name in names.items():
            p, R = model.frame_placement(q, urdf_name)
            np.testing.assert_allclose(p, ref[ref_name][:3, 3], rtol=0, atol=1e-9)
            np.testing.assert_allclose(R, ref[ref_name][:3, :3], rtol=0, atol=1e-9)


def test_rotations_are_proper(model: ExoModel) -> None:
    """R_ua and R_la are rotation matrices (orthonormal, det +1)."""
    for q in random_q(20, seed=RNG_SEED + 2):
        kin = model.kinematics(q)
        for R in (kin.R_ua, kin.R_la):
            np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
            assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)


def _fd_jacobian(f, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(4):
        e = np.zeros(4)
        e[i] = h
        cols.append((f(q + e) - f(q - e)) / (2 * h))
    return np.stack(cols, axis=1)


def test_linear_jacobians_match_finite_differences(model: ExoModel) -> None:
    """J_v_ua, J_v_la (base) are dx/dq; Je_v = R^T J_v (support frames), eq. (A.2), (A.3)."""
    for q in random_q(15, seed=RNG_SEED + 3):
        kin = model.kinematics(q)
        J_ua = _fd_jacobian(lambda qq: model.support_positions(qq)[0], q)
        J_la = _fd_jacobian(lambda qq: model.support_positions(qq)[1], q)
        np.testing.assert_allclose(kin.J_v_ua, J_ua, rtol=0, atol=1e-8)
        np.testing.assert_allclose(kin.J_v_la, J_la, rtol=0, atol=1e-8)
        # Je_v: the velocity of the support origin expressed in the support frame.
        np.testing.assert_allclose(kin.Je_v_ua, kin.R_ua.T @ J_ua, rtol=0, atol=1e-8)
        np.testing.assert_allclose(kin.Je_v_la, kin.R_la.T @ J_la, rtol=0, atol=1e-8)


def test_jacobian_derivative_term_matches_finite_differences(model: ExoModel) -> None:
    """dJdq = (dJ/dt) dq = d^2x/dt^2 along q(t) = q + t dq (zero ddq), eq. (A.2)."""
    rng = np.random.default_rng(RNG_SEED + 4)
    h = 1e-4
    for q in random_q(15, seed=RNG_SEED + 5, margin=0.05):
        dq = rng.uniform(-1.5, 1.5, 4)
        kin = model.kinematics(q, dq)
        J_plus = model.kinematics(q + h * dq)
        J_minus = model.kinematics(q - h * dq)
        for tag in ("ua", "la"):
            dJ = (getattr(J_plus, f"J_v_{tag}") - getattr(J_minus, f"J_v_{tag}")) / (2 * h)
            np.testing.assert_allclose(getattr(kin, f"dJdq_{tag}"), dJ @ dq, rtol=0, atol=1e-6)
        # Second difference of the positions: an independent route to the same term.
        x0 = np.concatenate(model.support_positions(q))
        xp = np.concatenate(model.support_positions(q + h * dq))
        xm = np.concatenate(model.support_positions(q - h * dq))
        acc = (xp - 2 * x0 + xm) / h**2
        np.testing.assert_allclose(np.concatenate([kin.dJdq_ua, kin.dJdq_la]), acc,
                                   rtol=0, atol=1e-5)


def test_jacobian_derivative_vanishes_at_rest(model: ExoModel) -> None:
    """With dq = 0 (the default) the dJ/dt dq term is zero."""
    kin = model.kinematics(model.mid_range())
    assert np.all(kin.dJdq_ua == 0.0) and np.all(kin.dJdq_la == 0.0)


def test_upper_arm_support_does_not_depend_on_q4(model: ExoModel) -> None:
    """Sigma_ua hangs off link 3 (q1..q3 only): J_v_ua[:, 3] = 0 and x_ua ignores q4."""
    rng = np.random.default_rng(RNG_SEED + 6)
    for q in random_q(20, seed=RNG_SEED + 7):
        kin = model.kinematics(q, rng.uniform(-1, 1, 4))
        assert np.all(np.abs(kin.J_v_ua[:, 3]) < 1e-14)
        assert np.all(np.abs(kin.Je_v_ua[:, 3]) < 1e-14)
        q_other = q.copy()
        q_other[3] = rng.uniform(Q_LO[3], Q_HI[3])
        other = model.kinematics(q_other)
        np.testing.assert_allclose(other.x_ua, kin.x_ua, rtol=0, atol=1e-14)
        np.testing.assert_allclose(other.R_ua, kin.R_ua, rtol=0, atol=1e-14)
        # Elbow motion alone gives no upper-arm acceleration.
        only_q4 = model.kinematics(q, np.array([0.0, 0.0, 0.0, 2.0]))
        assert np.all(np.abs(only_q4.dJdq_ua) < 1e-14)
        # ...but it does move the lower-arm support: the test would catch a swapped frame.
        assert np.linalg.norm(kin.J_v_la[:, 3]) > 0.1


def test_q3_turns_the_upper_arm_support(model: ExoModel) -> None:
    """Row 3 of Table A1 turns with q3: x_ua moves when q3 moves (3-DOF support, Sec. 3.1)."""
    kin = model.kinematics(model.mid_range())
    assert np.linalg.norm(kin.J_v_ua[:, 2]) > 0.1


def test_joint_offsets_of_eq_1_are_table_a1(model: ExoModel) -> None:
    """q = q_m + q_0 with Table A1's q_0 column; measured_from_q inverts it."""
    np.testing.assert_allclose(model.q_from_measured(np.zeros(4)), Q_0, rtol=0, atol=1e-15)
    q_m = np.array([0.1, -0.2, 0.3, -0.4])
    np.testing.assert_allclose(model.q_from_measured(q_m), q_m + Q_0, rtol=0, atol=1e-15)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(st.lists(st.floats(-10.0, 10.0), min_size=4, max_size=4))
def test_measured_angles_round_trip(q_m: list[float]) -> None:
    """measured_from_q(q_from_measured(q_m)) == q_m and the other way round."""
    model = _shared_model()
    q = model.q_from_measured(q_m)
    np.testing.assert_allclose(model.measured_from_q(q), q_m, rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.q_from_measured(model.measured_from_q(q)), q,
                               rtol=0, atol=1e-12)
