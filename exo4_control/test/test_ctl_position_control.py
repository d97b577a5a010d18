"""c(s) of eq. (18): the design rule gives the configured crossover and phase margin."""

from __future__ import annotations

import numpy as np
import pytest
from control_testplant import continuous_model
from exo4_control.current_loop import CurrentLoop
from exo4_control.errors import ControlError
from exo4_control.params import CurrentLoopParams
from exo4_control.position_control import design_lead
from exo4_control.transfer_function import TransferFunction
from exo4_description.model import ExoModel
from scipy import optimize, signal
from testkit.rig import RIG

PAPER = dict(RIG.current_loop.design("paper"))   # rig.yaml current_loop.paper_design
LOAD = tuple(RIG.current_loop.position_load_inertia)   # the link rig.yaml designs c(s) for
ROLLOFF = RIG.current_loop.position_rolloff


def _margins(L, w_lo: float, w_hi: float) -> tuple[float, float]:
    """(crossover rad/s, phase margin deg) of an open loop L(w) -> complex."""
    w_gc = optimize.brentq(lambda w: abs(L(w)) - 1.0, w_lo, w_hi, xtol=1e-10)
    return w_gc, 180.0 + np.degrees(np.angle(L(w_gc)))


@pytest.mark.parametrize("rolloff", [0.0, ROLLOFF])
@pytest.mark.parametrize("load", [(0.0,) * 4, LOAD], ids=["drive", "arm"])
@pytest.mark.parametrize(("bandwidth", "pm"), [(62.8, 60.0), (20.0, 45.0), (150.0, 70.0)])
@pytest.mark.parametrize("joint", [0, 1])
def test_design_loop_has_the_requested_crossover_and_margin(joint: int, bandwidth: float,
                                                            pm: float,
                                                            load: tuple[float, ...],
                                                            rolloff: float) -> None:
    """L = c g_T g_zoh / s crosses 0 dB at position_bandwidth with the phase margin asked,
    g_T of the design model (the drive, or the drive carrying rig.yaml's link), with and
    without the roll-off."""
    loop = CurrentLoop(RIG.drives, CurrentLoopParams.from_rig(
        RIG, position_bandwidth=bandwidth, position_phase_margin_deg=pm,
        position_load_inertia=load, position_rolloff=rolloff), t_s=RIG.t_s)
    m = loop.position.design_models[joint]
    assert m.j_n == pytest.approx(loop.models[joint].j_n + load[joint] / m.eta**2)
    L_tf = (loop.transfer_functions(joint)["c"] * m.g_T() * m.g_zoh()
            / TransferFunction([1.0, 0.0], [1.0]))

    def L(w: float) -> complex:
        return complex(L_tf.freqresp(np.array([w]))[0])

    w_gc, margin = _margins(L, bandwidth / 10, bandwidth * 10)
    assert w_gc == pytest.approx(bandwidth, rel=1e-6)
    assert margin == pytest.approx(pm, abs=1e-6)
    d = loop.designs[joint]
    assert d.tau_1 == pytest.approx(m.tau_A)


@pytest.mark.parametrize("design", ["paper", "arm"])
@pytest.mark.parametrize("joint", [0, 1])
def test_discrete_loop_on_the_true_drive_keeps_crossover_and_margin(joint: int,
                                                                    design: str) -> None:
    """With the ZOH-exact full drive (test plant) carrying the design's link inertia and
    the Tustin c(z) actually run, the crossover is within 5 % and the phase margin within
    5 deg of the design (the current loop's lag, ~0.6 ms, which the design neglects,
    costs ~4 deg at rig.yaml's 130 rad/s)."""
    loop = CurrentLoop(RIG.drives, CurrentLoopParams.from_rig(RIG, design=design), t_s=RIG.t_s)
    d = RIG.drives[joint]
    link = LOAD[joint] if design == "arm" else 0.0
    A, B_i, _ = continuous_model(d, link_inertia=link)
    C = np.zeros((1, 5))
    C[0, 4] = 1.0  # motor angle theta_m
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B_i[:, None], C, np.zeros((1, 1))), RIG.t_s)
    num, den = signal.ss2tf(Ad, Bd, Cd, Dd)
    P = TransferFunction(np.ravel(num), den, RIG.t_s)
    c = loop.discrete_filters(joint)["c"]
    hk = loop.models[joint].sltc_gain

    def L(w: float) -> complex:
        return complex(hk * c.freqresp(np.array([w]))[0] * P.freqresp(np.array([w]))[0])

    bw = loop.params.position_bandwidth
    w_gc, margin = _margins(L, bw / 5, bw * 5)
    assert w_gc == pytest.approx(bw, rel=0.05)
    assert margin == pytest.approx(loop.params.position_phase_margin_deg, abs=5.0)


