"""Plant profiles (exo4_sim.profiles) and the real-rig imperfections (exo4_sim.imperfections):
what each switch changes in the plant, checked on the plant alone (no controller)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from exo4_sim.errors import SimError
from exo4_sim.imperfections import IMPERFECTIONS, Imperfections
from exo4_sim.profiles import LINEAR_RANGE, PROFILES, linear_range, profile, rated_scaling
from testkit.rig import RIG

from exo4_description import ExoModel
from exo4_sim import Plant, PlantPerturbation, kuka_trial

MODEL = ExoModel(RIG)
TRIAL = kuka_trial(model=MODEL, t_start=5.0)     # the contact still for 5 s


def test_the_paper_profile_makes_the_section_5_assumptions() -> None:
    """rig.yaml sim_profiles.paper: pure springs, no gear loss, nominal plant, 10 V =
    rated torque, same-tick q_r, linear drives; paper_rated is the same with the 10 V
    clamp; the rig profile changes nothing."""
    paper, rig = profile("paper"), profile("rig")
    assert (paper.support_stops, paper.gear_loss, paper.perturbation) == (False, False, "nominal")
    assert paper.rated_torque_at_v_c_max and paper.reference_same_tick and paper.linear_drives
    rated = profile("paper_rated")
    assert rated == dataclasses.replace(paper, name="paper_rated", linear_drives=False)
    assert [d.v_c_max for d in rated.controller_rig(RIG).drives] == \
        [d.v_c_max for d in RIG.drives]
    assert rig.controller_rig(RIG) is RIG and rig.plant_rig(RIG) is RIG
    assert all(d.gear_efficiency == 1.0 for d in paper.plant_rig(RIG).drives)
    assert [d.gear_efficiency for d in paper.controller_rig(RIG).drives] == \
        [d.gear_efficiency for d in RIG.drives]          # the controller never used it
    assert set(PROFILES) == {"rig", "paper", "paper_rated"}
    with pytest.raises(SimError, match="profile"):
        profile("simulink")


def test_rated_scaling_puts_the_rated_torque_at_10_volts() -> None:
    """eta k_t i_s_max = tau_rated (18, 40, 40, 18 Nm: 13.9 and 8.19 A), h_c k_c kept, so
    the current loop's closed-loop time constant is unchanged."""
    scaled = rated_scaling(RIG)
    for d0, d, tau in zip(RIG.drives, scaled.drives, RIG.joints.tau_rated, strict=True):
        assert d.eta * d.k_t * d.i_s_max == pytest.approx(tau, rel=1e-12)
        assert d.h_c * d.k_c == pytest.approx(d0.h_c * d0.k_c, rel=1e-12)
        assert d.i_s_max < 15.0                          # inside the ESCON's 15 A peak
    assert [round(d.i_s_max, 2) for d in scaled.drives] == [13.86, 8.19, 8.19, 13.86]


def test_linear_drives_keep_the_dynamics_and_lift_every_limit() -> None:
    """linear_range: k_r and h_c (so the drive's transfer functions, eqs. 10-11, and the
    meaning of a volt of i_r) equal to 1e-12, the command, converter and current limits
    LINEAR_RANGE times wider; a plant driven at 30 V (three times the clamp) applies it:
    its motor current is three times that at 10 V, where the clamped drive stops at 10 V."""
    lin = linear_range(rated_scaling(RIG))
    for d0, d in zip(rated_scaling(RIG).drives, lin.drives, strict=True):
        assert d.k_r == pytest.approx(d0.k_r, rel=1e-12)
        assert d.h_c == pytest.approx(d0.h_c, rel=1e-12)
        assert d.v_c_max == pytest.approx(LINEAR_RANGE * d0.v_c_max, rel=1e-12)

    def current(rig: object, volts: float) -> float:
        plant = Plant(rig, trial=TRIAL, perturbation=PlantPerturbation.nominal())  # type: ignore[arg-type]
        plant.reset(hold=False)
        for _ in range(20):                  # 20 ms: the current loop has settled
            raw = plant.step(np.array([volts, 0.0, 0.0, 0.0]))
        return float(raw.truth.i_a[0])
    i10, i30 = current(lin, 10.0), current(lin, 30.0)
    assert i30 == pytest.approx(3.0 * i10, rel=0.05)
    clamped = rated_scaling(RIG)
    assert current(clamped, 30.0) == pytest.approx(current(clamped, 10.0), rel=1e-9)


