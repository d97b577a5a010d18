"""The planner, eqs. (3)-(8), (19)-(24): tests 1, 2, 3 and 7 of the issue, blending, reset."""

from __future__ import annotations

import math

import numpy as np
import pytest
from exo4_control.errors import ControlError
from exo4_control.nullspace import resolve, resolve_acceleration
from exo4_control.params import PlannerParams
from exo4_control.planner import Planner
from hypothesis import given, settings
from hypothesis import strategies as st
from testkit.rig import RIG

from exo4_description import ExoModel

MODEL = ExoModel(RIG)
T_S = RIG.t_s


def _planner(t_s: float = T_S, **overrides: object) -> Planner:
    return Planner(MODEL, PlannerParams.from_rig(RIG, **overrides), t_s=t_s)


def _q_in_range(u: list[float]) -> np.ndarray:
    return MODEL.q_min + (MODEL.q_max - MODEL.q_min) * np.asarray(u)


unit4 = st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4)
force3 = st.lists(st.floats(-50.0, 50.0), min_size=3, max_size=3)


# -- test 1: the null space leaves the task alone -----------------------------------------
@settings(max_examples=60, deadline=None, derandomize=True)
@given(u=unit4, dq=st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4), f_ua=force3,
       f_la=force3)
def test_null_space_part_is_invisible_to_the_task(u: list[float], dq: list[float],
                                                   f_ua: list[float],
                                                   f_la: list[float]) -> None:
    """J_v_la ddq_null = 0 (to 1e-9 relative) and J ddq_task + dJ dq = xdd_r, anywhere."""
    q = _q_in_range(u)
    planner = _planner()
    planner.reset(q, np.asarray(dq))
    out = planner.step(q, dq, f_ua, f_la)
    kin = MODEL.kinematics(q, dq)
    J = kin.J_v_la
    scale = 1.0 + np.linalg.norm(out.ddq_null)
    assert np.linalg.norm(J @ out.ddq_null) <= 1e-9 * scale
    if out.sigma_min > 2 * RIG.planner.jacobian_damping:
        np.testing.assert_allclose(J @ out.ddq_task + kin.dJdq_la, out.xdd_r_la,
                                   atol=1e-9 * (1 + np.linalg.norm(out.xdd_r_la)))
    np.testing.assert_allclose(out.ddq_r, out.ddq_task + out.ddq_null)


@pytest.mark.parametrize("q4", [0.0, 1e-6, 0.005, 0.02, math.pi])
def test_null_space_and_damping_at_and_near_the_elbow_singularity(q4: float) -> None:
    """At q4 = 0 or pi J_v_la loses rank: ddq_r stays finite and bounded, J N xi = 0."""
    q = MODEL.mid_range()
    q[3] = q4
    planner = _planner()
    planner.reset(q, np.zeros(4))
    out = planner.step(q, np.zeros(4), [20.0, -10.0, 5.0], [30.0, 30.0, -30.0])
    J = MODEL.kinematics(q).J_v_la
    assert out.valid and np.all(np.isfinite(out.ddq_r))
    assert np.linalg.norm(J @ out.ddq_null) <= 1e-9 * (1 + np.linalg.norm(out.ddq_null))
    lam = RIG.planner.jacobian_damping
    # The damped inverse never exceeds 0.58/lambda: |ddq_task| <= that times |xdd_r - dJ dq|.
    bound = 0.58 / lam * np.linalg.norm(out.xdd_r_la - MODEL.kinematics(q).dJdq_la)
    assert np.linalg.norm(out.ddq_task) <= bound * (1 + 1e-9)
    assert out.damped == (out.sigma_min < 2 * lam)


