"""Test 6: the discretised loops are stable over the configured parameters and the ranges
declared in `CurrentLoopParams.VALID`.

Per joint the closed loop of Fig. 5 (no saturation) is assembled in state space from

- the drive of the test plant (control_testplant: Fig. 6 with the PWM lag, armature,
  back EMF and the integral current controller), discretised exactly for the held
  i_r (ZOH), with the nominal inertia and with +/-20 % inertia error;
- the discrete filters the CurrentLoop actually runs (`discrete_filters`): c(z), the
  DOB's Q_o G_T^-1 (Tustin) and Q_o (ZOH) in its feedback form.

Two cases:

- The drive alone, with rig.yaml's paper_design (c(s) designed on the drive alone, the
  paper's design, Sec. 4.3.2).  The load torque is an external input (a torque source on
  the output shaft), so the DLTC is a pure feed-forward and adds no closed-loop pole
  (its own poles are checked).
- The drive with a link rigidly on its shaft (`link_inertia`), the case of the arm:
  the sensed tau_L then holds the link's inertial torque, tau_L = J_L dq', and the
  DLTC (or SLTC) closes a loop through it.  With rig.yaml's defaults (c(s) for the
  drive plus the link, the DLTC cut-off low) that loop is stable; with the paper's design
  at t_s = 1 ms it is not; the SLTC (static gain on the same filtered torque) follows
  the same split (docs/results/current-loop-status.md).

`CurrentLoopParams.VALID` is verified on the drive alone, around the paper's design; with
the link on the shaft the DLTC cut-off must stay low (the defaults' 30 rad/s; 314 rad/s
is unstable, below), which the ranges do not enforce.

A cross-check simulates the real CurrentLoop against the
same discrete plant and compares with the state-space model, so the poles belong to
the code that runs.
"""

from __future__ import annotations

import numpy as np
import pytest
from control_state_space import closed_loop, discrete_plant, spectral_radius
from exo4_control.current_loop import CurrentLoop
from exo4_control.params import CurrentLoopParams
from testkit.rig import RIG

T_S = RIG.t_s


def _loop(**overrides: object) -> CurrentLoop:
    return CurrentLoop(RIG.drives, CurrentLoopParams.from_rig(RIG, **overrides), t_s=T_S)


PAPER = dict(RIG.current_loop.design("paper"))     # rig.yaml current_loop.paper_design
LOAD = RIG.current_loop.position_load_inertia     # kg m^2, the link the defaults design c(s) for


@pytest.mark.parametrize("mode", ["dob_dltc", "sltc", "none"])
@pytest.mark.parametrize("inertia_error", [-0.2, 0.0, 0.2])
def test_papers_design_is_stable_on_the_drive_alone(mode: str, inertia_error: float) -> None:
    """All closed-loop poles inside the unit circle for rig.yaml's paper_design on the drive
    it was designed for (no link)."""
    loop = _loop(mode=mode, **PAPER)
    for joint in range(4):
        rho = spectral_radius(loop, joint, inertia_error=inertia_error)
        assert rho < 1.0 - 1e-7, (joint, rho)


def _grid(name: str) -> list[float]:
    lo, hi = CurrentLoopParams.VALID[name]
    return [lo, float(np.sqrt(lo * hi)), hi]


@pytest.mark.parametrize("bandwidth", _grid("position_bandwidth"))
@pytest.mark.parametrize("phase_margin", _grid("position_phase_margin_deg"))
@pytest.mark.parametrize("ratio", _grid("omega_oc_per_omega_n"))
def test_loops_are_stable_over_the_declared_ranges(bandwidth: float, phase_margin: float,
                                                   ratio: float) -> None:
    """Corners and centre of the VALID ranges, with +/-20 % inertia error, stay stable."""
    loop = _loop(**{**PAPER, "position_bandwidth": bandwidth,
                    "position_phase_margin_deg": phase_margin, "omega_oc_per_omega_n": ratio})
    for joint in (0, 1):  # q4 and q3 share these drives
        for err in (-0.2, 0.2):
            rho = spectral_radius(loop, joint, inertia_error=err)
            assert rho < 1.0 - 1e-7, (joint, err, rho)


@pytest.mark.parametrize("omega_c", _grid("omega_c"))
def test_dltc_filters_are_stable_over_their_range(omega_c: float) -> None:
    """The DLTC feed-forward N_Dc_f(z) itself has its poles inside the unit circle."""
    loop = _loop(omega_c=omega_c)
    for joint in range(4):
        poles = loop.discrete_filters(joint)["N_Dc_f"].poles()
        assert np.max(np.abs(poles)) < 1.0


