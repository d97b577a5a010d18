"""CurrentLoop behaviour: start/restart, bumpless mode switching, bad input, saturation,
parameter checks, and that the filters run are the ones it reports."""

from __future__ import annotations

import math

import numpy as np
import pytest
from exo4_control.current_loop import CurrentLoop
from exo4_control.errors import ControlError
from exo4_control.filterbank import FilterBank
from exo4_control.params import CurrentLoopParams
from scipy import signal
from testkit.rig import RIG

T_S = RIG.t_s
ETA = np.array([d.eta for d in RIG.drives])
HK = np.array([d.h_c / d.k_t for d in RIG.drives])
TAU_L = np.array([3.0, 12.0, 8.0, 1.5])        # Nm at the output shafts


def _loop(**overrides: object) -> CurrentLoop:
    return CurrentLoop(RIG.drives, CurrentLoopParams.from_rig(RIG, **overrides), t_s=T_S)


def _n0(loop: CurrentLoop) -> np.ndarray:
    """(4,) V/Nm, N_Dc_f(1) of the bank that runs: h_c/k_t to the rounding of its 6th-order
    coefficients (~1e-6 at omega_c = 30 rad/s, test_ctl_dltc), not exactly."""
    return loop.dltc.bank.dc_gain


def _q0(loop: CurrentLoop) -> np.ndarray:
    """(4,) the DC gain of the SLTC's q_Dc bank as it runs (1 to its rounding)."""
    return FilterBank.from_transfer_functions(loop.dltc.filter_discrete).dc_gain


@pytest.mark.parametrize("mode", ["dob_dltc", "sltc", "none"])
def test_start_and_restart_have_no_filter_transient(mode: str) -> None:
    """After reset(q), constant inputs give a constant i_r from the first tick: the static
    law (h_c/k_t) tau_L/eta (+ k_d e) of the mode, before and after a restart.

    (With the DOB, a standing position error q_r != q with the joint not moving is a real
    disturbance to the observer, which then acts; there q_r = q.)  Constant to 1e-5: at
    rig.yaml's omega_c (30 rad/s) N_Dc_f's steady state is ill-conditioned in one 6th-order
    section (`_n0`) and its rounding drifts by ~2e-6 relative over the 200 ticks.
    """
    loop = _loop(mode=mode)
    q = np.array([1.0, 4.5, 0.5, 1.2])
    q_r = q + (0.0 if mode == "dob_dltc" else np.array([0.001, -0.002, 0.0, 0.0005]))
    k_d = np.array([d.k_d for d in loop.designs])
    static = HK * (k_d * ETA * (q_r - q))
    if mode != "none":
        static = static + (_n0(loop) if mode == "dob_dltc" else HK) * TAU_L / ETA
    for _ in range(2):
        loop.reset(q)
        out = np.array([loop.step(TAU_L, np.zeros(4), q_r, q) for _ in range(200)])
        np.testing.assert_allclose(out, np.broadcast_to(static, out.shape), rtol=1e-5,
                                   atol=1e-12)
        # Run it somewhere else for a while so the restart has stale state to forget.
        for _ in range(300):
            loop.step(3 * TAU_L, np.ones(4), q_r, q)


@pytest.mark.parametrize("mode", ["dob_dltc", "sltc"])
def test_restart_with_tau_hold_starts_from_it_and_fades_to_the_measurement(mode: str
                                                                           ) -> None:
    """reset(q, tau_hold): the first i_r is the static law of tau_hold (not of the
    measured tau_L), i_r then moves monotonically to the law of the measured tau_L, with
    the fade's time constant mode_transfer_time (T): after T it has covered 1 - 1/e of the
    way (within 0.2: N_Dc_f, and the SLTC's q_Dc, lag ~5/omega_c = 16 ms behind it at the
    paper's omega_c, which this test runs: at rig.yaml's 30 rad/s the lag, ~170 ms, would
    hide the fade), after 10 T all of it; a non-finite
    element of tau_hold leaves that joint on its measurement."""
    loop = _loop(mode=mode, omega_c=dict(RIG.current_loop.design("paper"))["omega_c"])
    q = np.array([1.0, 4.5, 0.5, 1.2])
    hold = np.array([5.0, 23.0, 2.0, math.nan])
    loop.reset(q, hold)
    T = loop.params.mode_transfer_time
    n = int(round(10 * T / T_S))
    out = np.array([loop.step(TAU_L, np.zeros(4), q, q) for _ in range(n)])
    n0 = _n0(loop) if mode == "dob_dltc" else HK * _q0(loop)
    start = n0 * np.where(np.isfinite(hold), hold, TAU_L) / ETA
    end = n0 * TAU_L / ETA
    np.testing.assert_allclose(out[0], start, rtol=1e-9)
    np.testing.assert_allclose(out[-1], end, rtol=1e-4)
    np.testing.assert_allclose(out[:, 3], end[3], rtol=1e-9)     # NaN: measured only
    for j in range(3):
        steps = np.diff(out[:, j]) * np.sign(end[j] - start[j])
        assert np.all(steps >= -1e-12), j
        covered = (out[int(round(T / T_S)), j] - start[j]) / (end[j] - start[j])
        tol = 0.2
        assert abs(covered - (1 - math.exp(-1))) < tol, (j, covered)
    # Without tau_hold the restart starts from the measurement, as before.
    loop.reset(q)
    np.testing.assert_allclose(loop.step(TAU_L, np.zeros(4), q, q), end, rtol=1e-9)