def test_resolve_projector_is_exact_for_a_rank_deficient_jacobian() -> None:
    """N from resolve() is a symmetric idempotent projector with J N = 0, even at rank 2."""
    rng = np.random.default_rng(3)
    J = rng.normal(size=(3, 4))
    J[2] = 0.3 * J[0] - 2.0 * J[1]  # rank 2
    res = resolve(J, damping=0.01)
    np.testing.assert_allclose(J @ res.N, 0.0, atol=1e-12)
    np.testing.assert_allclose(res.N @ res.N, res.N, atol=1e-12)
    np.testing.assert_allclose(res.N, res.N.T, atol=1e-15)
    assert res.damped and np.all(np.isfinite(res.J_pinv))
    J_full = rng.normal(size=(3, 4))
    res_full = resolve(J_full, damping=0.01)
    np.testing.assert_allclose(J_full @ res_full.J_pinv, np.eye(3), atol=1e-12)


# -- test 2: ideal tracking gives the desired impedance ---------------------------------------
def _run_ideal(planner: Planner, q0: np.ndarray, n: int, force, t_s: float):
    """Integrate the ideal plant ddq = ddq_r (constant over each tick) and return e_la(t)."""
    q, dq = q0.copy(), np.zeros(4)
    planner.reset(q, dq)
    es = []
    for k in range(n):
        kin = MODEL.kinematics(q, dq)
        f_h = force(k, kin)
        out = planner.step(q, dq, [2.0, -1.0, 3.0], kin.R_la.T @ f_h)
        assert out.valid
        es.append(out.e_la)
        ddq = out.ddq_r
        q = q + t_s * dq + 0.5 * t_s**2 * ddq
        dq = dq + t_s * ddq
    return np.array(es)


def test_ideal_tracking_gives_the_desired_impedance_for_a_force_step() -> None:
    """M e'' + B e' + K e = f_h: with m = 0.5, k = 2000, b = 2 sqrt(m k) (critically damped,
    w = sqrt(k/m)) a force step F gives e(t) = F/k (1 - (1 + w t) exp(-w t)).

    The upper-arm force is non-zero, so the null-space motion runs at the same time.  (A
    prescribed force with eq. (22) in the loop makes x_la drift at about
    human_acc_cutoff |e|/2, since x_d follows x_hat_h = x_la - K_hat^-1 f; k is chosen
    stiff so that the drift stays at ~1 cm over the test.)
    """
    t_s = 1e-4
    m, k = 0.5, 2000.0
    b = 2 * math.sqrt(m * k)
    planner = _planner(t_s=t_s, m_vd=[m] * 3, b_vd=[b] * 3, k_vd=[k] * 3)
    F = np.array([5.0, -3.0, 2.0])
    n = 1500
    es = _run_ideal(planner, MODEL.mid_range(), n, lambda i, kin: F if i >= 1 else 0 * F, t_s)
    t = (np.arange(n) - 1) * t_s
    w = math.sqrt(k / m)
    analytic = np.outer(1 - (1 + w * t) * np.exp(-w * t), F / k)
    analytic[0] = 0.0
    err = np.max(np.abs(es - analytic))
    assert err < 0.005 * np.max(np.abs(F / k))
    assert np.max(np.abs(es[-1] - F / k)) < 0.005 * np.max(np.abs(F / k))


def test_ideal_tracking_with_the_support_spring_and_eq_22() -> None:
    """The support-spring case (K_vd = 0, K_hat = K_s, fixed stiff human): released with
    the spring pre-loaded by delta, e obeys M e'' + B e' + K_s e = 0, e(0) = -delta."""
    t_s = 1e-4
    params = PlannerParams.from_rig(RIG)
    m, b = params.m_vd[0], params.b_vd[0]
    k_s = RIG.lower_arm.k_s
    planner = Planner(MODEL, params, t_s=t_s)
    q0 = MODEL.mid_range()
    delta = np.array([0.005, -0.004, 0.003])
    x_h = MODEL.kinematics(q0).x_la - delta
    n = 2000
    es = _run_ideal(planner, q0, n, lambda i, kin: k_s * (kin.x_la - x_h), t_s)
    t = np.arange(n) * t_s
    w_n = math.sqrt(k_s[0] / m)
    zeta = b / (2 * math.sqrt(m * k_s[0]))
    w_d = w_n * math.sqrt(1 - zeta**2)
    shape = np.exp(-zeta * w_n * t) * (np.cos(w_d * t)
                                      + zeta / math.sqrt(1 - zeta**2) * np.sin(w_d * t))
    analytic = np.outer(shape, -delta)
    assert np.max(np.abs(es - analytic)) < 0.01 * np.max(np.abs(delta))


