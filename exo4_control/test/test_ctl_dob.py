"""The disturbance observer, eqs. (15)-(17): the corrected Q_o, the estimate, anti-windup."""

from __future__ import annotations

import numpy as np
import pytest
from control_state_space import closed_loop
from control_testplant import TruePlant
from exo4_control.current_loop import CurrentLoop
from exo4_control.dob import DisturbanceObserver, q_o
from exo4_control.filterbank import FilterBank
from exo4_control.params import CurrentLoopParams
from exo4_control.transfer_function import TransferFunction
from testkit.rig import RIG

T_S = RIG.t_s


def _loop(**overrides: object) -> CurrentLoop:
    """The paper's design (rig.yaml paper_design): these tests are of the drive alone."""
    return CurrentLoop(RIG.drives, CurrentLoopParams.from_rig(RIG, design="paper", **overrides),
                       t_s=T_S)


@pytest.mark.parametrize("w", [0.5, 3.0, 40.0])
def test_corrected_q_o_is_a_dimensionless_low_pass(w: float) -> None:
    """q_o = 1.1 w^2 (s + 0.9 w)/(s + w)^3: DC 0.99, relative degree 2, a function of s/w
    only.  The typeset 1.1 w 2 (s + 0.9 w)/(s + w)^3 has the DC gain 1.98/w: it has units
    (s/rad) and is 1.98 only for w = 1 rad/s."""
    q = q_o(w)
    assert q.dc_gain == pytest.approx(0.99)
    assert q.relative_degree == 2
    x = np.logspace(-2, 2, 30)
    np.testing.assert_allclose(q.freqresp(x * w), q_o(2 * w).freqresp(x * 2 * w), rtol=1e-12)
    typeset = TransferFunction([2.2 * w, 2.2 * 0.9 * w**2], [1.0, 3 * w, 3 * w**2, w**3])
    assert typeset.dc_gain == pytest.approx(1.98 / w)


def test_one_minus_q_o_has_the_slow_pole_near_0_005_omega_oc() -> None:
    """(1 - Q_o)^-1 of eq. (25) has a pole at about -0.00526 omega_oc (why the observer is
    run in feedback form on the applied torque)."""
    w = 3.0
    q = q_o(w)
    one_minus = 1.0 - q
    slow = np.min(np.abs(one_minus.zeros()))
    assert slow == pytest.approx(0.01 / 1.9 * w, rel=0.01)


@pytest.mark.parametrize("joint", [0, 1])
def test_estimate_recovers_an_input_disturbance_through_the_nominal_model(joint: int) -> None:
    """omega_m = g_T (tau + d) (exact ZOH of the nominal g_T): d_hat -> Q_o d, i.e. 0.99 d
    for a step, and |d_hat| ~ |Q_o(j w)| |d| for a slow sine."""
    loop = _loop()
    m = loop.models[joint]
    dob = DisturbanceObserver([m], [loop.omega_oc[joint]], t_s=T_S)
    plant = FilterBank.from_transfer_functions([m.g_T().zoh(T_S)])
    dob.set_steady(np.zeros(1))
    w_oc = loop.omega_oc[joint]
    n = int(40 / w_oc / T_S)
    tau = 0.01 * np.sin(np.arange(n) * T_S * 7.0)        # some applied torque, Nm
    d = 0.05                                             # Nm motor side
    omega = np.zeros(1)
    for k in range(n):
        d_hat = dob.estimate(omega).copy()
        dob.update(np.array([tau[k]]))
        omega = plant.step(np.array([tau[k] + d])).copy()
    assert d_hat[0] == pytest.approx(0.99 * d, rel=2e-3)


@pytest.mark.parametrize("joint", [0, 1])
def test_closed_loop_rejects_an_unmeasured_disturbance_like_one_minus_q_o(joint: int) -> None:
    """Against an unmeasured load torque (the DLTC sees nothing) the DOB divides the
    response of the position loop alone by about |1 - Q_o(j w)| (nominal drive)."""
    loop = _loop()
    w_oc = loop.omega_oc[joint]
    resp = {}
    for mode in ("dob_dltc", "none"):
        A, B, C = closed_loop(loop, joint, mode=mode)
        ws = np.array([0.05, 0.2, 1.0, 5.0]) * w_oc
        z = np.exp(1j * ws * T_S)
        resp[mode] = np.array([(C @ np.linalg.solve(zi * np.eye(len(A)) - A, B))[0, 0]
                               for zi in z])
    ratio = np.abs(resp["dob_dltc"] / resp["none"])
    expected = np.abs(1 - q_o(w_oc).freqresp(ws))
    np.testing.assert_allclose(ratio, expected, rtol=0.05)
    assert ratio[0] < 0.1 and ratio[2] > 1.0  # strong rejection below, waterbed above


def _naive_eq25(loop: CurrentLoop, joint: int) -> tuple[FilterBank, FilterBank]:
    """Eq. (25) as printed: tau_e* = (1 - Q_o)^-1 tau_r - (1 - Q_o)^-1 Q_o G_T^-1 omega, open
    loop (not fed the applied torque), Tustin."""
    tfs = loop.transfer_functions(joint)
    inv = (1.0 - tfs["q_o"]).inverse()
    return (FilterBank.from_transfer_functions([inv.bilinear(T_S)]),
            FilterBank.from_transfer_functions([(inv * tfs["g_o"]).bilinear(T_S)]))


def test_feedback_form_does_not_wind_up_in_saturation() -> None:
    """A 25 Nm unmeasured load on q1 saturates i_r for 0.5 s and drags the joint ~5 rad.
    Fed the applied torque, the DOB recovers with an overshoot under a fifth of that of
    eq. (25) run open loop (same c(z) and filters, integrating while saturated)."""
    joint = 0
    drive = RIG.drives[joint]
    loop = _loop()
    c_bank = FilterBank.from_transfer_functions([loop.discrete_filters(joint)["c"]])
    f_r, f_w = _naive_eq25(loop, joint)
    hk, eta, v_max = loop.models[joint].sltc_gain, drive.eta, drive.v_c_max
    real = CurrentLoop([drive], loop.params, t_s=T_S)
    real.reset(np.zeros(1))
    n = 4000
    t = np.arange(n) * T_S
    overshoot = {}
    for form in ("feedback", "open"):
        plant = TruePlant([drive], t_s=T_S)
        D = plant.disturbance_effect(lambda tt: 25.0 * ((tt >= 0.5) & (tt < 1.0))[:, None], n)
        q_log = np.zeros(n)
        saturated_any = False
        for k in range(n):
            q, dq = plant.q, plant.dq
            q_log[k] = q[0]
            if form == "feedback":
                i = real.step(np.zeros(1), dq, np.zeros(1), q)
                saturated_any |= bool(real.saturated[0])
            else:
                tau_r = c_bank.step(eta * (0.0 - q))
                tau_e = f_r.step(tau_r) - f_w.step(eta * dq)
                i = np.clip(hk * tau_e, -v_max, v_max)
            plant.step(i, D[k])
        assert saturated_any or form == "open"
        assert q_log[t < 1.0].min() < -4.0        # the load did drag the joint
        overshoot[form] = q_log[t >= 1.0].max()
    assert overshoot["feedback"] < 0.2 * overshoot["open"]
