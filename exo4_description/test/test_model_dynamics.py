"""ExoModel dynamics (eq. 2): invariants, RNEA consistency, energy and gravity.

The energy checks use the hand-typed Tables A1/A2 (paper_tables.py): they show
that the URDF puts each Table A2 inertia on the frame the table names.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from paper_tables import TABLE_A2, TABLE_C4_DEG, com_positions_and_rotations, inertia_tensor

from exo4_description import ExoModel

RNG_SEED = 7031
Q_LO = np.radians([r[0] for r in TABLE_C4_DEG])
Q_HI = np.radians([r[1] for r in TABLE_C4_DEG])
G = 9.81

_MODELS: dict[tuple[float, float, float], ExoModel] = {}


def model_with(gravity: tuple[float, float, float] = (0.0, 0.0, -G)) -> ExoModel:
    """One cached model per gravity vector (hypothesis tests cannot use fixtures)."""
    if gravity not in _MODELS:
        _MODELS[gravity] = ExoModel(gravity=np.array(gravity))
    return _MODELS[gravity]


@pytest.fixture()
def model() -> ExoModel:
    return model_with()


def random_states(n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [(rng.uniform(Q_LO, Q_HI), rng.uniform(-2.0, 2.0, 4), rng.uniform(-5.0, 5.0, 4))
            for _ in range(n)]


def test_mass_matrix_is_symmetric_positive_definite(model: ExoModel) -> None:
    """M(q) = M(q)^T > 0 at random configurations."""
    for q, _, _ in random_states(50, RNG_SEED):
        M = model.mass_matrix(q)
        assert M.shape == (4, 4)
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M)[0] > 1e-4


def test_equation_2_terms_add_up_to_rnea(model: ExoModel) -> None:
    """M ddq + C dq + g = RNEA(q, dq, ddq): CRBA, the Coriolis term and g are consistent."""
    for q, dq, ddq in random_states(50, RNG_SEED + 1):
        lhs = model.mass_matrix(q) @ ddq + model.coriolis(q, dq) + model.gravity_torque(q)
        np.testing.assert_allclose(lhs, model.inverse_dynamics(q, dq, ddq), rtol=0, atol=1e-10)


def test_forward_dynamics_inverts_inverse_dynamics(model: ExoModel) -> None:
    """ABA(q, dq, RNEA(q, dq, ddq)) = ddq."""
    for q, dq, ddq in random_states(30, RNG_SEED + 2):
        tau = model.inverse_dynamics(q, dq, ddq)
        np.testing.assert_allclose(model.forward_dynamics(q, dq, tau), ddq, rtol=0, atol=1e-8)


def test_coriolis_is_quadratic_in_dq(model: ExoModel) -> None:
    """C(q, dq) dq is homogeneous of degree 2 in dq and zero at rest."""
    for q, dq, _ in random_states(20, RNG_SEED + 3):
        c = model.coriolis(q, dq)
        np.testing.assert_allclose(model.coriolis(q, 3.0 * dq), 9.0 * c, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(model.coriolis(q, np.zeros(4)), 0.0, atol=1e-12)


def test_coriolis_matches_christoffel_symbols_from_mass_matrix(model: ExoModel) -> None:
    """C dq = dM/dt dq - 1/2 d(dq^T M dq)/dq, with dM/dq by central differences."""
    h = 1e-6
    for q, dq, _ in random_states(10, RNG_SEED + 4):
        dM = []
        for k in range(4):
            e = np.zeros(4)
            e[k] = h
            dM.append((model.mass_matrix(q + e) - model.mass_matrix(q - e)) / (2 * h))
        Mdot = sum(dM[k] * dq[k] for k in range(4))
        grad = np.array([0.5 * dq @ dM[k] @ dq for k in range(4)])
        np.testing.assert_allclose(model.coriolis(q, dq), Mdot @ dq - grad, rtol=0, atol=1e-7)


def test_gravity_torque_is_gradient_of_potential_energy(model: ExoModel) -> None:
    """g(q) = dV/dq, V from pinocchio, by central differences."""
    h = 1e-6
    for q, _, _ in random_states(30, RNG_SEED + 5):
        grad = np.array([(model.potential_energy(q + h * e) - model.potential_energy(q - h * e))
                         / (2 * h) for e in np.eye(4)])
        np.testing.assert_allclose(model.gravity_torque(q), grad, rtol=0, atol=1e-7)


def _reference_potential(q: np.ndarray, gravity: np.ndarray) -> float:
    """V = -sum m_i gravity . c_i, c_i the Table A2 CoG placed by the Table A1 chain."""
    coms = com_positions_and_rotations(q)
    return float(-sum(TABLE_A2[f][0] * gravity @ coms[f][0] for f in TABLE_A2))


def _reference_kinetic(q: np.ndarray, dq: np.ndarray, h: float = 1e-6) -> float:
    """T = sum 1/2 m |v_c|^2 + 1/2 w^T R I R^T w, velocities by central differences."""
    plus = com_positions_and_rotations(q + h * dq)
    minus = com_positions_and_rotations(q - h * dq)
    mid = com_positions_and_rotations(q)
    total = 0.0
    for frame, (mass, _, _) in TABLE_A2.items():
        v = (plus[frame][0] - minus[frame][0]) / (2 * h)
        R = mid[frame][1]
        W = (plus[frame][1] - minus[frame][1]) / (2 * h) @ R.T   # skew(w), w in base
        w = np.array([W[2, 1], W[0, 2], W[1, 0]])
        total += 0.5 * mass * v @ v + 0.5 * w @ (R @ inertia_tensor(frame) @ R.T) @ w
    return total


def test_potential_energy_matches_tables(model: ExoModel) -> None:
    """pinocchio's V(q) equals the one computed from Tables A1/A2 typed in by hand."""
    for q, _, _ in random_states(20, RNG_SEED + 6):
        assert model.potential_energy(q) == pytest.approx(
            _reference_potential(q, np.array([0.0, 0.0, -G])), abs=1e-9)


