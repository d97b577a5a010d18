"""Layer 1 physics checks of the loop rate: is the DOB-based DLTC stable on the rigid
arm at control.t_s = 1 ms, and at rig.yaml's joint_loop rate (0.1 ms)?

The KUKA coupling trial (Sec. 7: the lower-arm contact on a 10 cm circle at 1 rad/s,
infinitely stiff, from t = 0.5 s) at one of the paper's Table 2 settings, m_vd = 1 kg
and k_s_la = 620 N/m, with the configured DOB-DLTC, no supervision.

With the paper's design (rig.yaml paper_design) the loop is unstable here at 1 ms (README
"Status"; exo4_control/test/test_ctl_stability.py).  These checks run rig.yaml's
default design, which designs c(s) for the drive plus the link it carries and
keeps the DLTC's cut-off low (30 rad/s), so the DLTC compensates the slow load and not
the link's inertial torque.  Measured:

- at 1 ms the trial stays inside the spring's travel with a small force, and the arm
  at rest is held (drift under 2 mrad, load-torque swing under 20 % of rated: q1's
  ~3 Nm is the coupling from q2/q3 settling, q1 itself moves < 1 encoder count);
- at the joint_loop rate with omega_c = 1e4 rad/s the DLTC cancels the link's inertia
  inside the crossover again and the held arm oscillates (strict xfail);
- with the planner replaced by a fixed reference, the DOB-DLTC and the SLTC (the DLTC's
  static gain on the same q_Dc-filtered torque) both hold every joint still (as the
  state-space test exo4_control/test/test_ctl_stability.py finds for this design);
- the paper's own design (c(s) on the drive alone, no roll-off) with the DLTC cut-off
  the audit estimates it needs, omega_c = 5 (J_l/J_r) omega_gc on q1 with omega_gc =
  130 rad/s (above min_joint_bandwidth's 116 rad/s), i.e. ~3.05e4 rad/s, at a 20 us
  joint loop in the paper profile (slow test): see the test below.
"""

from __future__ import annotations

import numpy as np
import pytest
from exo4_sim.experiments import RunSpec, run_specs
from exo4_sim.experiments.runs import build_loop
from testkit.rig import RIG

BASE = dict(kind="kuka", mode="dob_dltc", m_vd=1.0, k_s_la=620.0, supervise=False)


def test_at_1_ms_the_dob_dltc_loop_stays_in_the_travel() -> None:
    spec = RunSpec(**BASE, duration=2.0)  # type: ignore[arg-type]
    s = run_specs([spec], jobs=1, progress=False)[spec].summary
    text = f"peak |f_la| {s['f_la_peak']:.2f} N, deflection {1e3 * s['defl_la_peak']:.2f} mm"
    assert not s["hit_stop_la"], text
    assert s["f_la_peak"] < 5.0, text


def _held(fast: bool) -> tuple[np.ndarray, np.ndarray]:
    """(q drift rad, tau_L peak to peak Nm) per joint over 0.1-0.5 s, arm at rest."""
    extra: dict[str, object] = {}
    if fast:
        extra = {"joint_t_s": RIG.joint_loop.t_s,
                 "current_loop": (("omega_c", RIG.joint_loop.omega_c),)}
    loop, _, duration = build_loop(RunSpec(**{**BASE, **extra}, duration=0.5))  # type: ignore[arg-type]
    rec = loop.run(duration, hold=True)
    after = rec.t >= 0.1
    return np.ptp(rec.q_true[after], axis=0), np.ptp(rec.tau_L_true[after], axis=0)


def test_at_1_ms_the_arm_at_rest_is_held_steady() -> None:
    """Contact registered at rest, the KUKA point still (t < 0.5 s): after 0.1 s every
    joint drifts less than 2 mrad and its sensed load torque swings less than 20 % of its
    rated torque (measured: [0.31, 1.48, 1.27, 0.33] mrad, [2.8, 0.56, 0.59, 0.12] Nm)."""
    drift, ptp = _held(False)
    text = f"drift {(1e3 * drift).round(2).tolist()} mrad, tau_L ptp {ptp.round(2).tolist()} Nm"
    assert np.all(drift < 2e-3), text
    assert np.all(ptp < 0.2 * np.array(RIG.joints.tau_rated)), text