def test_without_stops_the_support_is_a_pure_spring_past_its_travel() -> None:
    """At 15 mm of deflection (past the 10 mm travel) the rig's support adds its hard stop;
    the paper profile's spring gives k_s delta."""
    def spring(stops: bool) -> np.ndarray:
        plant = Plant(RIG, trial=TRIAL, perturbation=PlantPerturbation.nominal(),
                      support_stops=stops)
        return plant.spring_la.force(np.array([0.015, 0.0, 0.0]))
    k = RIG.lower_arm.k_s[0]
    assert spring(False)[0] == pytest.approx(k * 0.015)
    assert spring(True)[0] > 10 * k * 0.015


def _holding(imperfections: tuple[str, ...], ticks: int, **kw: object) -> list:
    plant = Plant(RIG, trial=TRIAL, perturbation=PlantPerturbation.nominal(),
                  imperfections=Imperfections.from_rig_yaml(imperfections), **kw)  # type: ignore[arg-type]
    plant.reset(hold=True)
    cmd = plant.holding_command()
    return [plant, *[plant.step(cmd) for _ in range(ticks)]]


def test_the_imperfections_are_known_and_off_by_default() -> None:
    assert set(IMPERFECTIONS) == {"gear_coulomb", "backlash", "sensor_drift",
                                  "mount_compliance", "no_quantization"}
    plant = Plant(RIG, trial=TRIAL)
    assert plant.imperfections.on == ()
    with pytest.raises(SimError, match="unknown"):
        Imperfections.from_rig_yaml(("friction",))


def test_mount_compliance_is_a_spring_in_series() -> None:
    """k = k_s k_m / (k_s + k_m) per axis (1245 N/m with 2.8e4 N/m: 1192 N/m)."""
    plant = _holding(("mount_compliance",), 0)[0]
    k_m = 2.8e4
    k = RIG.lower_arm.k_s
    np.testing.assert_allclose(plant.spring_la.k_s, k * k_m / (k + k_m))


def test_sensor_drift_is_linear_in_time_at_the_stated_rate() -> None:
    """0.05 %FS/K x 10 V x 1.7e-3 K/s = 8.5 uV/s on every channel, with a seeded sign;
    the held arm's sensor voltages move by that rate times t."""
    rate = 5.0e-4 * 10.0 * 1.7e-3
    plain = _holding((), 1000)
    drift = _holding(("sensor_drift",), 1000)
    dv_t = drift[-1].torque_v - plain[-1].torque_v
    dv_f = drift[-1].support_v - plain[-1].support_v
    t = plain[-1].t
    np.testing.assert_allclose(np.abs(dv_t), rate * t, rtol=1e-6)
    np.testing.assert_allclose(np.abs(dv_f), rate * t, rtol=1e-6)


def test_gear_coulomb_adds_a_drag_that_opposes_motion() -> None:
    """A held arm given an extra +1 Nm on q4 moves less with the 0.41 Nm drag."""
    def moved(imp: tuple[str, ...]) -> float:
        plant = _holding(imp, 0)[0]
        d = plant.drives
        cmd = plant.holding_command() + np.array([0, 0, 0, d.h_c[3] / (d.eta[3] * d.k_t[3])])
        q0 = plant.sample().truth.q[3]
        for _ in range(200):
            s = plant.step(cmd)
        return float(s.truth.q[3] - q0)
    free, drag = moved(()), moved(("gear_coulomb",))
    assert 0 < drag < 0.8 * free, (free, drag)