# -- test 3: eq. (22) is exact -------------------------------------------------------------
@settings(max_examples=40, deadline=None, derandomize=True)
@given(u=unit4, offset=st.lists(st.floats(-0.01, 0.01), min_size=3, max_size=3))
def test_eq22_recovers_the_human_position_exactly(u: list[float], offset: list[float]) -> None:
    """The springs act along the support axes (eq. 19; pure springs, eq. 20, so the
    planner's k_stop_la is 0 - the stop is test_ctl_human_estimate's): with an
    anisotropic K_hat_s = K_s x_hat_h_la = x_h_la to 1e-12 m; with a wrong K_hat the error is
    R (I - K_hat^-1 K_s) R^T (x_la - x_h) exactly.  A base-frame division by the
    support-frame stiffnesses (eq. 22 as printed) fails the first check wherever R_la
    mixes the axes."""
    q = _q_in_range(u)
    k_s = np.array([300.0, 620.0, 1245.0])
    kin = MODEL.kinematics(q)
    R = kin.R_la
    x_h = kin.x_la - np.asarray(offset)
    f_e = k_s * (R.T @ (kin.x_la - x_h))                   # eq. (20) in Sigma_la
    planner = _planner(k_hat_s_la=k_s, k_stop_la=0.0)
    planner.reset(q, np.zeros(4))
    out = planner.step(q, np.zeros(4), np.zeros(3), f_e)
    np.testing.assert_allclose(out.x_hat_h_la, x_h, atol=1e-12)
    k_hat = np.array([350.0, 600.0, 1000.0])
    wrong = _planner(k_hat_s_la=k_hat, k_stop_la=0.0)
    wrong.reset(q, np.zeros(4))
    out_w = wrong.step(q, np.zeros(4), np.zeros(3), f_e)
    expected = R @ ((1 - k_s / k_hat) * (R.T @ (kin.x_la - x_h)))
    np.testing.assert_allclose(out_w.x_hat_h_la - x_h, expected, atol=1e-12)


def test_eq22_with_per_axis_stiffness_is_not_the_base_frame_division() -> None:
    """At a pose where R_la mixes the base axes, the base-frame division (R f^e)/k_hat
    misses the contact by millimetres for a 5 mm deflection; the support-frame form hits it."""
    q = MODEL.mid_range()
    kin = MODEL.kinematics(q)
    R = kin.R_la
    assert np.max(np.abs(R - np.diag(np.diag(R)))) > 0.3      # the axes are mixed here
    k_s = np.array([150.0, 620.0, 2490.0])
    x_h = kin.x_la - np.array([0.005, -0.004, 0.003])
    f_e = k_s * (R.T @ (kin.x_la - x_h))
    planner = _planner(k_hat_s_la=k_s)
    planner.reset(q, np.zeros(4))
    x_hat = planner.step(q, np.zeros(4), np.zeros(3), f_e).x_hat_h_la
    base_division = kin.x_la - (R @ f_e) / k_s
    np.testing.assert_allclose(x_hat, x_h, atol=1e-12)
    assert np.linalg.norm(base_division - x_h) > 1e-3