@pytest.mark.xfail(strict=True, reason=(
    "physics: at the joint_loop rate with omega_c = 1e4 rad/s the DLTC cancels the link's "
    "inertial torque inside the position loop's crossover again: tau_L peak to peak "
    "[50.4, 16.0, 29.1, 5.1] Nm over 0.1-0.5 s (measured); c(s) is designed for the drive "
    "plus the link, which the fast DLTC takes away"))
def test_at_the_joint_loop_rate_the_arm_at_rest_is_held_steady() -> None:
    drift, ptp = _held(True)
    assert np.all(ptp < 0.2 * np.array(RIG.joints.tau_rated)), \
        f"tau_L peak to peak {ptp.round(2).tolist()} Nm"


class _FixedReference:
    """A planner that holds q_r at the first measured q (no impedance, no null space)."""

    def reset(self, q: np.ndarray, dq: np.ndarray) -> None:
        self.out = type("Out", (), {"q_r": np.array(q), "x_hat_h_la": np.zeros(3),
                                    "valid": True})()

    def step(self, q: np.ndarray, dq: np.ndarray, f_e_ua: np.ndarray,
             f_e_la: np.ndarray, *, limited: np.ndarray | None = None) -> object:
        return self.out


def _with_a_fixed_reference(mode: str) -> tuple[np.ndarray, np.ndarray]:
    """(q peak to peak rad, tau_L peak to peak Nm) per joint over 1.0-1.5 s, reference
    fixed at the start pose."""
    loop, _, duration = build_loop(RunSpec(**{**BASE, "mode": mode},  # type: ignore[arg-type]
                                           duration=1.5, t_start=5.0))
    loop.planner = _FixedReference()
    rec = loop.run(duration, hold=True)
    late = rec.t >= 1.0
    return np.ptp(rec.q_true[late], axis=0), np.ptp(rec.tau_L_true[late], axis=0)


@pytest.mark.parametrize("mode", ["dob_dltc", "sltc"])
def test_with_a_fixed_reference_the_compensated_loop_holds_the_arm(mode: str) -> None:
    """Measured over 1.0-1.5 s: DOB-DLTC q [0.02, 0.9, 0.67, 0.18] mrad, tau_L
    [2.7, 0.6, 0.5, 0.2] Nm; SLTC q [0.02, 1.05, 0.8, 0.23] mrad, tau_L [2.7, 0.6, 0.6,
    0.2] Nm.  (An SLTC without the q_Dc filter, the static gain on the raw torque, swung
    q1 by 48.8 Nm here.)"""
    q, tau = _with_a_fixed_reference(mode)
    text = f"q ptp {(1e3 * q).round(2).tolist()} mrad, tau_L ptp {tau.round(2).tolist()} Nm"
    assert np.all(q < 2e-3), text
    assert np.all(tau < 0.2 * np.array(RIG.joints.tau_rated)), text


def _papers_design_fast(duration: float, **kw: object) -> tuple[np.ndarray, np.ndarray]:
    """(tau_L peak to peak per 0.1 s window (n, 4) Nm, |i_r| saturation share (4,)) of the
    paper's design at a 20 us joint loop, omega_c = 5 (J_l/J_r) omega_gc, paper profile."""
    design = dict(RIG.current_loop.design("paper"))
    J_refl = RIG.drives[0].j_m * RIG.drives[0].eta ** 2 + RIG.drives[0].j_g
    J_link = RIG.current_loop.position_load_inertia[0]
    w_gc = 130.0
    design.update(position_bandwidth=w_gc, omega_c=5 * (J_link / J_refl) * w_gc)
    spec = RunSpec(**{**BASE, "profile": "paper", "joint_t_s": 2e-5,  # type: ignore[arg-type]
                      "current_loop": tuple(design.items()), **kw}, duration=duration)
    loop, _, d = build_loop(spec)
    rec = loop.run(d, hold=True)
    n = int(round(d / 0.1))
    per = len(rec.t) // n
    ptp = np.array([np.ptp(rec.tau_L_true[i * per:(i + 1) * per], axis=0) for i in range(n)])
    return ptp, np.mean(np.abs(rec.i_r) >= 9.99, axis=0)


