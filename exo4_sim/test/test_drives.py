"""The CCDC drive model against analytic responses (Appendix C, Fig. 6)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from exo4_sim.drives import DriveBank
from exo4_sim.errors import SimError
from testkit.rig import RIG

H = RIG.t_s / 4


def _run(bank: DriveBank, n: int, i_r: np.ndarray, omega_m: np.ndarray,
         i_a: np.ndarray | None = None, v_c: np.ndarray | None = None,
         sat: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n sub-steps from the given state: (i_a (n+1, 4), v_c (n+1, 4), sat (n+1, 4))."""
    i = np.zeros(4) if i_a is None else i_a
    v = np.zeros(4) if v_c is None else v_c
    s = np.zeros(4) if sat is None else sat
    I, V, S = [i], [v], [s]
    for _ in range(n):
        i, v, s, _ = bank.advance(i, v, s, bank.command(i_r), omega_m)
        I.append(i)
        V.append(v)
        S.append(s)
    return np.array(I), np.array(V), np.array(S)


def test_closed_current_loop_matches_the_exact_second_order_step_response():
    """Locked rotor, i_r step: i_a(t) is the integral loop's 2nd-order response to i_r/h_c.

    l_a di/dt = k_r v_c - r_a i, dv_c/dt = k_c (i_r - h_c i): i/i_r = (k_c k_r/l_a) /
    (s^2 + (r_a/l_a) s + k_c k_r h_c / l_a).  The exact discretisation must match the
    closed form at every sub-step to round-off.
    """
    bank = DriveBank(RIG.drives, H)
    i_r = np.array([1.0, -2.0, 3.0, 0.5])
    n = 40
    I, V, S = _run(bank, n, i_r, np.zeros(4))
    t = H * np.arange(n + 1)
    for j in range(4):
        sigma = bank.r_a[j] / (2 * bank.l_a[j])
        wn2 = bank.k_c[j] * bank.k_r[j] * bank.h_c[j] / bank.l_a[j]
        wd = math.sqrt(wn2 - sigma**2)
        final = i_r[j] / bank.h_c[j]
        exact = final * (1 - np.exp(-sigma * t) * (np.cos(wd * t) + sigma / wd * np.sin(wd * t)))
        np.testing.assert_allclose(I[:, j], exact, rtol=0, atol=1e-9 * abs(final))
    assert not S.any(), "a 3 V step must not saturate the controller"
    # rig.yaml's k_c is the technical optimum: damping 1/sqrt(2).
    zeta = (bank.r_a / (2 * bank.l_a)) / np.sqrt(bank.k_c * bank.k_r * bank.h_c / bank.l_a)
    np.testing.assert_allclose(zeta, 1 / math.sqrt(2), rtol=2e-3)


def test_current_loop_with_small_tau_a_is_first_order_with_1_over_hc_kc_kr_ka():
    """With tau_a -> 0 the loop is first order, time constant 1/(h_c k_c k_r k_a) (eq. C.2).

    Approximation: l_a reduced 1000x (tau_a = 0.27 us against the 0.55 ms loop); the
    response must match i_r/h_c (1 - exp(-t/tau)) within 0.5 % of the final value.
    """
    drives = [dataclasses.replace(d, l_a=d.l_a / 1000) for d in RIG.drives]
    bank = DriveBank(drives, H)
    tau = bank.current_loop_time_constant
    np.testing.assert_allclose(tau, 2 * np.array([d.l_a / d.r_a for d in RIG.drives]),
                               rtol=2e-3)   # k_c chosen as 1/(2 tau_a) in rig.yaml
    i_r = np.full(4, 2.0)
    n = 20
    I, _, _ = _run(bank, n, i_r, np.zeros(4))
    t = H * np.arange(n + 1)[:, None]
    first_order = i_r / bank.h_c * (1 - np.exp(-t / tau))
    np.testing.assert_allclose(I, first_order, rtol=0, atol=5e-3 * float(np.max(i_r / bank.h_c)))


