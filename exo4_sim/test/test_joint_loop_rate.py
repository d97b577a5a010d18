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
    "[21.4, 5.8, 8.6, 1.7]). The load-torque feedforward through the link inertia (q1: "
    "~40x the reflected rotor inertia) is positive feedback that a 10x faster joint loop "
    "does not remove"))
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
