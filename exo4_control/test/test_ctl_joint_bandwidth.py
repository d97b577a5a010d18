"""The joint bandwidth the position-form impedance loop needs (impedance.min_joint_bandwidth).

1. The Routh bound against the roots of the characteristic polynomial: just above it
   every root is in the left half plane, just below it one pair is not.
2. The real Planner (eqs. 21-24, the null space, the x_hat_h filter, 4 joints, the
   rig's kinematics) with both supports as springs on a still human, around an
   idealised joint loop (a 2nd-order per joint, damping 0.7, no drive dynamics), at
   mid-range: a 1 mrad kick on q2 dies out at 1.2 x the bound and grows at 0.8 x, for
   the paper's defaults (m_vd 0.5 kg, k_s_la 1245 N/m: bound 116 rad/s) and for
   m_vd 1 kg, 620 N/m (bound 50 rad/s).  c(s) of eq. (18) is designed for a 62.8 rad/s
   crossover.
"""

from __future__ import annotations

import numpy as np
import pytest
from exo4_control.errors import ParameterError
from exo4_description.model import ExoModel
from testkit.rig import RIG

from exo4_control import Planner, PlannerParams, min_joint_bandwidth

ZETA = 0.7
KICK = 1e-3            # rad on q2


def char_roots(m: float, b: float, k: float, w: float, z: float) -> np.ndarray:
    return np.roots([m, 2 * z * w * m, m * w * w, b * w * w, k * w * w])


@pytest.mark.parametrize("m", [0.5, 1.0, 5.0, 20.0])
@pytest.mark.parametrize("k", [50.0, 150.0, 620.0, 1245.0])
@pytest.mark.parametrize("z", [0.5, 0.7, 1.0])
def test_the_bound_is_where_the_roots_cross(m: float, k: float, z: float) -> None:
    b = 40.0 * m
    w = min_joint_bandwidth(m, b, k, zeta=z)
    assert np.all(char_roots(m, b, k, 1.02 * w, z).real < 0)
    assert np.any(char_roots(m, b, k, 0.98 * w, z).real > 0)


def test_the_defaults_need_116_rad_s() -> None:
    """rig.yaml's c(s) crossover is above what the default impedance needs; the paper's
    design (paper_design, 62.8 rad/s) is below it."""
    p = RIG.planner
    w = min_joint_bandwidth(p.m_vd[0], p.b_vd_per_m_vd * p.m_vd[0],
                            RIG.lower_arm.k_s[0] + p.k_vd[0], zeta=ZETA)
    assert w == pytest.approx(40 / (2 * ZETA) + 2 * ZETA * 1245 / 20, rel=1e-12)
    assert RIG.current_loop.position_bandwidth > w
    assert dict(RIG.current_loop.design("paper"))["position_bandwidth"] < w


@pytest.mark.parametrize("bad", [dict(m_vd=0.0), dict(b_vd=-1.0), dict(k=-5.0),
                                 dict(zeta=float("nan"))])
def test_bad_values_are_refused(bad: dict[str, float]) -> None:
    args = dict(m_vd=1.0, b_vd=40.0, k=620.0, zeta=ZETA) | bad
    with pytest.raises(ParameterError):
        min_joint_bandwidth(args["m_vd"], args["b_vd"], args["k"], zeta=args["zeta"])


def kicked(m: float, k_la: float, w: float, duration: float = 2.0) -> float:
    """Max |q - q0| over the last 0.2 s after a KICK on q2 (rad), q0 mid-range."""
    model = ExoModel(RIG)
    q0 = model.mid_range()
    params = PlannerParams.from_rig(RIG, m_vd=[m] * 3, b_vd=[40.0 * m] * 3,
                                    k_hat_s_la=[k_la] * 3)
    planner = Planner(model, params, t_s=RIG.t_s)
    k_ua = float(RIG.upper_arm.k_s[0])
    start = model.kinematics(q0)
    q = q0.copy()
    q[1] += KICK
    dq = np.zeros(4)
    planner.reset(q, dq)
    sub = 10
    h = RIG.t_s / sub
    last = []
    n = int(round(duration / RIG.t_s))
    for k in range(n):
        kin = model.kinematics(q, dq)
        f_la = k_la * (kin.R_la.T @ (kin.x_la - start.x_la))     # on the human, eq. (20)
        f_ua = k_ua * (kin.R_ua.T @ (kin.x_ua - start.x_ua))
        q_r = planner.step(q, dq, f_ua, f_la).q_r
        for _ in range(sub):                                       # the joint loops
            dq = dq + h * (w * w * (q_r - q) - 2 * ZETA * w * dq)
            q = q + h * dq
        if k >= n - 200:
            last.append(float(np.max(np.abs(q - q0))))
        if not np.all(np.abs(q - q0) < 0.5):
            return float("inf")
    return max(last)


@pytest.mark.parametrize("m, k_la", [(0.5, 1245.0), (1.0, 620.0)])
def test_the_planner_is_stable_above_the_bound_and_not_below(m: float, k_la: float) -> None:
    w = min_joint_bandwidth(m, 40.0 * m, k_la, zeta=ZETA)
    assert kicked(m, k_la, 1.2 * w) < KICK
    assert kicked(m, k_la, 0.8 * w) > 10 * KICK
