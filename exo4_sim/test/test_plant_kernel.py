"""The plant's compiled kernel against its numpy/pinocchio reference path.

Tolerances.  The kernel computes the same quantities in the same order, but solves the
forward dynamics by CRBA + Newton-Euler + Cholesky where the reference calls
pinocchio's ABA: one step agrees to rounding (~1e-13 relative).  In open loop the
difference stays at rounding level.  In closed loop it does not: an ulp in q can move
an encoder count (floor), the drivers' velocity and the controllers then differ by a
count's worth and the two runs part tick by tick, like two seeds of the same
experiment.  So the closed-loop check compares what the experiments report - RMS
and peak force, jitter, deflection, saturation, trips - to the tolerances below, set
from the measured spread (docs/design/design-map.md, "The compiled plant").
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from exo4_description.chain import chain_kinematics, chain_views
from exo4_description.model import ExoModel
from exo4_sim.experiments.runs import RunSpec, execute
from exo4_sim.human import HumanImpedance
from exo4_sim.imperfections import Imperfections
from exo4_sim.metrics import jitter
from exo4_sim.perturbation import PlantPerturbation
from exo4_sim.plant import Plant, PlantTruth, RawSensors
from exo4_sim.plant_kernel import COMPILED, SIGNAL_ROWS, forward_dynamics, sensor_signals
from exo4_sim.sensors import ANALOG_RANGE, SensorModel
from exo4_sim.trials import idle_trial, kuka_trial, step_trial
from testkit.rig import RIG

pytestmark = pytest.mark.skipif(not COMPILED, reason="numba is not installed")

# Closed loop, relative: RMS |f_la| and its jitter, peak deflection, x_hat error.
RMS_RTOL = 0.02
JITTER_RTOL = 0.03
PEAK_RTOL = 0.05
SAT_ATOL = 0.005          # share of ticks


def _pair(trial, **kw):
    return (Plant(RIG, trial=trial, compiled=False, **kw),
            Plant(RIG, trial=trial, compiled=True, **kw))


def test_forward_dynamics_matches_pinocchio_aba(model: ExoModel):
    """ddq of the kernel's CRBA + Newton-Euler solve equals pinocchio's ABA with armature
    (random poses, rates, torques), to 1e-10 of the largest entry."""
    plant = Plant(RIG, trial=kuka_trial(model=model))
    dp, G, sc, link, const, frame_joint, work, sp, qlim = plant._kernel
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = model.mid_range() + rng.uniform(-1.0, 1.0, 4)
        dq = rng.normal(0.0, 2.0, 4)
        tau = rng.normal(0.0, 10.0, 4)
        arm = plant.J_refl + rng.uniform(0.0, 0.05, 4)
        jR, jp, fR, fp, oR, o, w, vo, x, R, J, Je, dJdq = chain_views(const, work, 4, 2)
        chain_kinematics(q, dq, jR, jp, frame_joint, fR, fp, oR, o, w, vo, x, R, J, Je, dJdq)
        ddq = np.empty(4)
        forward_dynamics(oR, o, dq, tau, arm, link[:, 0].copy(), link[:, 1:4].copy(),
                         link[:, 4:13].reshape(4, 3, 3).copy(), sc[6:9].copy(), ddq)
        ref = plant.body.forward(q, dq, tau, arm)
        np.testing.assert_allclose(ddq, ref, rtol=0, atol=1e-10 * np.abs(ref).max())


# One case of each in make test-fast, the others slow (a few s each).
@pytest.mark.parametrize("case", [pytest.param("step_trial_saturating", marks=pytest.mark.slow),
                                  pytest.param("idle_into_stops", marks=pytest.mark.slow),
                                  "kuka_noise_disable"])
def test_open_loop_periods_match_the_reference_path(model: ExoModel, case):
    """The same commands give the same truth and raw signals on both paths, period by
    period (2000 periods), through saturation, the hard stops and a drive disable."""
    full = np.array([10.0, -10.0, 10.0, -10.0])     # V, drives every joint to an end
    if case == "step_trial_saturating":
        trial = step_trial(2, model=model)
        a, b = _pair(trial, perturbation=PlantPerturbation.default(), k_s_la=3000.0)
        commands = np.random.default_rng(1).uniform(-14.0, 14.0, (2000, 4))
        commands[np.arange(2000) % 400 >= 200] = full
    elif case == "idle_into_stops":
        a, b = _pair(idle_trial(model=model))
        commands = np.tile(1.4 * full, (2000, 1))
    else:
        trial = kuka_trial(model=model)
        a, b = _pair(trial, noise=True, seed=4)
        a.reset(hold=True)
        b.reset(hold=True)
        commands = a.holding_command() + np.random.default_rng(2).normal(0.0, 1.0, (2000, 4))
    assert b.compiled and not a.compiled
    saturated = stopped = over_travel = False
    for k, cmd in enumerate(commands):
        if case == "kuka_noise_disable" and k == 1500:
            a.drive_enabled = b.drive_enabled = False
        ra, rb = a.step(cmd), b.step(cmd)
        for name in ("q", "dq", "ddq", "tau_L", "i_a", "v_c", "tau_h", "f_e_ua", "f_e_la",
                     "f_ua", "f_la", "x_ua", "x_la", "x_h_la", "delta_la"):
            x, y = getattr(ra.truth, name), getattr(rb.truth, name)
            finite = np.abs(x[np.isfinite(x)])     # NaN: a support not attached
            scale = max(1.0, float(finite.max())) if finite.size else 1.0
            np.testing.assert_allclose(y, x, rtol=0, atol=1e-8 * scale, equal_nan=True,
                                       err_msg=f"{case}: {name} at period {k}")
        np.testing.assert_allclose(rb.torque_v, ra.torque_v, rtol=0, atol=1e-8)
        np.testing.assert_allclose(rb.support_v, ra.support_v, rtol=0, atol=1e-8)
        assert np.abs(rb.encoder_counts - ra.encoder_counts).max() <= 1
        saturated |= bool(np.any(b._sat != 0))
        stopped |= bool(np.any(ra.truth.q < a.body.stops.q_min)
                        or np.any(ra.truth.q > a.body.stops.q_max))
        over_travel |= bool(np.any(np.abs(ra.truth.delta_la) > RIG.lower_arm.travel))
    # The branches each case is there to cover.
    if case == "step_trial_saturating":
        assert saturated and over_travel
    if case == "idle_into_stops":
        assert saturated and stopped
    assert isinstance(rb.truth, PlantTruth)


def test_compiled_samples_are_the_sensor_model_s_and_pass_the_checks(model: ExoModel):
    """The compiled sample encodes its own truth exactly as SensorModel does (noise and
    the sensor_drift imperfection), and its unchecked values have the
    shapes the checked constructors require, every array read-only."""
    drift = Imperfections.from_rig_yaml(("sensor_drift",))
    plant = Plant(RIG, trial=kuka_trial(model=model), noise=True, seed=3,
                  imperfections=drift)
    plant.reset(hold=True)
    assert plant.compiled and plant._drift is not None
    sm, rates = plant.sensors, plant._drift
    rng = np.random.default_rng(5)
    for _ in range(300):
        gen = copy.deepcopy(plant._rng)        # the noise this sample will draw
        raw = plant.step(plant.holding_command() + rng.normal(0.0, 0.5, 4))
        tr = raw.truth
        n = gen.standard_normal(sm.n_noise) * sm.noise_std
        want_t = sm.torque_voltage(tr.tau_L, rates[0] * raw.t + n[:4])
        want_f = sm.force_voltage(np.concatenate((tr.f_e_ua, tr.f_e_la)),
                                  rates[1] * raw.t + n[4:])
        assert raw.torque_v.tobytes() == want_t.tobytes()
        assert raw.support_v.tobytes() == want_f.tobytes()
        np.testing.assert_array_equal(raw.encoder_counts, sm.encoder_counts(tr.q))
        RawSensors(t=raw.t, encoder_counts=raw.encoder_counts.copy(),
                   torque_v=raw.torque_v.copy(), support_v=raw.support_v.copy(),
                   truth=PlantTruth(**{name: getattr(tr, name) for name in vars(tr)}))
        for value in (*vars(raw).values(), *vars(tr).values()):
            if isinstance(value, np.ndarray):
                assert not value.flags.writeable


def test_sensor_signals_is_the_sensor_model_bit_for_bit():
    """plant_kernel.sensor_signals against SensorModel: random and extreme inputs, NaN,
    with and without noise, to the last bit."""
    sm = SensorModel(RIG)
    rng = np.random.default_rng(7)
    sg = np.array([getattr(sm, name) for name in SIGNAL_ROWS])
    clipped = 0
    for k in range(200):
        q = rng.uniform(-3.0, 3.0, 4)
        tau_L = rng.normal(0.0, 10.0 ** rng.uniform(-1, 3), 4)
        f_e = rng.normal(0.0, 10.0 ** rng.uniform(-1, 4), 6)
        if k % 10 == 0:
            tau_L[k % 4], f_e[k % 6] = np.nan, np.inf
        noisy = k % 2 == 0
        noise = rng.normal(0.0, 0.05, 10)
        counts, tv, sv = np.empty(4, dtype=np.int64), np.empty(4), np.empty(6)
        sensor_signals(q, tau_L, f_e, noise if noisy else np.zeros(10), noisy, sg,
                       sm.force_gain, sm.force_offset, ANALOG_RANGE, counts, tv, sv)
        np.testing.assert_array_equal(counts, sm.encoder_counts(q))
        want_t = sm.torque_voltage(tau_L, noise[:4] if noisy else None)
        want_f = sm.force_voltage(f_e, noise[4:] if noisy else None)
        assert tv.tobytes() == want_t.tobytes() and sv.tobytes() == want_f.tobytes()
        clipped += int(np.sum(np.abs(tv) == ANALOG_RANGE) + np.sum(np.abs(sv) == ANALOG_RANGE))
    assert clipped > 50          # the analog clip is exercised, not just the linear range


def test_the_reference_path_runs_where_the_kernel_does_not_apply(model: ExoModel):
    """A compliant human or the backlash imperfection use the reference path."""
    trial = step_trial(2, model=model)
    assert not Plant(RIG, trial=trial, human=HumanImpedance()).compiled
    backlash = Imperfections.from_rig_yaml(("backlash",))
    assert not Plant(RIG, trial=trial, imperfections=backlash).compiled
    assert Plant(RIG, trial=trial).compiled
    assert not Plant(RIG, trial=trial, compiled=False).compiled


@pytest.mark.parametrize("k_s_la,m_vd", [(1245.0, 0.5),
                                         pytest.param(312.0, 1.0, marks=pytest.mark.slow)])
def test_closed_loop_kuka_summary_matches_the_reference_path(k_s_la, m_vd):
    """A KUKA trial (noise, supervisor) reports the same numbers on both plant paths,
    within the module docstring's tolerances."""
    spec = RunSpec(kind="kuka", k_s_la=k_s_la, m_vd=m_vd, noise=True, turns=0.5, ramp=0.5)
    a = execute(spec, compiled_plant=False)
    b = execute(spec, compiled_plant=True)
    sa, sb = a.summary, b.summary
    assert sa["trips"] == sb["trips"]
    assert (sa["t_disabled"] is None) == (sb["t_disabled"] is None)
    assert abs(sa["sat_fraction"] - sb["sat_fraction"]) <= SAT_ATOL
    for key in ("f_la_rms", "f_la_meas_rms", "x_hat_err_rms"):
        assert sb[key] == pytest.approx(sa[key], rel=RMS_RTOL), key
    for key in ("f_la_peak", "defl_la_peak"):
        assert sb[key] == pytest.approx(sa[key], rel=PEAK_RTOL), key
    for key in ("f_la", "f_la_meas"):
        ja = np.sqrt(np.mean(jitter(a.series[key], fs=1.0 / RIG.t_s) ** 2))
        jb = np.sqrt(np.mean(jitter(b.series[key], fs=1.0 / RIG.t_s) ** 2))
        assert jb == pytest.approx(ja, rel=JITTER_RTOL), key
