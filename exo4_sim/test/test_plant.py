"""The assembled plant: energy, determinism, consistency of its outputs, convergence."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from exo4_description.errors import InputError
from exo4_description.model import ExoModel
from exo4_sim.errors import SimError
from exo4_sim.human import HumanImpedance
from exo4_sim.perturbation import PlantPerturbation
from exo4_sim.plant import Plant, PlantTruth, RawSensors
from exo4_sim.trials import idle_trial, kuka_trial, step_trial
from testkit.rig import RIG

MODEL = ExoModel(RIG)
Q0 = MODEL.mid_range()
NOMINAL = PlantPerturbation.nominal()
SWING = Q0 + np.radians([20.0, -20.0, 25.0, -30.0])   # a non-equilibrium pose


def _energies(plant: Plant, periods: int) -> np.ndarray:
    out = np.empty((periods, 3))
    for k in range(periods):
        plant.step(np.zeros(4))
        e = plant.energy()
        out[k] = (e.kinetic, e.gravity, e.springs)
    return out


def test_unforced_frictionless_plant_conserves_energy():
    """Drives off, no friction, nothing attached: kinetic (with J_refl) + potential is constant.

    Tolerance: semi-implicit Euler at h = 0.25 ms keeps the total within 0.5 % of the
    largest kinetic energy over 3 s of large swings (measured ~0.25 %, halving with h).
    """
    plant = Plant(trial=idle_trial(model=MODEL), perturbation=NOMINAL, friction=False,
                  drive_enabled=False, joint_stops=False)
    plant.reset(SWING)
    e0 = plant.energy().total
    E = _energies(plant, 3000)
    total = E.sum(axis=1)
    assert E[:, 0].max() > 10.0, "the test must actually swing the arm"
    assert np.abs(total - e0).max() < 5e-3 * E[:, 0].max()


def test_springs_are_conservative_too_with_anisotropic_stiffness_and_hard_stops():
    """Supports attached to still contacts; gravity pulls the arm through the travel.

    With the exact force application (supports.reaction) the spring and stop energy is
    part of a conserved total, for unequal k_s per axis as well: the energy error is
    the integrator's, so it halves with h (a non-conservative map would leave an
    h-independent error).  At h = 62.5 us it is < 1 % of the peak kinetic energy.
    """
    trial = idle_trial(model=MODEL, attach_ua=True, attach_la=True)
    errors = {}
    for n in (8, 16):
        plant = Plant(trial=trial, perturbation=NOMINAL, friction=False, drive_enabled=False,
                      joint_stops=False, k_s_la=[400.0, 1245.0, 800.0],
                      k_s_ua=[1245.0, 600.0, 900.0], substeps=n)
        plant.reset(Q0 + np.radians([1.0, -1.0, 1.5, 2.0]))
        e0 = plant.energy()
        assert e0.springs > 0.5, "the start must load the springs"
        total, kinetic, deflection = [], [], []
        for _ in range(1000):
            s = plant.step(np.zeros(4))
            e = plant.energy()
            total.append(e.total)
            kinetic.append(e.kinetic)
            deflection.append(max(np.abs(s.truth.delta_la).max(), np.abs(s.truth.delta_ua).max()))
        assert max(deflection) > RIG.lower_arm.travel + 5e-3, "the run must hit the hard stops"
        errors[n] = np.abs(np.array(total) - e0.total).max() / max(kinetic)
    assert errors[16] < 0.01
    assert 1.6 < errors[8] / errors[16] < 2.5


def test_friction_dissipates_monotonically():
    """With friction (and the drives' zero-current loop) the energy only decreases."""
    plant = Plant(trial=idle_trial(model=MODEL), perturbation=NOMINAL, joint_stops=False)
    plant.reset(SWING)
    e0 = plant.energy().total
    total = _energies(plant, 2000).sum(axis=1)
    assert np.all(np.diff(total) <= 1e-9)
    assert e0 - total[-1] > 10.0


def _scripted_run(plant: Plant, periods: int, seed: int) -> list[RawSensors]:
    rng = np.random.default_rng(seed)
    commands = rng.uniform(-2.0, 2.0, (periods, 4))
    return [plant.step(c) for c in commands]


def _assert_runs_equal(a: list[RawSensors], b: list[RawSensors]) -> None:
    for x, y in zip(a, b, strict=True):
        assert x.t == y.t
        np.testing.assert_array_equal(x.encoder_counts, y.encoder_counts)
        np.testing.assert_array_equal(x.torque_v, y.torque_v)
        np.testing.assert_array_equal(x.support_v, y.support_v)
        for f in dataclasses.fields(PlantTruth):
            np.testing.assert_array_equal(getattr(x.truth, f.name), getattr(y.truth, f.name))


def test_same_seed_is_bit_identical_and_different_seeds_differ():
    """Noise on: equal seeds give identical runs (also after reset), other seeds do not."""
    trial = step_trial(2, model=MODEL)
    a = Plant(trial=trial, seed=5, noise=True)
    b = Plant(trial=trial, seed=5, noise=True)
    c = Plant(trial=trial, seed=6, noise=True)
    run_a, run_b, run_c = (_scripted_run(p, 300, 1) for p in (a, b, c))
    _assert_runs_equal(run_a, run_b)
    a.reset()
    _assert_runs_equal(run_a, _scripted_run(a, 300, 1))
    assert not np.array_equal(run_a[-1].torque_v, run_c[-1].torque_v)
    assert not np.array_equal(run_a[10].support_v, run_c[10].support_v)
    # The truth is noise-free: the seed does not change the physics.
    np.testing.assert_array_equal(run_a[-1].truth.q, run_c[-1].truth.q)


def test_snapshot_and_restore_replay_exactly():
    """restore(snapshot) continues bit-identically, noise generator included."""
    plant = Plant(trial=kuka_trial(model=MODEL), seed=2, noise=True)
    _scripted_run(plant, 100, 3)
    snap = plant.snapshot()
    first = _scripted_run(plant, 100, 4)
    plant.restore(snap)
    _assert_runs_equal(first, _scripted_run(plant, 100, 4))


def test_gravity_compensating_current_holds_the_arm():
    """i_r = h_c g(q0) / (eta k_t): the arm stays put and tau_L reads g(q)."""
    plant = Plant(trial=idle_trial(model=MODEL), perturbation=NOMINAL)
    d = plant.drives
    g0 = plant.body.gravity(Q0)
    i_r = d.h_c * g0 / (d.eta * d.k_t)
    for _ in range(1000):
        s = plant.step(i_r)
    assert np.abs(s.truth.q - Q0).max() < 2e-4
    assert np.abs(s.truth.dq).max() < 1e-4
    np.testing.assert_allclose(s.truth.tau_L, plant.body.gravity(s.truth.q), atol=2e-3)
    np.testing.assert_allclose(s.truth.i_a, i_r / d.h_c, atol=1e-6)
    # Without the current the same arm falls.
    plant.reset()
    for _ in range(300):
        s = plant.step(np.zeros(4))
    assert np.abs(s.truth.q - Q0).max() > 0.05


def test_reset_with_hold_starts_in_static_equilibrium():
    """reset(hold=True) + holding_command(): the arm does not move at all (deflected too)."""
    trial = idle_trial(model=MODEL, attach_ua=True, attach_la=True)
    plant = Plant(trial=trial)
    q_off = Q0 + np.radians([0.2, -0.3, 0.2, 0.4])       # supports loaded a little
    s = plant.reset(q_off, hold=True)
    i_r = plant.holding_command()
    assert np.abs(s.truth.f_e_la).max() > 0.5
    np.testing.assert_allclose(s.truth.i_a, i_r / plant.drives.h_c)
    np.testing.assert_allclose(s.truth.ddq, 0.0, atol=1e-9)
    for _ in range(200):
        s = plant.step(i_r)
    np.testing.assert_allclose(s.truth.q, q_off, atol=1e-10)
    np.testing.assert_allclose(s.truth.tau_L, plant.body.gravity(q_off) + s.truth.tau_h,
                               atol=1e-8)
    # Without hold the same start sags.
    plant.reset(q_off)
    for _ in range(20):
        s = plant.step(i_r)
    assert np.abs(s.truth.q - q_off).max() > 2e-5


def test_outputs_are_consistent_with_eq_2_and_the_sensors():
    """tau_L = M ddq + C dq + g + tau_h (true rig); the raw signals encode the truth."""
    trial = idle_trial(model=MODEL, attach_ua=True, attach_la=True)
    plant = Plant(trial=trial)                               # default (perturbed) plant
    true_model = ExoModel(plant.rig)
    d = plant.drives
    rng = np.random.default_rng(9)
    s = plant.sample()
    loaded = 0.0
    for k in range(700):
        # Gravity compensation (true rig) plus random commands: the supports work, the
        # analog channels stay inside their +/-10 V.
        i_r = d.h_c * plant.body.gravity(s.truth.q) / (d.eta * d.k_t) + rng.uniform(-1.0, 1.0, 4)
        s = plant.step(i_r)
        loaded = max(loaded, float(np.abs(s.truth.f_e_la).max()))
        if k % 50 == 0:
            tr = s.truth
            rhs = true_model.inverse_dynamics(tr.q, tr.dq, tr.ddq) + tr.tau_h
            np.testing.assert_allclose(tr.tau_L, rhs, atol=1e-9)
            np.testing.assert_array_equal(s.encoder_counts, plant.sensors.encoder_counts(tr.q))
            ts = plant.rig.torque_sensors
            np.testing.assert_allclose(ts.gain * (s.torque_v - ts.offset), tr.tau_L, atol=1e-9)
            for tag, sl, sup in (("ua", slice(0, 3), plant.rig.upper_arm),
                                 ("la", slice(3, 6), plant.rig.lower_arm)):
                np.testing.assert_allclose(sup.force_gain * (s.support_v[sl] - sup.force_offset),
                                           getattr(tr, f"f_e_{tag}"), atol=1e-9)
            np.testing.assert_allclose(tr.f_la, true_model.kinematics(tr.q).R_la @ tr.f_e_la,
                                       atol=1e-12)
            assert s.t == pytest.approx((k + 1) * RIG.t_s, abs=1e-12)
    assert loaded > 0.3, "the run must load the supports"


def _oracle_run(substeps: int, periods: int = 1200) -> tuple[np.ndarray, np.ndarray]:
    """A 5 deg all-joint step followed by an ideal computed-torque loop on the truth."""
    trial = step_trial(None, model=MODEL, amplitude=np.radians(5.0))
    plant = Plant(trial=trial, perturbation=NOMINAL, substeps=substeps)
    d = plant.drives
    s = plant.reset()
    Q, F = np.empty((periods, 4)), np.empty((periods, 6))
    for k in range(periods):
        tr = s.truth
        q_r, dq_r, ddq_r = trial.motion.joints(tr.t)
        tau = (plant.body.mass_matrix(tr.q) @ ddq_r + plant.body.gravity(tr.q)
               + 400.0 * (q_r - tr.q) + 40.0 * (dq_r - tr.dq) + d.f_v * dq_r)
        s = plant.step(d.h_c * tau / (d.eta * d.k_t))
        Q[k], F[k] = s.truth.q, np.r_[s.truth.f_e_ua, s.truth.f_e_la]
    return Q, F


def test_halving_the_sub_step_converges():
    """Halving h = 0.25 ms changes q by < 5e-5 rad and the forces by < 2 % of their peak.

    The differences also shrink by about half with each halving: the integrator is
    first order (semi-implicit Euler) and converging.
    """
    runs = {n: _oracle_run(n) for n in (2, 4, 8)}
    dq_24 = np.abs(runs[2][0] - runs[4][0]).max()
    dq_48 = np.abs(runs[4][0] - runs[8][0]).max()
    df_48 = np.abs(runs[4][1] - runs[8][1]).max()
    peak = np.abs(runs[8][1]).max()
    assert peak > 1.0, "the trial must load the supports"
    assert dq_48 < 5e-5
    assert df_48 < 0.02 * peak
    assert 1.5 < dq_24 / dq_48 < 3.0


def test_stiffness_override_and_command_saturation():
    """k_s_la replaces rig.yaml's stiffness; i_r beyond 10 V is clipped in the truth."""
    plant = Plant(trial=kuka_trial(model=MODEL), perturbation=NOMINAL, k_s_la=312.0)
    np.testing.assert_array_equal(plant.spring_la.k_s, [312.0] * 3)
    np.testing.assert_array_equal(plant.spring_ua.k_s, RIG.upper_arm.k_s)
    s = plant.step(np.array([20.0, -20.0, 5.0, 0.0]))
    np.testing.assert_array_equal(s.truth.i_r, [10.0, -10.0, 5.0, 0.0])
    perturbed = Plant(trial=kuka_trial(model=MODEL), k_s_la=312.0,
                      perturbation=PlantPerturbation(k_s_la=np.full(3, 0.1)))
    np.testing.assert_allclose(perturbed.spring_la.k_s, 343.2)
    # A run-time change acts on the very next sample.
    plant.reset(Q0 + np.radians([0.0, 0.0, 0.0, 0.3]))
    f_before = plant.sample().truth.f_e_la
    plant.set_stiffness(k_s_la=624.0)
    np.testing.assert_allclose(plant.sample().truth.f_e_la, 2.0 * f_before, rtol=1e-12)
    perturbed.set_stiffness(k_s_la=[100.0, 200.0, 300.0])
    np.testing.assert_allclose(perturbed.spring_la.k_s, [110.0, 220.0, 330.0])


def test_disabled_drives_carry_no_current():
    """drive_enabled = False: i_a stays zero whatever i_r; the arm falls."""
    plant = Plant(trial=idle_trial(model=MODEL), perturbation=NOMINAL)
    plant.drive_enabled = False
    for _ in range(200):
        s = plant.step(np.full(4, 5.0))
    np.testing.assert_array_equal(s.truth.i_a, np.zeros(4))
    assert not s.truth.drive_enabled
    assert np.abs(s.truth.q - Q0).max() > 0.01


def test_unattached_supports_read_offset_only_and_nan_contacts():
    """KUKA trial: the upper-arm support is free (zero force, NaN contact)."""
    plant = Plant(trial=kuka_trial(model=MODEL), perturbation=NOMINAL)
    s = plant.step(np.zeros(4))
    assert np.all(np.isnan(s.truth.x_h_ua)) and np.all(s.truth.f_e_ua == 0)
    np.testing.assert_allclose(s.support_v[:3], RIG.upper_arm.force_offset)


def test_compliant_human_yields_to_the_support_force():
    """HumanImpedance: the contact settles where its spring balances the support force."""
    trial = idle_trial(model=MODEL, attach_la=True)
    stiff = Plant(trial=trial, perturbation=NOMINAL)
    soft = Plant(trial=trial, perturbation=NOMINAL, human=HumanImpedance())
    d = soft.drives
    q_off = Q0 + np.radians([0.0, 1.0, 0.0, 1.0])
    i_r = d.h_c * soft.body.gravity(q_off) / (d.eta * d.k_t)
    results = []
    for plant in (stiff, soft):
        plant.reset(q_off)
        for _ in range(2500):
            s = plant.step(i_r)
        results.append(s.truth)
    hard, comp = results
    x_p = trial.human_positions(0.0)[1]
    np.testing.assert_allclose(hard.x_h_la, x_p)                     # stiff: did not move
    # Soft: k_h (x_p - x_h) balances the force on the human.
    np.testing.assert_allclose(HumanImpedance().k_la * (x_p - comp.x_h_la) + comp.f_la, 0.0,
                               atol=0.05)
    assert np.linalg.norm(comp.f_la) < np.linalg.norm(hard.f_la)


def test_bad_inputs_are_refused():
    """Wrong i_r shape or NaN: InputError; nonsense options: SimError."""
    plant = Plant(trial=idle_trial(model=MODEL))
    with pytest.raises(InputError):
        plant.step(np.zeros(3))
    with pytest.raises(InputError):
        plant.step(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(SimError, match="substeps"):
        Plant(trial=idle_trial(model=MODEL), substeps=0)
    with pytest.raises(SimError, match="k_s_la"):
        Plant(trial=idle_trial(model=MODEL), k_s_la=-5.0)
    with pytest.raises(SimError, match="Trial"):
        Plant(trial="kuka")  # type: ignore[arg-type]


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_divergence_is_reported_not_propagated():
    """A plant driven unstable raises SimError instead of returning NaN samples.

    A 1e9 N/m support at h = 1 ms is far beyond what the explicit spring step resolves.
    """
    trial = idle_trial(model=MODEL, attach_la=True)
    plant = Plant(trial=trial, substeps=1, joint_stops=False, k_s_la=1e9)
    plant.reset(Q0 + np.radians([0.0, 0.0, 0.0, 0.5]))
    with pytest.raises(SimError, match="diverged"):
        for _ in range(2000):
            plant.step(np.zeros(4))