def test_mass_matrix_matches_tables_through_kinetic_energy(model: ExoModel) -> None:
    """1/2 dq^T M dq equals the kinetic energy of the Table A2 bodies moved by Table A1."""
    for q, dq, _ in random_states(20, RNG_SEED + 7):
        T_ref = _reference_kinetic(q, dq)
        assert 0.5 * dq @ model.mass_matrix(q) @ dq == pytest.approx(T_ref, rel=1e-7)
        assert model.kinetic_energy(q, dq) == pytest.approx(T_ref, rel=1e-7)


def test_q1_carries_no_gravity_torque_when_z0_is_vertical(model: ExoModel) -> None:
    """With gravity along -z0, the axis of q1, joint 1 does no work against gravity."""
    for q, _, _ in random_states(20, RNG_SEED + 8):
        assert abs(model.gravity_torque(q)[0]) < 1e-12


def test_gravity_is_a_parameter(model: ExoModel) -> None:
    """Tilting gravity (worn exoskeleton, Sec. 4.2) changes g(q): along -x0 joint 1 is loaded,
    and g is still the gradient of the potential energy in that field."""
    tilted = model_with((-G, 0.0, 0.0))
    np.testing.assert_allclose(tilted.gravity, [-G, 0.0, 0.0])
    np.testing.assert_allclose(model.gravity, [0.0, 0.0, -G])
    h = 1e-6
    for q, _, _ in random_states(10, RNG_SEED + 9):
        g_x = tilted.gravity_torque(q)
        assert abs(g_x[0]) > 1e-3
        assert not np.allclose(g_x, model.gravity_torque(q), atol=1e-3)
        grad = np.array([(_reference_potential(q + h * e, tilted.gravity)
                          - _reference_potential(q - h * e, tilted.gravity)) / (2 * h)
                         for e in np.eye(4)])
        np.testing.assert_allclose(g_x, grad, rtol=0, atol=1e-7)
        # Mass matrix and Coriolis term do not depend on gravity.
        np.testing.assert_allclose(tilted.mass_matrix(q), model.mass_matrix(q), atol=1e-14)


def test_zero_gravity_gives_zero_gravity_torque() -> None:
    """In zero gravity g(q) = 0 and RNEA reduces to M ddq + C dq."""
    free = model_with((0.0, 0.0, 0.0))
    for q, dq, ddq in random_states(5, RNG_SEED + 10):
        np.testing.assert_allclose(free.gravity_torque(q), 0.0, atol=1e-14)
        np.testing.assert_allclose(free.inverse_dynamics(q, dq, ddq),
                                   free.mass_matrix(q) @ ddq + free.coriolis(q, dq), atol=1e-10)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(phi=st.floats(-math.pi, math.pi),
       q=st.lists(st.floats(-math.pi, math.pi), min_size=4, max_size=4))
def test_rotating_gravity_about_z0_equals_turning_q1(phi: float, q: list[float]) -> None:
    """Everything hangs off q1, which turns about z0: g(q; Rot_z(phi) gamma) = g(q - phi e1;
    gamma) for a horizontal gamma (the z part is invariant anyway)."""
    rotated = ExoModel(gravity=[-G * math.cos(phi), -G * math.sin(phi), 2.0])
    qv = np.array(q)
    shifted = qv - np.array([phi, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(rotated.gravity_torque(qv),
                               model_with((-G, 0.0, 2.0)).gravity_torque(shifted),
                               rtol=0, atol=1e-9)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(scale=st.floats(-3.0, 3.0))
def test_gravity_torque_is_linear_in_gravity(scale: float) -> None:
    """g(q; s gamma) = s g(q; gamma)."""
    q = np.array([0.7, 4.9, 0.4, 1.2])
    scaled = ExoModel(gravity=[0.0, -G * scale, -G * scale])
    np.testing.assert_allclose(scaled.gravity_torque(q),
                               scale * model_with((0.0, -G, -G)).gravity_torque(q),
                               rtol=1e-12, atol=1e-12)


def test_table_a2_reading_is_the_only_physical_one() -> None:
    """Why Table A2 is read about the CoG with the printed entries as tensor entries:
    as printed, every tensor is positive definite and meets the triangle inequality; with
    the off-diagonal signs flipped link 4 breaks it; read about the frame origin, moving
    the tensors to the CoG leaves none of them positive definite (README, Table A2)."""
    flip = np.array([[1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]])
    for frame, (mass, com, _) in TABLE_A2.items():
        I = inertia_tensor(frame)
        eig = np.linalg.eigvalsh(I)
        assert eig[0] > 0 and eig[0] + eig[1] > eig[2], frame
        c = np.array(com)
        about_origin_moved_to_cog = I - mass * (c @ c * np.eye(3) - np.outer(c, c))
        assert np.linalg.eigvalsh(about_origin_moved_to_cog)[0] < 0, frame
    eig4 = np.linalg.eigvalsh(inertia_tensor("sigma_la") * flip)
    assert eig4[0] + eig4[1] < eig4[2]