# -- test 7: bad input is refused; non-finite input never gives non-finite output ------------
@pytest.mark.parametrize(("field", "value", "message"), [
    ("m_vd", [0.5, -0.1, 0.5], "m_vd"), ("b_vd", [-1.0, 20.0, 20.0], "b_vd"),
    ("k_vd", [0.0, -5.0, 0.0], "k_vd"), ("m_xi", [0.1, 0.1, 0.0, 0.1], "m_xi"),
    ("b_xi", [4.0, np.nan, 4.0, 4.0], "finite"), ("k_hat_s_la", [1.0, 2.0], "shape"),
    ("human_acc_cutoff", np.inf, "finite"), ("jacobian_damping", 0.0, "> 0"),
])
def test_bad_planner_parameters_raise(field: str, value: object, message: str) -> None:
    """Negative mass/damping/stiffness, NaN, wrong length -> ControlError naming the field."""
    with pytest.raises(ControlError, match=message) as info:
        PlannerParams.from_rig(RIG, **{field: value})
    assert field in str(info.value)


def test_cutoff_at_or_above_nyquist_is_refused() -> None:
    """human_acc_cutoff >= pi/t_s raises, at construction and in set_params."""
    with pytest.raises(ControlError, match="Nyquist"):
        _planner(human_acc_cutoff=math.pi / T_S)
    planner = _planner()
    with pytest.raises(ControlError, match="Nyquist"):
        planner.set_params(PlannerParams.from_rig(RIG, human_acc_cutoff=5000.0), blend_time=0.1)
    with pytest.raises(ControlError, match="unknown"):
        PlannerParams.from_rig(RIG, m_vdd=[1.0, 1.0, 1.0])


