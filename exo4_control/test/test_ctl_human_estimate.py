"""Layer 1: eq. (22) with the support's hard stop (exo4_control.human_estimate).

The support's force law is written here from rig.yaml's description of it (supports:
k_s per axis inside the travel, k_stop added beyond it), independently of the
inversion; test/test_faults_cores.py checks the planner against the plant's own springs.
"""

from __future__ import annotations

import numpy as np
import pytest
from exo4_control.human_estimate import human_position_estimate, support_deflection
from exo4_control.params import PlannerParams
from exo4_control.planner import Planner
from hypothesis import given, settings
from hypothesis import strategies as st
from testkit.rig import RIG

from exo4_description import ExoModel

LA = RIG.lower_arm


def _force(delta: np.ndarray, k: np.ndarray, travel: float, k_stop: float) -> np.ndarray:
    """f^e_h (3,) N of the springs and stops at the deflection delta (3,) m."""
    over = np.maximum(np.abs(delta) - travel, 0.0)
    return k * delta + k_stop * over * np.sign(delta)


deflection3 = st.lists(st.floats(-0.03, 0.03), min_size=3, max_size=3)
stiffness3 = st.lists(st.floats(50.0, 5000.0), min_size=3, max_size=3)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(delta=deflection3, k=stiffness3, k_stop=st.sampled_from([0.0, 1e3, LA.k_stop, 1e7]))
def test_deflection_inverts_the_springs_with_their_stops(delta: list[float], k: list[float],
                                                         k_stop: float) -> None:
    """support_deflection(force(delta)) = delta to 1e-12 m, inside and beyond the travel,
    for any per-axis stiffness and stop stiffness (0: no stop)."""
    d = np.asarray(delta)
    kv = np.asarray(k)
    f = _force(d, kv, LA.travel, k_stop)
    got = support_deflection(f, kv, travel=LA.travel, k_stop=k_stop)
    np.testing.assert_allclose(got, d, rtol=0, atol=1e-12)


def test_without_a_stop_it_is_eq_22_as_printed(model: ExoModel) -> None:
    """k_stop = 0 (the paper's pure springs) gives K_hat^-1 f exactly, also past the
    travel; with rig.yaml's stop the estimate at 34 N is 17 mm closer to the support."""
    k = np.asarray(LA.k_s)
    f = np.array([34.0, -5.0, 0.5])
    R = model.kinematics(model.mid_range()).R_la
    x = np.array([0.1, 0.2, 0.3])
    printed = x - R @ (f / k)
    np.testing.assert_array_equal(
        human_position_estimate(x, R, f, k, travel=LA.travel, k_stop=0.0), printed)
    with_stop = human_position_estimate(x, R, f, k, travel=LA.travel, k_stop=LA.k_stop)
    shift = f[0] / k[0] - (LA.travel + (f[0] - k[0] * LA.travel) / (k[0] + LA.k_stop))
    np.testing.assert_allclose(np.linalg.norm(with_stop - printed), shift, rtol=1e-12)
    assert 0.0165 < shift < 0.0175


@pytest.mark.slow
def test_the_planner_takes_the_stop_from_rig_yaml(model: ExoModel) -> None:
    """PlannerParams' travel_la and k_stop_la default to rig.yaml's lower-arm support, and
    the planner's x_hat_h_la is the contact when the support sits in its stop."""
    p = PlannerParams.from_rig(RIG)
    assert (p.travel_la, p.k_stop_la) == (LA.travel, LA.k_stop)
    q = model.mid_range()
    kin = model.kinematics(q)
    delta = np.array([0.012, -0.004, 0.0105])               # two axes in the stop
    x_h = kin.x_la - kin.R_la @ delta
    f_e = _force(delta, np.asarray(p.k_hat_s_la), LA.travel, LA.k_stop)
    planner = Planner(model, p, t_s=RIG.t_s)
    planner.reset(q, np.zeros(4))
    out = planner.step(q, np.zeros(4), np.zeros(3), f_e)
    np.testing.assert_allclose(out.x_hat_h_la, x_h, atol=1e-12)