def test_state_space_model_is_the_code_that_runs() -> None:
    """The real CurrentLoop on the same discrete plant gives the state-space response to
    an unmeasured load-torque step (to 1e-6 relative), so the poles above are its poles
    (the paper's design on the drive alone, with the defaults' c(s) roll-off)."""
    loop = _loop(**{**PAPER, "position_rolloff": RIG.current_loop.position_rolloff})
    joint = 1
    A, B_d, C = closed_loop(loop, joint)
    Ap, Bp, BL, _ = discrete_plant(joint, 0.0)
    n, tau = 1500, 2.0
    x = np.zeros(A.shape[0])
    theta_ss = []
    for _ in range(n):
        theta_ss.append(float((C @ x)[0]))
        x = A @ x + B_d[:, 0] * tau
    single = CurrentLoop([RIG.drives[joint]], loop.params, t_s=T_S)
    single.reset(np.zeros(1))
    xp = np.zeros(5)
    eta = RIG.drives[joint].eta
    theta_run = []
    for _ in range(n):
        theta_run.append(xp[4])
        i = single.step(np.zeros(1), [xp[3] / eta], np.zeros(1), [xp[4] / eta])
        xp = Ap @ xp + Bp[:, 0] * i[0] + BL[:, 0] * tau
    theta_ss_arr, theta_run_arr = np.array(theta_ss), np.array(theta_run)
    assert np.max(np.abs(theta_run_arr)) > 1e-3  # the disturbance did move the drive
    np.testing.assert_allclose(theta_run_arr, theta_ss_arr,
                               atol=1e-6 * np.max(np.abs(theta_ss_arr)))


def test_the_analysis_detects_an_unstable_design(monkeypatch: pytest.MonkeyPatch) -> None:
    """Outside the declared range (a 1000 rad/s crossover with 30 deg margin, where the
    neglected current-loop and ZOH lags bite) the same analysis finds a pole outside."""
    monkeypatch.setattr(CurrentLoopParams, "VALID",
                        {k: (0.0, 1e9) for k in CurrentLoopParams.VALID})
    loop = _loop(**{**PAPER, "position_bandwidth": 1000.0, "position_phase_margin_deg": 30.0})
    assert spectral_radius(loop, 0) > 1.0


@pytest.mark.parametrize("mode", ["dob_dltc", "none"])
@pytest.mark.parametrize("share", [0.4, 1.0])
def test_configured_design_is_stable_with_the_link_on_the_shaft(mode: str,
                                                                 share: float) -> None:
    """rig.yaml's design (c(s) for drive + position_load_inertia with its roll-off,
    omega_c 30 rad/s) with a link of 0.4x and 1x that inertia on each shaft (M(q)'s
    diagonal ranges over about 0.4-1 of it on q1), +/-20 % drive inertia error: every
    pole inside the unit circle, the DLTC closing its loop through the sensed link
    torque."""
    loop = _loop(mode=mode)
    for joint in range(4):
        for err in (-0.2, 0.0, 0.2):
            rho = spectral_radius(loop, joint, inertia_error=err,
                                  link_inertia=share * LOAD[joint])
            assert rho < 1.0 - 1e-7, (joint, err, rho)


def test_papers_design_is_unstable_with_the_link_on_the_shaft() -> None:
    """The finding behind rig.yaml's design: the paper's design (paper_design: c(s) on
    the drive alone at 62.8 rad/s, the DLTC at omega_c = 314 rad/s), q1 carrying its link
    (1.22 kg m^2 at mid-range): the DLTC cancels the link's inertial torque ~5/omega_c
    late and the loop has a pole outside the unit circle.  The same link with rig.yaml's
    design is stable (above)."""
    loop = _loop(**PAPER)
    assert spectral_radius(loop, 0, link_inertia=1.22) > 1.0


def test_sltc_with_the_link_on_the_shaft_is_stable_only_with_the_arm_design() -> None:
    """The SLTC (the DLTC's static gain on the same q_Dc-filtered torque) with q1's link
    on the shaft: unstable with the paper's design, as the DLTC is (the filtered link
    torque is cancelled ~5/omega_c late); stable with rig.yaml's design, whose c(s)
    carries the link and whose omega_c (30 rad/s) keeps the cancellation out of the
    crossover (spectral radius 0.9996, measured)."""
    paper = _loop(mode="sltc", **dict(RIG.current_loop.design("paper")))
    arm = _loop(mode="sltc", **dict(RIG.current_loop.design("arm")))
    assert spectral_radius(paper, 0, link_inertia=1.22) > 1.0
    assert spectral_radius(arm, 0, link_inertia=1.22) < 1.0