@pytest.mark.parametrize("where", ["q", "dq", "f_e_ua", "f_e_la", "x_ext_la"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_step_input_holds_the_last_reference(where: str, bad: float) -> None:
    """A non-finite input gives valid=False, all outputs finite, q_r held, dq_r = 0; the
    next good tick goes on from the held q_r."""
    q, dq = MODEL.mid_range(), np.full(4, 0.1)
    planner = _planner()
    planner.reset(q, dq)
    args = {"q": q, "dq": dq, "f_e_ua": np.ones(3), "f_e_la": np.array([2.0, -1.0, 0.5]),
            "x_ext_la": np.zeros(3)}
    good = planner.step(**args)
    bad_args = dict(args)
    bad_args[where] = np.array(args[where], dtype=float)
    bad_args[where][1] = bad
    held = planner.step(**bad_args)
    assert not held.valid and good.valid
    for name in held.__dataclass_fields__:
        value = getattr(held, name)
        assert np.all(np.isfinite(value)), name
    np.testing.assert_array_equal(held.q_r, good.q_r)
    np.testing.assert_array_equal(held.dq_r, 0.0)
    again = planner.step(**args)
    assert again.valid
    assert np.max(np.abs(again.q_r - good.q_r)) < 1e-3


def test_wrong_shapes_raise() -> None:
    """A wrongly shaped input is a programming error: ControlError, not a held output."""
    planner = _planner()
    planner.reset(MODEL.mid_range(), np.zeros(4))
    with pytest.raises(ControlError, match="shape"):
        planner.step(np.zeros(3), np.zeros(4), np.zeros(3), np.zeros(3))
    with pytest.raises(ControlError, match="finite"):
        planner.reset(np.full(4, np.nan), np.zeros(4))


# -- integration, reset, clamps, blending -------------------------------------------------
def test_reset_starts_from_the_measured_state_without_a_jump() -> None:
    """After reset(q, dq) the first q_r is q + t_s dq + t_s^2 ddq_r (semi-implicit Euler)."""
    q, dq = MODEL.mid_range(), np.array([0.2, -0.1, 0.05, 0.3])
    planner = _planner()
    for _ in range(2):  # a restart behaves like a start
        planner.reset(q, dq)
        out = planner.step(q, dq, np.zeros(3), np.array([1.0, 2.0, -1.0]))
        np.testing.assert_allclose(out.dq_r, dq + T_S * out.ddq_r, atol=1e-15)
        np.testing.assert_allclose(out.q_r, q + T_S * out.dq_r, atol=1e-15)
        np.testing.assert_allclose(out.dx_hat_h_la, MODEL.kinematics(q, dq).J_v_la @ dq)


def test_reference_cannot_run_away() -> None:
    """A large constant force for 10 s: q_r stays in the joint ranges, |dq_r| <= dq_max."""
    planner = _planner()
    q = MODEL.mid_range()
    planner.reset(q, np.zeros(4))
    seen_clamp = False
    for _ in range(10000):
        out = planner.step(q, np.zeros(4), [30.0, 0.0, -30.0], [40.0, -40.0, 40.0])
        assert np.all(out.q_r >= MODEL.q_min) and np.all(out.q_r <= MODEL.q_max)
        assert np.all(np.abs(out.dq_r) <= RIG.joints.dq_max)
        seen_clamp |= bool(out.clamped.any())
    assert seen_clamp


def test_blending_never_steps_a_gain() -> None:
    """set_params(blend_time=T): each gain moves by at most |delta| t_s/T per tick and
    reaches the target after T; a second change mid-blend starts from where it is."""
    planner = _planner()
    q = MODEL.mid_range()
    planner.reset(q, np.zeros(4))
    start = planner.effective_params.pack()
    target = PlannerParams.from_rig(RIG, m_vd=[1.0, 2.0, 0.8], b_vd=[40.0, 80.0, 10.0],
                                    k_vd=[100.0, 0.0, 50.0], human_acc_cutoff=120.0,
                                    m_xi=[0.2, 0.3, 0.1, 0.05])
    T = 0.05
    planner.set_params(target, blend_time=T)
    limit = np.abs(target.pack() - start) * T_S / T * (1 + 1e-9) + 1e-12
    previous = start
    for k in range(int(T / T_S) + 5):
        planner.step(q, np.zeros(4), np.zeros(3), np.zeros(3))
        now = planner.effective_params.pack()
        assert np.all(np.abs(now - previous) <= limit), k
        previous = now
    np.testing.assert_allclose(previous, target.pack())
    assert planner.params is target and not planner.blending
    # Change again, then again half-way: never a jump.
    other = PlannerParams.from_rig(RIG)
    planner.set_params(other, blend_time=T)
    for _ in range(10):
        planner.step(q, np.zeros(4), np.zeros(3), np.zeros(3))
    mid = planner.effective_params.pack()
    planner.set_params(target, blend_time=T)
    planner.step(q, np.zeros(4), np.zeros(3), np.zeros(3))
    step = np.abs(planner.effective_params.pack() - mid)
    assert np.all(step <= np.abs(target.pack() - mid) * T_S / T * (1 + 1e-9) + 1e-12)


def test_fast_resolution_equals_the_svd_one() -> None:
    """resolve_acceleration's closed form (adjugate, minors) equals resolve()'s SVD J^+ and
    N = v4 v4^T, on random Jacobians on both sides of the damped band."""
    rng = np.random.default_rng(6)
    lam = 0.01
    for scale in (0.3, 0.02, 0.004):
        for _ in range(200):
            J = rng.normal(size=(3, 4)) * 0.3
            J[2] *= scale / 0.3
            xdd, xi = rng.normal(size=3), rng.normal(size=4)
            task, null, sigma = resolve_acceleration(J, xdd, xi, damping=lam)
            res = resolve(J, damping=lam)
            np.testing.assert_allclose(task, res.J_pinv @ xdd,
                                       atol=1e-10 * (1 + np.abs(res.J_pinv @ xdd).max()))
            np.testing.assert_allclose(null, res.N @ xi, atol=1e-10 * (1 + np.abs(xi).max()))
            assert sigma == pytest.approx(res.sigma[2], rel=1e-8, abs=1e-12)


def test_a_planner_never_reset_starts_from_the_first_good_measurement() -> None:
    """Without reset(), the first valid tick starts from the measured state (no jump to
    mid-range); before it, outputs are flagged invalid."""
    planner = _planner()
    q = MODEL.mid_range() + np.array([0.2, -0.1, 0.3, -0.2])
    bad = planner.step(np.full(4, np.nan), np.zeros(4), np.zeros(3), np.zeros(3))
    assert not bad.valid
    out = planner.step(q, np.zeros(4), np.zeros(3), np.zeros(3))
    assert out.valid
    assert np.max(np.abs(out.q_r - q)) < 1e-4


# -- restart fade ---------------------------------------------------------------------------
def test_restart_fades_ddq_r_in_with_restart_time() -> None:
    """With restart_time T, after reset(q, dq) the tick k's ddq_r is (1 - exp(-k t_s/T))
    times what the law asks for at that tick (its ddq_task + ddq_null), 0 at the first; a
    second reset starts the fade again; with T = 0 (the default) the law is used at once."""
    T, t_s = 0.05, RIG.t_s
    q, dq = MODEL.mid_range(), np.array([0.0, -0.3, 0.0, 0.0])   # the arm still falling
    f_la = [0.0, 0.0, 5.0]
    faded = Planner(MODEL, PlannerParams.from_rig(RIG), t_s=t_s, restart_time=T)
    plain = _planner()
    for _ in range(2):
        faded.reset(q, dq)
        plain.reset(q, dq)
        for k in range(5):
            out = faded.step(q, dq, [0.0] * 3, f_la)
            law = out.ddq_task + out.ddq_null
            assert np.linalg.norm(law) > 1.0
            np.testing.assert_allclose(out.ddq_r, (1 - math.exp(-k * t_s / T)) * law,
                                       rtol=1e-12, atol=1e-12)
            ref = plain.step(q, dq, [0.0] * 3, f_la)
            np.testing.assert_allclose(ref.ddq_r, ref.ddq_task + ref.ddq_null)
    with pytest.raises(ControlError, match="restart_time"):
        Planner(MODEL, PlannerParams.from_rig(RIG), t_s=t_s, restart_time=-1.0)


@pytest.mark.parametrize("kernel", [False, True])
def test_realizable_reference_never_leads_a_limited_joint(kernel: bool) -> None:
    """With the lower-arm support pushed (the reference accelerating away from a joint at
    rest), limited = 0 everywhere (or None) integrates the paper's law bit for bit; a
    joint limited in the direction its reference leads gets dq_r = dq and q_r advanced
    by t_s dq only (the reference stays one state), a joint limited the other way and a
    free joint integrate as without the limit."""
    q, dq = MODEL.mid_range(), np.array([0.05, -0.02, 0.01, 0.0])
    f_ua, f_la = np.zeros(3), np.array([8.0, -6.0, 5.0])
    runs = {}
    for name, limited in (("none", None), ("zeros", np.zeros(4)), ("lim", "auto")):
        p = Planner(MODEL, PlannerParams.from_rig(RIG), t_s=T_S, kernel=kernel)
        p.reset(q, dq)
        outs = []
        lim = None
        for _ in range(20):
            if isinstance(limited, str):
                lead = np.sign(outs[-1].dq_r - dq) if outs else np.zeros(4)
                lim = np.array([lead[0], -lead[1], 0.0, 0.0])   # q1 with, q2 against
            else:
                lim = limited
            q_r_before = p.q_r
            outs.append(p.step(q, dq, f_ua, f_la, limited=lim))
        runs[name] = (outs, q_r_before, lim)
    free, zeros = runs["none"][0], runs["zeros"][0]
    for a, b in zip(free, zeros, strict=True):
        assert np.array_equal(a.q_r, b.q_r) and np.array_equal(a.dq_r, b.dq_r)
    outs, q_r_before, lim = runs["lim"]
    last, ref = outs[-1], free[-1]
    assert lim[0] != 0 and abs(free[-1].dq_r[0] - dq[0]) > 1e-3    # it did lead
    assert last.dq_r[0] == dq[0] and last.clamped[0]
    assert last.q_r[0] == q_r_before[0] + T_S * dq[0]
    assert np.array_equal(last.dq_r[2:], ref.dq_r[2:])              # free joints untouched
    # q2 limited against its lead integrates as if free: the law reads the measured
    # state only, so q1's realizable reference does not reach the other joints.
    assert np.array_equal(last.dq_r[1], ref.dq_r[1])