@pytest.mark.slow
@pytest.mark.timeout(3600)   # 30 000 joint-loop ticks: minutes on a shared machine
def test_papers_design_at_a_20_us_joint_loop_holds_the_arm_at_rest() -> None:
    """Item 4 of issue 15: at 1 ms the paper's design diverges at rest (q4 first, tau_L
    30 Nm peak to peak within 0.9 s, measured); at 20 us with omega_c = 3.05e4 rad/s it
    holds the arm at rest: no saturation, q1's torque swing bounded at ~2 Nm (it grows to
    ~2.2 Nm by 0.6 s and stays there, measured over 1 s; the encoder's counts at
    c(s)'s gain)."""
    ptp, sat = _papers_design_fast(0.6, t_start=5.0)
    text = f"tau_L ptp per 0.1 s {ptp.round(2).tolist()} Nm, saturated {sat.round(3).tolist()}"
    assert np.all(sat == 0), text
    assert np.all(ptp[-1] < 0.2 * np.array(RIG.joints.tau_rated)), text


def _late(delay: int) -> tuple[bool, float]:
    """(the drives stopped, peak |f_la| N) of the KUKA trial (BASE, m_vd 0.5 kg, 1245 N/m,
    2 s, supervised) with the commands `delay` periods late (ClosedLoop.command_delay)."""
    spec = RunSpec(**{**BASE, "m_vd": 0.5, "k_s_la": 1245.0, "supervise": True},  # type: ignore[arg-type]
                   duration=2.0)
    loop, _, duration = build_loop(spec)
    loop.command_delay = delay
    rec = loop.run(duration, hold=True)
    return (not rec.drive_enabled.all(),
            float(np.max(np.linalg.norm(rec.f_la, axis=1))))


def test_one_late_period_is_tolerated_two_are_not() -> None:
    """The delay margin of rig.yaml's design, a finding for the free-running rig (where a
    command that misses its period is applied one period late; bench/README: most periods
    on this shared machine): with every command one period late the KUKA trial runs on
    without a stop, the force under 2 N (measured over these 2 s: 0.55 N peak against
    0.54 N on time; over 4 s with noise q1's load torque peaked at 13.8 Nm against 2.8 Nm:
    the margin is small); two periods late the loop is unstable and the supervision stops
    it (measured: at 1.3 s, 445 N)."""
    on_time, late1, late2 = _late(0), _late(1), _late(2)
    assert not on_time[0] and on_time[1] < 1.0, on_time
    assert not late1[0] and late1[1] < 2.0, late1
    assert late2[0], late2



def _stale(age: int, duration: float = 0.05) -> tuple[bool, float, object]:
    """(the drives stopped, peak |f_la| N, the recording) of the KUKA trial as `_late`,
    with the current loop using the planner's reference `age` periods old
    (ClosedLoop.reference_delay; 1 = the lockstep graph)."""
    spec = RunSpec(**{**BASE, "m_vd": 0.5, "k_s_la": 1245.0, "supervise": True},  # type: ignore[arg-type]
                   duration=duration)
    loop, _, d = build_loop(spec)
    loop.reference_delay = age
    rec = loop.run(d, hold=True)
    return (not rec.drive_enabled.all(), float(np.max(np.linalg.norm(rec.f_la, axis=1))), rec)


def test_reference_delay_uses_the_planners_output_of_that_many_ticks_before() -> None:
    """With reference_delay d the current loop's q_r at tick k is the planner's output of
    tick k - d, and the first q until there is one."""
    _, _, rec = _stale(3)
    q_r, q_r_next = rec.q_r, rec.q_r_next  # type: ignore[attr-defined]
    np.testing.assert_array_equal(q_r[3:], q_r_next[:-3])
    np.testing.assert_array_equal(q_r[:3], np.repeat(rec.q[:1], 3, axis=0))  # type: ignore[attr-defined]


def test_a_reference_three_periods_old_is_tolerated_six_are_not() -> None:
    """The reference-age margin of rig.yaml's design, behind reference_max_age (3): the
    KUKA trial of `_late` over 2 s with the planner's reference `age` periods old.
    Measured (2026-12-21) over 2 s: age 1 (lockstep) 0.54 N, 2 0.55 N, 3 0.57 N, 4 0.58 N,
    no stop; 5 1.70 N, no stop but q1's load torque peak up from 2.1 to 8.7 Nm; 6 461 N,
    stopped by joint_torque at 1.58 s; 8 811 N, stopped at 0.71 s.  Over 4 s: 3 0.61 N;
    4 4.12 N (q1 11.7 Nm, growing); 5 678 N, stopped at 3.00 s."""
    lockstep, age3, age6 = (_stale(a, 2.0)[:2] for a in (1, 3, 6))
    assert not lockstep[0] and lockstep[1] < 1.0, lockstep
    assert not age3[0] and age3[1] < 1.0, age3
    assert age6[0] and age6[1] > 100.0, age6
