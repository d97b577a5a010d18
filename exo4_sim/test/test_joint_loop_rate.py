"""Layer 1 physics checks of the loop rate: is the DOB-based DLTC stable on the rigid
arm at control.t_s = 1 ms, and at rig.yaml's joint_loop rate (0.1 ms)?

The KUKA coupling trial (Sec. 7: the lower-arm contact on a 10 cm circle at 1 rad/s,
infinitely stiff, from t = 0.5 s) at one of the paper's Table 2 settings, m_vd = 1 kg
and k_s_la = 620 N/m, with the configured DOB-DLTC, no supervision:

- everything at 1 ms (as the ROS graph runs it): the lower-arm spring goes past its
  10 mm travel into the hard stop within 2 s;
- the joint-level loop at 0.1 ms (omega_c = 1e4 rad/s, the planner still at 1 ms): the
  support force stays small (~1-2 N), but that hides an oscillation of the joints, at
  rest already; the strict xfail below records it at both rates.

Which loop it is: with the planner replaced by a fixed reference (the arm held at its
start pose, the spring on the still KUKA point), the PD alone (mode none) lets the
start-up transient die out, while the DOB-DLTC's q1 load torque swings more and more
(strict xfail); with the planner the swing grows much faster (the tests above).
"""

from __future__ import annotations

import numpy as np
import pytest
from exo4_sim.experiments import RunSpec, run_specs
from exo4_sim.experiments.runs import build_loop

from exo4_description.config import load_rig

RIG = load_rig()
BASE = dict(kind="kuka", mode="dob_dltc", m_vd=1.0, k_s_la=620.0, supervise=False)


def test_at_1_ms_the_dob_dltc_loop_leaves_the_travel() -> None:
    spec = RunSpec(**BASE, duration=2.0)  # type: ignore[arg-type]
    s = run_specs([spec], jobs=1, progress=False)[spec].summary
    assert s["hit_stop_la"], (f"peak |f_la| {s['f_la_peak']:.1f} N, deflection "
                              f"{1e3 * s['defl_la_peak']:.1f} mm")


@pytest.mark.xfail(strict=True, reason=(
    "physics: the held arm at rest already oscillates at both rates. Measured over "
    "0.1-0.5 s, tau_L peak to peak per joint: 1 ms [8.1, 0.6, 2.1, 0.4] Nm with q1 at up to "
    "0.5 rad/s; 0.1 ms [27.0, 7.4, 10.9, 2.1] Nm (SLTC alike: [15.7, 2.6, 5.6, 0.8] and "
    "[21.4, 5.8, 8.6, 1.7]). Most of the growth comes with the planner in the loop (the "
    "fixed-reference tests below); the load-torque feedforward through the link inertia "
    "(q1: ~40x the reflected rotor inertia) adds a slow mode of its own"))
@pytest.mark.parametrize("fast", [False, True], ids=["1ms", "0.1ms"])
def test_the_arm_at_rest_is_held_steady(fast: bool) -> None:
    """Contact registered at rest, the KUKA point still (t < 0.5 s): after 0.1 s the
    sensed load torque of every joint varies by less than 10 % of its rated torque."""
    extra: dict[str, object] = {}
    if fast:
        extra = {"joint_t_s": RIG.joint_loop.t_s,
                 "current_loop": (("omega_c", RIG.joint_loop.omega_c),)}
    loop, _, duration = build_loop(RunSpec(**BASE, duration=0.5, **extra))  # type: ignore[arg-type]
    rec = loop.run(duration, hold=True)
    after = rec.t >= 0.1
    ptp = np.ptp(rec.tau_L_true[after], axis=0)
    assert np.all(ptp < 0.1 * np.array(RIG.joints.tau_rated)), \
        f"tau_L peak to peak {ptp.round(2).tolist()} Nm"


class _FixedReference:
    """A planner that holds q_r at the first measured q (no impedance, no null space)."""

    def reset(self, q: np.ndarray, dq: np.ndarray) -> None:
        self.out = type("Out", (), {"q_r": np.array(q), "x_hat_h_la": np.zeros(3),
                                    "valid": True})()

    def step(self, q: np.ndarray, dq: np.ndarray, f_e_ua: np.ndarray,
             f_e_la: np.ndarray) -> object:
        return self.out


def _swing_with_a_fixed_reference(mode: str) -> tuple[np.ndarray, np.ndarray]:
    """tau_L peak to peak per joint over 0.1-0.5 s and over 1.0-1.5 s, reference fixed."""
    loop, _, duration = build_loop(RunSpec(**{**BASE, "mode": mode},  # type: ignore[arg-type]
                                           duration=1.5, t_start=5.0))
    loop.planner = _FixedReference()
    rec = loop.run(duration, hold=True)
    early, late = (rec.t >= 0.1) & (rec.t < 0.5), rec.t >= 1.0
    return np.ptp(rec.tau_L_true[early], axis=0), np.ptp(rec.tau_L_true[late], axis=0)


def test_with_a_fixed_reference_the_pd_alone_settles() -> None:
    early, late = _swing_with_a_fixed_reference("none")
    assert np.all(late <= early), f"early {early.round(2).tolist()}, late {late.round(2).tolist()}"


@pytest.mark.xfail(strict=True, reason=(
    "physics: with the planner out of the loop the DOB-DLTC still has a slowly growing "
    "mode on q1: tau_L peak to peak 0.36 Nm over 0.1-0.5 s, 1.96 Nm over 1.0-1.5 s "
    "(measured); the SLTC instead holds a ~13 Hz limit cycle of 10-12 Nm on q1"))
def test_with_a_fixed_reference_the_dob_dltc_settles() -> None:
    early, late = _swing_with_a_fixed_reference("dob_dltc")
    assert np.all(late <= early), f"early {early.round(2).tolist()}, late {late.round(2).tolist()}"