def test_impossible_designs_are_refused() -> None:
    """A margin >= 90 deg or one that the sample-and-hold leaves no room for raises."""
    m = CurrentLoop(RIG.drives, CurrentLoopParams.from_rig(RIG), t_s=RIG.t_s).models[0]
    with pytest.raises(ControlError, match="phase"):
        design_lead(m, bandwidth=62.8, phase_margin_deg=95.0)
    with pytest.raises(ControlError, match="sample-and-hold"):
        design_lead(m, bandwidth=2500.0, phase_margin_deg=89.0)
    with pytest.raises(ControlError, match="position_bandwidth"):
        design_lead(m, bandwidth=-1.0, phase_margin_deg=60.0)


def _count_step(rolloff: float) -> tuple[float, float]:
    """(largest per-tick change of q1's i_r, V, after a one-count step of its motor
    encoder; the gain of c(z) at the Nyquist rate, V per count) with rig.yaml's design."""
    loop = CurrentLoop(RIG.drives, CurrentLoopParams.from_rig(RIG, position_rolloff=rolloff),
                       t_s=RIG.t_s)
    count = 2 * np.pi / (RIG.joints.encoder_lines[0] * RIG.joints.encoder_quadrature)
    c, hk = loop.discrete_filters(0)["c"], loop.models[0].sltc_gain
    b, a = c.z_inverse_coefficients()
    i_r = hk * signal.lfilter(b, a, np.full(50, count))
    nyquist = hk * count * abs(complex(c.freqresp(np.array([np.pi / RIG.t_s]))[0]))
    return float(np.max(np.abs(np.diff(np.r_[0.0, i_r])))), nyquist


def test_the_rolloff_tames_the_encoder_count_step() -> None:
    """rig.yaml's c(s) (drive + link) is a filtered PD: without the roll-off one motor count
    on q1 moves i_r by ~0.9 V at once and a count toggling at the Nyquist rate by ~1 V;
    with position_rolloff the step is under half a volt and the toggle passes not at all
    (Tustin's zero at z = -1).  The margin is kept (the design test above)."""
    plain, plain_nyq = _count_step(0.0)
    tamed, tamed_nyq = _count_step(ROLLOFF)
    assert plain > 0.8 and plain_nyq > 0.9, (plain, plain_nyq)
    assert tamed < 0.45 and tamed_nyq < 1e-6, (tamed, tamed_nyq)


def test_a_rolloff_at_or_under_the_crossover_is_refused() -> None:
    with pytest.raises(ControlError, match="position_rolloff"):
        CurrentLoopParams.from_rig(RIG, position_rolloff=100.0).validate_for(RIG.t_s)
    with pytest.raises(ControlError, match="position_rolloff"):
        CurrentLoopParams.from_rig(RIG, position_rolloff=-1.0)
    with pytest.raises(ControlError, match="Nyquist"):
        CurrentLoopParams.from_rig(RIG, position_rolloff=4000.0).validate_for(RIG.t_s)


def test_the_load_inertia_is_the_largest_diagonal_of_the_mass_matrix() -> None:
    """rig.yaml's position_load_inertia is, to 3 %, the largest M(q)_jj over Table C4's
    joint ranges (20000 uniform samples; it must not be below it, else some pose would get
    a c(s) with too little gain for the link it carries)."""
    model = ExoModel(RIG)
    rng = np.random.default_rng(0)
    qs = model.q_min + (model.q_max - model.q_min) * rng.random((20000, 4))
    largest = np.max([np.diag(model.mass_matrix(q)) for q in qs], axis=0)
    np.testing.assert_allclose(LOAD, largest, rtol=0.03)
    assert np.all(np.asarray(LOAD) >= 0.99 * largest)


def test_a_load_inertia_per_drive_is_required() -> None:
    with pytest.raises(ControlError, match="one per drive"):
        CurrentLoop(RIG.drives, CurrentLoopParams.from_rig(RIG, position_load_inertia=(1.0,)),
                    t_s=RIG.t_s)
    with pytest.raises(ControlError, match=">= 0"):
        CurrentLoopParams.from_rig(RIG, position_load_inertia=(1.0, -1.0, 0.0, 0.0))
    with pytest.raises(ControlError, match="one number per drive"):
        CurrentLoopParams.from_rig(RIG, position_load_inertia=1.0)
