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

import warnings

import numpy as np
import pytest
from control_testplant import continuous_model
from exo4_control.current_loop import CurrentLoop
from exo4_control.params import CurrentLoopParams
from exo4_control.transfer_function import TransferFunction
from scipy import signal

from exo4_description import load_rig

RIG = load_rig()
T_S = RIG.t_s


def _ss(tf: TransferFunction) -> tuple[np.ndarray, ...]:
    b, a = tf.z_inverse_coefficients()
    with warnings.catch_warnings():
        # b0 = 0 of the strictly proper Q_o(z) trips scipy's conditioning warning; the
        # realisation is checked against the running code below.
        warnings.simplefilter("ignore", signal.BadCoefficients)
        A, B, C, D = signal.tf2ss(b, a)
    return A, B, C, D


def _plant(joint: int, inertia_error: float,
           link_inertia: float = 0.0) -> tuple[np.ndarray, ...]:
    """(Ad, Bd_i, Bd_L, C_L): the discrete plant and the sensed torque tau_L = C_L x of the
    link on the shaft (J_L times the output acceleration, at the sampling instant)."""
    A, B_i, B_L = continuous_model(RIG.drives[joint], inertia_error=inertia_error,
                                   link_inertia=link_inertia)
    B = np.column_stack([B_i, B_L])
    Ad, Bd, _, _, _ = signal.cont2discrete((A, B, np.eye(5), np.zeros((5, 2))), T_S)
    C_L = (link_inertia / RIG.drives[joint].eta) * A[3:4, :]
    return Ad, Bd[:, :1], Bd[:, 1:], C_L


def closed_loop(loop: CurrentLoop, joint: int, *, inertia_error: float = 0.0,
                mode: str | None = None,
                link_inertia: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A_cl, B_d, C_theta) of one joint: x+ = A_cl x + B_d tau_L(unmeasured), theta = C x.

    With a link on the shaft the compensator's input is the sensed tau_L = C_L x."""
    mode = loop.mode if mode is None else mode
    Ap, Bp, BL, C_L = _plant(joint, inertia_error, link_inertia)
    C_th = np.zeros((1, 5))
    C_th[0, 4] = 1.0
    C_w = np.zeros((1, 5))
    C_w[0, 3] = 1.0
    f = loop.discrete_filters(joint)
    Ac, Bc, Cc, Dc = _ss(f["c"])
    Ag, Bg, Cg, Dg = _ss(f["g_o"])
    Az, Bz, Cz, Dz = _ss(f["q_o"])
    assert np.all(Dz == 0)
    hk = loop.models[joint].sltc_gain
    eta = loop.models[joint].eta
    if mode == "dob_dltc":
        An, Bn, Cn, Dn = _ss(f["N_Dc_f"])
    elif mode == "sltc":   # the static h_c/k_t on the q_Dc-filtered torque
        An, Bn, Cn, Dn = _ss(f["q_Dc"])
        Cn, Dn = hk * Cn, hk * Dn
    else:   # none: nothing
        An, Bn, Cn, Dn = (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)),
                          np.array([[0.0]]))
    n_p, n_c, n_g, n_z, n_n = 5, Ac.shape[0], Ag.shape[0], Az.shape[0], An.shape[0]
    n = n_p + n_c + n_g + n_z + n_n
    sp, sc = slice(0, n_p), slice(n_p, n_p + n_c)
    sg, sz = slice(n_p + n_c, n_p + n_c + n_g), slice(n_p + n_c + n_g, n - n_n)
    sn = slice(n - n_n, n)
    # tau_e = tau_r - (g - qz) as a row over the closed-loop state (q_r = 0: e_m = -theta).
    K = np.zeros((1, n))
    K[:, sp] = -Dc @ C_th
    K[:, sc] = Cc
    if mode == "dob_dltc":
        K[:, sp] -= Dg @ C_w
        K[:, sg] = -Cg
        K[:, sz] = Cz
    # The compensator's current i_L = N(z) tau_L/eta, fed by the sensed link torque.
    L = np.zeros((1, n))
    L[:, sp] = Dn @ C_L / eta
    L[:, sn] = Cn
    A = np.zeros((n, n))
    A[sp, :] = Bp @ (hk * K + L)
    A[sp, sp] += Ap
    A[sn, sp] = Bn @ C_L / eta
    A[sn, sn] = An
    A[sc, sp] = -Bc @ C_th
    A[sc, sc] = Ac
    A[sg, sp] = Bg @ C_w
    A[sg, sg] = Ag
    A[sz, :] = Bz @ K
    A[sz, sz] += Az
    B_d = np.zeros((n, 1))
    B_d[sp] = BL
    C = np.zeros((1, n))
    C[:, sp] = C_th
    return A, B_d, C


def spectral_radius(loop: CurrentLoop, joint: int, **kw: object) -> float:
    A, _, _ = closed_loop(loop, joint, **kw)  # type: ignore[arg-type]
    return float(np.max(np.abs(np.linalg.eigvals(A))))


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
    Ap, Bp, BL, _ = _plant(joint, 0.0)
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
