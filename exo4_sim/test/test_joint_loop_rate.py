"""Layer 1 physics check of rig.yaml's joint_loop block: the DOB-based DLTC needs the
joint-level loop faster than the planner's 1 ms.

The KUKA coupling trial (Sec. 7: the lower-arm contact on a 10 cm circle at 1 rad/s,
infinitely stiff) at one of the paper's Table 2 settings, m_vd = 1 kg and
k_s_la = 620 N/m, with the configured DOB-DLTC, 2.5 s (the ramp and the first turn):

- everything at control.t_s = 1 ms (as the ROS graph runs it): the loop is unstable; the
  lower-arm spring goes past its 10 mm travel into the hard stop;
- the joint-level loop at joint_loop.t_s = 0.1 ms with joint_loop.omega_c, the planner
  still at 1 ms: the spring stays well inside its travel and |f_h_la| stays a few N.

If either stops holding, rig.yaml's joint_loop comment is wrong and must be revisited.
"""

from __future__ import annotations

from exo4_sim.experiments import RunSpec, run_specs

from exo4_description.config import load_rig

RIG = load_rig()
BASE = dict(kind="kuka", mode="dob_dltc", m_vd=1.0, k_s_la=620.0, duration=2.5,
            supervise=False)
SLOW = RunSpec(**BASE)  # type: ignore[arg-type]
FAST = RunSpec(**BASE, joint_t_s=RIG.joint_loop.t_s,  # type: ignore[arg-type]
               current_loop=(("omega_c", RIG.joint_loop.omega_c),))


def test_dob_dltc_needs_the_fast_joint_loop() -> None:
    results = run_specs([SLOW, FAST], jobs=2, progress=False)
    slow, fast = results[SLOW].summary, results[FAST].summary
    travel = RIG.lower_arm.travel
    text = (f"1 ms: peak |f_la| {slow['f_la_peak']:.1f} N, deflection "
            f"{1e3 * slow['defl_la_peak']:.1f} mm; 0.1 ms: peak {fast['f_la_peak']:.1f} N, "
            f"deflection {1e3 * fast['defl_la_peak']:.1f} mm")
    assert slow["hit_stop_la"], text
    assert not fast["hit_stop_la"] and fast["defl_la_peak"] < 0.5 * travel, text
    assert fast["f_la_peak"] < 0.5 * travel * 620.0, text
    assert fast["duration_s"] == slow["duration_s"] == 2.5