def test_mode_switch_is_bumpless_and_settles_to_the_new_law() -> None:
    """Switching dob_dltc -> none -> sltc never steps i_r by more than the loop's own
    per-tick change, and the new law is reached within ~5 mode_transfer_time."""
    loop = _loop()
    q = np.array([1.0, 4.5, 0.5, 1.2])
    q_r = q.copy()
    loop.reset(q)
    t = 0.0
    last = loop.step(TAU_L, np.zeros(4), q_r, q)
    for mode in ("none", "sltc"):
        for _ in range(100):
            t += T_S
            last = loop.step(TAU_L, np.zeros(4), q_r, q)
        loop.set_mode(mode)
        first = loop.step(TAU_L, np.zeros(4), q_r, q)
        np.testing.assert_allclose(first, last, atol=1e-9)
        settle = int(5 * loop.params.mode_transfer_time / T_S)
        outs = np.array([loop.step(TAU_L, np.zeros(4), q_r, q) for _ in range(settle)])
        assert np.max(np.abs(np.diff(outs, axis=0))) <= np.max(np.abs(outs[0] - outs[-1]))
        target = HK * TAU_L / ETA if mode == "sltc" else np.zeros(4)
        np.testing.assert_allclose(outs[-1], target,
                                   atol=0.01 * np.max(np.abs(HK * TAU_L / ETA)))
        assert loop.mode == mode and loop.params.mode == mode


def test_without_transfer_time_a_mode_switch_steps() -> None:
    """mode_transfer_time = 0 switches at once (shows the transfer above does the work)."""
    loop = _loop(mode_transfer_time=0.0)
    q = np.ones(4) * 1.2
    loop.reset(q)
    for _ in range(10):
        last = loop.step(TAU_L, np.zeros(4), q, q)
    loop.set_mode("none")
    first = loop.step(TAU_L, np.zeros(4), q, q)
    np.testing.assert_allclose(last, _n0(loop) * TAU_L / ETA, rtol=1e-9)
    np.testing.assert_allclose(first, 0.0, atol=1e-12)


@pytest.mark.parametrize("which", range(4))
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_is_held_per_joint(which: int, bad: float) -> None:
    """A non-finite element never reaches i_r: that joint uses its last good value and is
    flagged; the other joints give exactly what they give without the fault."""
    rng = np.random.default_rng(4)
    inputs = [(TAU_L + rng.normal(size=4), rng.normal(size=4) * 0.1,
               np.full(4, 1.0) + 0.01 * rng.normal(size=4), np.full(4, 1.0))
              for _ in range(50)]
    clean, faulty = _loop(), _loop()
    clean.reset(np.ones(4))
    faulty.reset(np.ones(4))
    joint = 2
    for k, args in enumerate(inputs):
        a = clean.step(*args)
        args_bad = [np.array(x, dtype=float) for x in args]
        if 20 <= k < 30:
            args_bad[which][joint] = bad
        b = faulty.step(*args_bad)
        assert np.all(np.isfinite(b))
        others = np.arange(4) != joint
        np.testing.assert_array_equal(a[others], b[others])
        assert faulty.input_valid[joint] == (not 20 <= k < 30)
        assert faulty.input_valid[others].all()


def test_saturation_is_flagged_and_bounded() -> None:
    """i_r never exceeds v_c_max; `saturated` says where it was clipped."""
    loop = _loop()
    loop.reset(np.ones(4))
    huge = np.array([500.0, 0.0, 0.0, -500.0])
    out = loop.step(huge, np.zeros(4), np.ones(4), np.ones(4))
    np.testing.assert_array_equal(np.abs(out) <= 10.0, True)
    np.testing.assert_array_equal(loop.saturated, [True, False, False, True])
    np.testing.assert_allclose(out[[0, 3]], [10.0, -10.0])


