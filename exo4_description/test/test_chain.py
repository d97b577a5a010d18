"""SupportChain (compiled, no pinocchio per tick) against ExoModel.kinematics (pinocchio).

Two independent computations of eqs. (A.1)-(A.3): a loop over the chain's joint axes
against pinocchio's forward kinematics, Jacobians and classical acceleration.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from exo4_description.chain import SupportChain

from exo4_description import ExoModel

RNG_SEED = 20261221
MODEL = ExoModel()
CHAIN = SupportChain(MODEL)
FIELDS = ("x_ua", "R_ua", "x_la", "R_la", "J_v_ua", "J_v_la", "Je_v_ua", "Je_v_la",
          "dJdq_ua", "dJdq_la")


def _assert_same(q: np.ndarray, dq: np.ndarray) -> None:
    ref = MODEL.kinematics(q, dq)
    got = CHAIN.kinematics(q, dq)
    for name in FIELDS:
        np.testing.assert_allclose(getattr(got, name), getattr(ref, name), rtol=0,
                                   atol=1e-12, err_msg=f"{name} at q={q}, dq={dq}")


@pytest.mark.slow
def test_equals_pinocchio_at_random_poses() -> None:
    """Every field of SupportKinematics equals pinocchio's to 1e-12 at 2000 random (q, dq),
    inside the joint ranges and well beyond them."""
    rng = np.random.default_rng(RNG_SEED)
    lo, hi = MODEL.q_min, MODEL.q_max
    for k in range(2000):
        q = rng.uniform(lo, hi) if k % 2 else rng.uniform(-2 * np.pi, 2 * np.pi, 4)
        _assert_same(q, rng.uniform(-3.0, 3.0, 4))


@pytest.mark.parametrize("q4", [0.0, math.pi])
def test_equals_pinocchio_at_the_elbow_singularities(q4: float) -> None:
    """At q4 = 0 and pi (J_v_la loses rank) the chain still equals pinocchio."""
    rng = np.random.default_rng(RNG_SEED + 1)
    q = MODEL.mid_range()
    q[3] = q4
    assert np.linalg.svd(CHAIN.kinematics(q).J_v_la, compute_uv=False)[-1] < 1e-9
    for _ in range(20):
        _assert_same(q, rng.uniform(-3.0, 3.0, 4))


def test_update_writes_the_read_only_buffers_in_place() -> None:
    """update() refills the same buffers (no new arrays) that readers cannot write."""
    chain = SupportChain(MODEL)
    q, dq = MODEL.mid_range(), np.array([0.3, -0.2, 0.1, 0.5])
    buffers = (chain.x, chain.R, chain.J_v, chain.Je_v, chain.dJdq)
    chain.update(q, dq)
    ref = MODEL.kinematics(q, dq)
    np.testing.assert_allclose(chain.J_v[1], ref.J_v_la, rtol=0, atol=1e-12)
    chain.update(q + 0.1, dq)
    assert not np.allclose(chain.J_v[1], ref.J_v_la)
    assert all(a is b for a, b in zip(buffers, (chain.x, chain.R, chain.J_v, chain.Je_v,
                                                  chain.dJdq), strict=True))
    for arr in buffers:
        assert not arr.flags.writeable


def test_non_finite_input_gives_non_finite_output() -> None:
    """update() does not check (the planner checks first): a NaN shows in the outputs."""
    chain = SupportChain(MODEL)
    q = MODEL.mid_range()
    q[1] = math.nan
    chain.update(q, np.zeros(4))
    assert not np.all(np.isfinite(chain.x[1]))


def test_follows_the_rig_configuration() -> None:
    """The chain's constants come from the rig (through the URDF's pinocchio model): a
    rig with other D-H lengths and beta gives another chain, still equal to pinocchio."""
    rig = MODEL.rig
    dh = tuple(dataclasses.replace(row, a=row.a + 0.03, d=row.d - 0.02) for row in rig.dh)
    other = ExoModel(dataclasses.replace(rig, dh=dh, beta=rig.beta + 0.1))
    chain = SupportChain(other)
    rng = np.random.default_rng(RNG_SEED + 2)
    for _ in range(50):
        q, dq = rng.uniform(-np.pi, np.pi, 4), rng.uniform(-3.0, 3.0, 4)
        ref, got = other.kinematics(q, dq), chain.kinematics(q, dq)
        for name in FIELDS:
            np.testing.assert_allclose(getattr(got, name), getattr(ref, name), rtol=0,
                                       atol=1e-12, err_msg=name)
    q = MODEL.mid_range()
    assert np.linalg.norm(chain.kinematics(q).x_la - CHAIN.kinematics(q).x_la) > 0.01