def test_backlash_loses_the_link_while_the_rotor_crosses_the_play() -> None:
    """q1 carries no gravity torque: a torque reversal sends its rotor across the 1 deg play
    (the encoder, on the motor, moves; the link and the shaft torque do not), and it
    lands on the other flank, after which torque reaches the link again."""
    plant = _holding(("backlash",), 0)[0]
    d = plant.drives
    base = plant.holding_command()
    one_nm = d.h_c[0] / (d.eta[0] * d.k_t[0])
    start = plant.sample()
    flank = plant._flank[0]
    push = base + np.array([-flank * one_nm, 0, 0, 0])     # pull off the resting flank
    s = plant.step(push)
    assert plant._flank[0] == 0 and s.truth.tau_L[0] == 0.0
    in_flight = 0
    while plant._flank[0] == 0 and in_flight < 500:
        s = plant.step(push)
        in_flight += 1
    assert plant._flank[0] == -flank, "the rotor never reached the other flank"
    assert 5 <= in_flight < 500                            # ms of lost torque
    play = np.radians(1.0)
    counts = (s.encoder_counts[0] - start.encoder_counts[0]) / RIG.joints.counts_per_rad[0]
    link = s.truth.q[0] - start.truth.q[0]
    assert abs(counts - link) == pytest.approx(play, abs=2e-4)   # the encoder crossed it


def test_no_quantization_makes_the_encoders_finer_on_both_sides() -> None:
    imp = Imperfections.from_rig_yaml(("no_quantization",))
    fine = imp.rig(RIG)
    np.testing.assert_allclose(fine.joints.counts_per_rad, 1024 * RIG.joints.counts_per_rad)


def test_a_paper_profile_run_is_built_with_the_paper_assumptions() -> None:
    """RunSpec(profile="paper") builds the plant and the loop of the paper profile (no run);
    the default RunSpec is the rig's; Section 5's experiments default to the paper profile,
    the others to the rig's, and --profile overrides both."""
    from exo4_sim.experiments import EXPERIMENTS, Options, RunSpec
    from exo4_sim.experiments.runs import build_loop
    loop, _, _ = build_loop(RunSpec(kind="step", profile="paper", duration=1.0, t_step=0.2))
    plant = loop.plant
    assert plant.perturbation.is_nominal() and not plant.support_stops
    assert np.all(plant.drives.loss == 0) and loop.same_tick_reference
    d = plant.drives           # 10 V asks for 10 V / h_c: the rated torque; no limit there
    v10 = np.array([dr.v_c_max for dr in RIG.drives])
    np.testing.assert_allclose(d.eta * d.k_t * v10 / d.h_c, RIG.joints.tau_rated)
    np.testing.assert_allclose(d.v_c_max, LINEAR_RANGE * v10)
    rated = build_loop(RunSpec(kind="step", profile="paper_rated", duration=1.0,
                               t_step=0.2))[0].plant.drives
    np.testing.assert_allclose(rated.eta * rated.k_t * rated.v_c_max / rated.h_c,
                               RIG.joints.tau_rated)
    loop_rig, _, _ = build_loop(RunSpec(kind="step", duration=1.0, t_step=0.2))
    assert not loop_rig.plant.perturbation.is_nominal() and loop_rig.plant.support_stops
    assert np.all(loop_rig.plant.drives.loss > 0) and not loop_rig.same_tick_reference
    for name, want in (("fig7", "paper"), ("fig11", "paper"), ("kuka", "rig"),
                       ("impedance", "rig")):
        assert {s.profile for s in EXPERIMENTS[name].specs(Options(quick=True))} == {want}
    assert {s.profile for s in EXPERIMENTS["kuka"].specs(Options(quick=True, profile="paper"))
            } == {"paper"}