def test_the_filters_that_run_are_the_ones_reported() -> None:
    """With DOB and position loop idle, i_r - hk tau_r is the reported N_Dc_f(z) applied
    to tau_L/eta (scipy.signal.lfilter), i.e. the bank runs `discrete_filters` (to 1e-6 of
    the largest output: two DF2T runs of a 6th-order section with poles near z = 0.97
    from two rounded steady states, `_n0`)."""
    loop = _loop(mode="sltc")
    dltc = _loop()
    rng = np.random.default_rng(5)
    tau = rng.normal(size=(400, 4)) * 5
    q = np.ones(4)
    loop.reset(q)
    dltc.reset(q)
    got = []
    for row in tau:
        loop.step(row, np.zeros(4), q, q)
        dltc.step(row, np.zeros(4), q, q)
        got.append(dltc.i_dltc)
    got_arr = np.array(got)
    for j in range(4):
        b, a = dltc.discrete_filters(j)["N_Dc_f"].z_inverse_coefficients()
        zi = signal.lfiltic(b, a, [_n0(dltc)[j] * tau[0, j] / ETA[j]] * len(a),
                            [tau[0, j] / ETA[j]] * len(b))
        ref, _ = signal.lfilter(b, a, tau[:, j] / ETA[j], zi=zi)
        np.testing.assert_allclose(got_arr[:, j], ref, rtol=0.0,
                                   atol=1e-6 * np.max(np.abs(ref)))


@pytest.mark.parametrize(("field", "value", "message"), [
    ("omega_c", math.pi / T_S, "Nyquist"), ("omega_c", 5000.0, "Nyquist"),
    ("position_bandwidth", 4000.0, "Nyquist"), ("omega_c", -1.0, "> 0"),
    ("omega_oc_per_omega_n", np.nan, "finite"), ("position_bandwidth", 500.0, "verified"),
    ("position_phase_margin_deg", 85.0, "verified"), ("mode", "pid", "mode"),
    ("mode_transfer_time", -0.1, ">= 0"), ("position_rolloff", -1.0, ">= 0"),
    ("position_rolloff", 100.0, "above position_bandwidth"),
])
def test_bad_current_loop_parameters_raise(field: str, value: object, message: str) -> None:
    """Cut-offs at/above Nyquist, outside the verified ranges, NaN, bad mode -> ControlError."""
    with pytest.raises(ControlError, match=message):
        _loop(**{field: value})


def test_bad_calls_raise() -> None:
    """Wrong shapes and unknown modes are programming errors: ControlError."""
    loop = _loop()
    loop.reset(np.ones(4))
    with pytest.raises(ControlError, match="shape"):
        loop.step(np.zeros(3), np.zeros(4), np.zeros(4), np.zeros(4))
    with pytest.raises(ControlError, match="mode"):
        loop.set_mode("off")
    with pytest.raises(ControlError, match="unknown"):
        CurrentLoopParams.from_rig(RIG, omega=3.0)


def test_set_params_rebuilds_bumplessly() -> None:
    """New design parameters at run time: the filters restart in steady state and the
    change in i_r is faded out (first tick continuous)."""
    loop = _loop()
    q = np.ones(4)
    q_r = q + 0.001
    loop.reset(q)
    for _ in range(50):
        last = loop.step(TAU_L, np.zeros(4), q_r, q)
    loop.set_params(CurrentLoopParams.from_rig(RIG, position_bandwidth=30.0))
    first = loop.step(TAU_L, np.zeros(4), q_r, q)
    np.testing.assert_allclose(first, last, atol=1e-9)
    assert loop.params.position_bandwidth == 30.0


def test_defaults_come_from_rig_yaml() -> None:
    """CurrentLoopParams.from_rig reproduces rig.yaml's current_loop block."""
    p = CurrentLoopParams.from_rig(RIG)
    c = RIG.current_loop
    assert (p.mode, p.omega_c, p.omega_oc_per_omega_n, p.position_bandwidth,
            p.position_phase_margin_deg) == (c.mode, c.omega_c, c.omega_oc_per_omega_n,
                                             c.position_bandwidth,
                                             c.position_phase_margin_deg)
    loop = CurrentLoop(RIG.drives, p, t_s=T_S)
    np.testing.assert_allclose(loop.omega_oc, 0.2 * np.array([m.omega_n for m in loop.models]))


def test_restart_with_tau_hold_fades_the_position_controller_in() -> None:
    """reset(q, tau_hold) also fades c(z) in: with a standing error (mode none, i_r =
    (h_c/k_t) tau_r) the tick k's i_r is (1 - exp(-k t_s/T)) times the steady k_d law, T
    = mode_transfer_time, 0 at the first; reset(q) alone starts it at once."""
    loop = _loop(mode="none")
    q = np.array([1.0, 4.5, 0.5, 1.2])
    q_r = q + np.array([0.001, -0.002, 0.0005, 0.0])
    k_d = np.array([d.k_d for d in loop.designs])
    law = HK * k_d * ETA * (q_r - q)
    T = loop.params.mode_transfer_time
    loop.reset(q, np.zeros(4))
    for k in range(5):
        np.testing.assert_allclose(loop.step(TAU_L, np.zeros(4), q_r, q),
                                   (1 - math.exp(-k * T_S / T)) * law, rtol=1e-9, atol=1e-12)
    loop.reset(q)
    np.testing.assert_allclose(loop.step(TAU_L, np.zeros(4), q_r, q), law, rtol=1e-9,
                               atol=1e-12)