def test_voltage_step_through_the_saturated_amplifier_is_the_rl_response():
    """Integrator held at v_c_max: v_a = V_dc, i_a(t) = i_inf (1 - exp(-t/tau_a)).

    The motor turns at a constant speed chosen so that i_inf = 10 A stays below the
    15 A the 10 V set value asks for: the error keeps pushing outwards, the
    anti-windup holds the integrator, and the armature sees a clean voltage step.
    """
    bank = DriveBank(RIG.drives, H)
    i_inf = 10.0
    omega_m = (bank.V_dc - bank.r_a * i_inf) / bank.k_b
    sat = np.ones(4)
    I, V, S = _run(bank, 12, np.full(4, 10.0), omega_m, v_c=bank.v_lim.copy(), sat=sat)
    t = H * np.arange(13)[:, None]
    np.testing.assert_allclose(I, i_inf * (1 - np.exp(-t / bank.tau_a)), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(V, np.broadcast_to(bank.v_lim, V.shape))
    assert np.all(S == 1)
    np.testing.assert_allclose(bank.k_r * bank.v_lim, bank.V_dc)   # |v_a| <= V_dc


def test_locked_rotor_rl_response_until_the_loop_takes_over():
    """A locked rotor with the integrator held at +v_c_max: i = V_dc/r (1 - e^-t/tau_a).

    Short sub-steps resolve the 57 us the 24 V drive needs to reach the 15 A the
    10 V command asks for; then the anti-windup must release the integrator and the
    current settle at i_s_max (= 10 V / h_c) without winding up.
    """
    h = 2e-6
    bank = DriveBank(RIG.drives, h)
    I, V, S = _run(bank, 4000, np.full(4, 10.0), np.zeros(4), v_c=bank.v_lim.copy(),
                   sat=np.ones(4))
    t = h * np.arange(len(I))[:, None]
    rl = bank.V_dc / bank.r_a * (1 - np.exp(-t / bank.tau_a))
    held = np.all(S == 1, axis=1)
    assert held[:5].all() and not held[-1]
    np.testing.assert_allclose(I[held], rl[held], rtol=1e-9)
    np.testing.assert_allclose(I[-1], bank.i_s_max, rtol=1e-3)
    assert np.all(np.abs(V) <= bank.v_lim + 1e-12)


def test_anti_windup_releases_as_soon_as_the_error_turns():
    """A long unreachable command saturates v_c; when i_r drops, v_c falls at once.

    Without anti-windup the integrator would have wound up for ~100 ms and held the
    current high long after the command dropped.
    """
    bank = DriveBank(RIG.drives, H)
    omega_m = 0.95 * bank.V_dc / bank.k_b        # back EMF leaves room for ~5 % of V_dc
    I, V, S = _run(bank, 400, np.full(4, 10.0), omega_m)
    assert np.all(S[-1] == 1) and np.all(I[-1] < bank.i_s_max)
    np.testing.assert_allclose(V[-1], bank.v_lim)
    I2, V2, S2 = _run(bank, 8, np.zeros(4), omega_m, i_a=I[-1], v_c=V[-1], sat=S[-1])
    assert not S2[1].any(), "the integrator must leave the limit on the first sub-step"
    assert np.all(V2[2] < V2[1]) and np.all(V2[1] < bank.v_lim)


def test_command_saturation_and_current_limit():
    """|i_r| is clipped at 10 V; the loop then settles at +/- i_s_max, never beyond."""
    bank = DriveBank(RIG.drives, H)
    np.testing.assert_array_equal(bank.command(np.array([20.0, -30.0, 9.0, -10.0])),
                                  [10.0, -10.0, 9.0, -10.0])
    I, _, _ = _run(bank, 200, np.array([25.0, -25.0, 25.0, -25.0]), np.zeros(4))
    np.testing.assert_allclose(np.abs(I[-1]), bank.i_s_max, rtol=1e-9)
    assert np.max(np.abs(I)) <= 1.05 * bank.i_s_max[0]   # technical optimum: ~4 % overshoot


def test_disabled_amplifier_gives_no_current():
    """Power stage open: zero current whatever the command and the speed."""
    bank = DriveBank(RIG.drives, H)
    i, v, s, m = bank.advance(np.full(4, 3.0), np.full(4, 2.0), np.zeros(4),
                              np.full(4, 10.0), np.full(4, 100.0), enabled=False)
    for arr in (i, v, s, m):
        np.testing.assert_array_equal(arr, np.zeros(4))


def test_mean_current_is_the_time_average_of_the_exact_response():
    """The torque impulse uses the mean current over the sub-step: check it by quadrature."""
    bank = DriveBank(RIG.drives, H)
    fine = DriveBank(RIG.drives, H / 2000)
    i_r, omega = np.array([2.0, -1.0, 4.0, 1.0]), np.array([50.0, -20.0, 10.0, 0.0])
    _, _, _, mean = bank.advance(np.zeros(4), np.zeros(4), np.zeros(4), i_r, omega)
    i, v, s = np.zeros(4), np.zeros(4), np.zeros(4)
    acc = np.zeros(4)
    for _ in range(2000):
        i, v, s, m = fine.advance(i, v, s, i_r, omega)
        acc += m
    np.testing.assert_allclose(mean, acc / 2000, rtol=1e-9, atol=1e-12)


def test_reflected_inertia_friction_and_gear_loss():
    """J_refl = j_m eta^2 + j_g, f_v = f_m eta^2 + f_g, forward drive gives eff * eta k_t i."""
    bank = DriveBank(RIG.drives, H)
    for j, d in enumerate(RIG.drives):
        assert bank.J_refl[j] == pytest.approx(d.j_m * d.eta**2 + d.j_g)
        assert bank.f_v[j] == pytest.approx(d.i_0 * d.k_t / d.dq_max_motor * d.eta**2 + d.f_g)
    i_a = np.array([2.0, 1.0, -1.5, 3.0])
    tau_m = bank.motor_torque(i_a)
    np.testing.assert_allclose(tau_m, [d.eta * d.k_t * i for d, i in zip(RIG.drives, i_a,
                                                                          strict=True)])
    dq = np.sign(i_a) * 1.0          # driving forwards, far above v_s
    tau_f, d_f = bank.friction_torque(dq, tau_m)
    eff = np.array([d.gear_efficiency for d in RIG.drives])
    np.testing.assert_allclose(tau_m - (tau_f - bank.f_v * dq), eff * tau_m, rtol=1e-9)
    # Back-driving: the loss still opposes the motion (it can only dissipate).
    tau_f_back, _ = bank.friction_torque(-dq, tau_m)
    assert np.all((tau_f_back - bank.f_v * -dq) * -dq > 0)
    # The implicit step's derivative matches a finite difference.
    for v in (0.0, 0.01, -0.03, 0.5):
        dqv = np.full(4, v)
        eps = 1e-7
        fd = (bank.friction_torque(dqv + eps, tau_m)[0]
              - bank.friction_torque(dqv - eps, tau_m)[0]) / (2 * eps)
        np.testing.assert_allclose(bank.friction_torque(dqv, tau_m)[1], fd, rtol=1e-5)
    off = DriveBank(RIG.drives, H, friction=False)
    np.testing.assert_array_equal(off.friction_torque(dq, tau_m)[0], np.zeros(4))


def test_bad_arguments_raise_sim_error():
    """A sub-step <= 0, the wrong drive count or a negative Coulomb friction are refused."""
    with pytest.raises(SimError, match="sub-step"):
        DriveBank(RIG.drives, 0.0)
    with pytest.raises(SimError, match="4 drives"):
        DriveBank(RIG.drives[:3], H)
    with pytest.raises(SimError, match="coulomb"):
        DriveBank(RIG.drives, H, coulomb=[-1.0, 0, 0, 0])
