"""Layer 1 companions of the fault-injection suite (issue 6), no ROS: the cores the
graph's nodes run, composed in one process with the plant exactly as the graph does
(exo4_sim Plant -> exo4_drivers conversions and supervisor -> Planner, CurrentLoop).

- re-enable after a stop: with the nodes' reset on the enable edge
  (`CurrentLoop.reset(q, tau_hold=g(q))`, `Planner.reset(q, dq)`) the first command does
  not jump to the value the loop wound up to while its commands were not applied,
  without it it does (ros2_control #674) - so the check can fail;
- the same re-enable carries the arm's weight from its first command, and after a short
  stop the command stays near its value before it; a reset from the measured tau_L
  alone (no tau_hold) does neither, so both checks can fail;
- non-finite or stale inputs never give a non-finite output of either core.

Saturation without wind-up is the cores' own test (exo4_control/test/test_ctl_dob.py,
test_feedback_form_does_not_wind_up_in_saturation: the DOB is fed the applied,
saturated torque).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from exo4_description.model import ExoModel
from exo4_sim.experiments.driver_chain import DriverChain
from exo4_sim.plant_node import make_trial
from exo4_sim.supports import SupportSpring
from numpy.typing import NDArray
from testkit.rig import RIG

from exo4_control import (
    CurrentLoop,
    CurrentLoopParams,
    Planner,
    PlannerParams,
    support_deflection,
)
from exo4_sim import Plant, PlantPerturbation

PRE, STOP, POST = 150, 200, 5      # ticks before, during and after the stop
DI_R_MAX = 1.0                     # V, as test_faults_graph: no step above 10 % of 10 V
M_VD = 0.5                         # kg, as test_faults_graph: rig.yaml's m_vd

Vec = NDArray[np.float64]


def stop_and_re_enable(*, reset: bool, hold: bool = True, stop: int = STOP,
                       post: int = POST, restart_time: float = RIG.planner.restart_time,
                       soft: bool = True) -> dict[str, Vec]:
    """step_q1 trial at rest, drives stopped for `stop` ticks (the controllers keep
    running on the measured state, their commands are not applied, as in the graph),
    then enabled again with or without the nodes' reset; hold: the reset passes the
    model's gravity torque as tau_hold, as the nodes do; restart_time: the planner's
    (rig.yaml's, as the nodes pass it); soft: the re-enable's reset is a soft start, as
    the nodes' every reset after their first."""
    model = ExoModel(RIG)
    plant = Plant(RIG, trial=make_trial("step_q1", model=model),
                  perturbation=PlantPerturbation.default(), seed=0, noise=True)
    params = dataclasses.replace(PlannerParams.from_rig(RIG), m_vd=np.full(3, M_VD),
                                 b_vd=np.full(3, 40.0 * M_VD))
    planner = Planner(ExoModel(RIG), params, t_s=RIG.t_s, restart_time=restart_time,
                      soft_start_mass=RIG.planner.soft_start_mass,
                      soft_start_time=RIG.planner.soft_start_time)
    loop = CurrentLoop(RIG.drives, CurrentLoopParams.from_rig(RIG), t_s=RIG.t_s,
                       soft_start_time=RIG.planner.soft_start_time)
    chain = DriverChain(RIG)
    raw = plant.reset(hold=True)
    q_r = np.zeros(4)
    cmds, taus = [], []
    for k in range(PRE + stop + post):
        s = chain.sense(raw.t, raw.encoder_counts, raw.torque_v, raw.support_v)
        if k == 0 or (reset and k == PRE + stop):
            # The nodes' every reset after the first is a soft start.
            planner.reset(s.q, s.dq, soft=soft and k > 0)
            loop.reset(s.q, model.gravity_torque(s.q) if hold else None, soft=soft and k > 0)
            q_r = s.q.copy()
        i_r = loop.step(s.tau_L, s.dq, q_r, s.q)
        q_r = planner.step(s.q, s.dq, s.f_e_ua, s.f_e_la).q_r
        stopped = PRE <= k < PRE + stop
        plant.drive_enabled = not stopped
        cmds.append(i_r.copy())
        taus.append(s.tau_L.copy())
        raw = plant.step(np.zeros(4) if stopped else np.clip(i_r, -10.0, 10.0))
    c = np.array(cmds)
    return {"before": c[PRE - 1], "wound": c[PRE + stop - 1], "first": c[PRE + stop],
            "after": c[PRE + stop:], "tau_after": np.array(taus)[PRE + stop:]}


@pytest.fixture(scope="module")
def with_reset() -> dict[str, Vec]:
    return stop_and_re_enable(reset=True)


def test_reset_on_re_enable_prevents_the_wound_up_jump(with_reset: dict[str, Vec]) -> None:
    """The first command after the re-enable is, per joint, no larger than the command
    before the stop + DI_R_MAX; without the reset it is the wound-up value, which is not
    (so this check detects ros2_control #674)."""
    bound = np.abs(with_reset["before"]) + DI_R_MAX
    assert np.all(np.abs(with_reset["first"]) <= bound), (with_reset["first"], bound)
    assert np.all(np.abs(np.diff(with_reset["after"], axis=0)) <= DI_R_MAX)
    without = stop_and_re_enable(reset=False)
    assert np.any(np.abs(without["first"]) > bound), (without["first"], bound)
    assert np.any(np.abs(without["first"] - without["before"]) > 2.0)


def test_re_enable_carries_the_load_the_drives_carried(with_reset: dict[str, Vec]) -> None:
    """The first command after the re-enable is within 20 % of the command before the
    stop on the gravity-loaded joint q2 (the arm at rest both times).  Started from the
    measured tau_L alone, which with the drives off no longer holds the weight (~3 Nm
    against ~23 Nm held on q2), it is not (measured: -0.27 V against 3.05 V)."""
    before, first = with_reset["before"][1], with_reset["first"][1]
    assert abs(first - before) <= 0.2 * abs(before), (first, before)
    without = stop_and_re_enable(reset=True, hold=False)
    assert abs(without["first"][1] - before) > 0.2 * abs(before), (without["first"], before)


def test_short_stop_re_enable_stays_near_the_held_command() -> None:
    """A stop of SHORT ticks (the arm barely moves: < 0.1 deg), then 100 ms running: every
    command stays within DI_R_MAX of the command before the stop.  Without tau_hold the
    arm's weight is picked up by the position error and the DLTC's feedback, and the
    commands overshoot (measured: q1 1.74 V against 0.48 V before the stop, q2 4.04 V
    against 3.05 V; with the paper's design q2 reached 7.8 V)."""
    short, window = 10, 100
    held = stop_and_re_enable(reset=True, stop=short, post=window)
    bound = np.abs(held["before"]) + DI_R_MAX
    assert np.all(np.abs(held["after"]) <= bound), (np.abs(held["after"]).max(axis=0), bound)
    plain = stop_and_re_enable(reset=True, hold=False, stop=short, post=window)
    assert np.any(np.abs(plain["after"]) > bound), (np.abs(plain["after"]).max(axis=0), bound)


def test_a_falling_arm_is_taken_again_under_the_joint_torque_limit() -> None:
    """A stop of 20 ticks (the arm falls ~0.6 deg), then 300 ms running: q2's sensed load
    torque stays under drive_io's joint_torque limit (40 Nm) with the nodes' restart
    (the soft start of rig.yaml planner.soft_start_*, and the planner's restart fade);
    with a plain reset (no soft start, restart_time = 0) the impedance's damping and a
    stiff c(s) brake the falling arm at once and it does not (measured: 29.5 Nm against
    47 Nm)."""
    limit = RIG.joints.tau_rated[1]
    faded = stop_and_re_enable(reset=True, stop=20, post=300)
    peak = float(np.abs(faded["tau_after"][:, 1]).max())
    at_once = stop_and_re_enable(reset=True, stop=20, post=300, restart_time=0.0, soft=False)
    peak_at_once = float(np.abs(at_once["tau_after"][:, 1]).max())
    print(f"q2 load torque after the re-enable: {peak:.1f} Nm with the soft start and the "
          f"restart fade, {peak_at_once:.1f} Nm with a plain reset (limit {limit:g} Nm)")
    assert peak < limit < peak_at_once


def test_non_finite_inputs_never_give_non_finite_outputs() -> None:
    """Random NaN/inf patterns in every input of both cores (seeded, 300 ticks each):
    i_r and q_r, dq_r, ddq_r stay finite; the planner flags its ticks invalid."""
    rng = np.random.default_rng(66)
    model = ExoModel(RIG)
    q0 = model.mid_range()
    loop = CurrentLoop(RIG.drives, CurrentLoopParams.from_rig(RIG), t_s=RIG.t_s)
    planner = Planner(ExoModel(RIG), PlannerParams.from_rig(RIG), t_s=RIG.t_s)
    loop.reset(q0)
    planner.reset(q0, np.zeros(4))
    bad_values = (math.nan, math.inf, -math.inf)
    invalid = 0
    for k in range(300):
        q = q0 + 1e-3 * rng.standard_normal(4)
        dq, tau = 1e-2 * rng.standard_normal(4), rng.standard_normal(4)
        f_ua, f_la = rng.standard_normal(3), rng.standard_normal(3)
        q_r = q0.copy()
        arrays = (q, dq, tau, f_ua, f_la, q_r)
        if k % 3:
            target = arrays[rng.integers(len(arrays))]
            target[rng.integers(target.size)] = bad_values[rng.integers(3)]
        i_r = loop.step(tau, dq, q_r, q)
        assert np.all(np.isfinite(i_r)), (k, i_r)
        out = planner.step(q, dq, f_ua, f_la)
        for name in ("q_r", "dq_r", "ddq_r"):
            assert np.all(np.isfinite(getattr(out, name))), (k, name)
        invalid += not out.valid
    assert invalid > 0


def test_the_planner_inverts_the_plants_support_springs() -> None:
    """The planner's eq. (22) with rig.yaml's stop inverts the plant's lower-arm support
    (exo4_sim SupportSpring, the force sensor in series with the stop): x_hat_h_la is
    the contact to 1e-9 m for deflections inside the travel and up to 5 mm into the stop."""
    spring = SupportSpring.from_params(RIG.lower_arm)
    params = PlannerParams.from_rig(RIG)
    model = ExoModel(RIG)
    rng = np.random.default_rng(16)
    for delta in rng.uniform(-1.5 * RIG.lower_arm.travel, 1.5 * RIG.lower_arm.travel,
                             (200, 3)):
        f = spring.force(delta)
        got = support_deflection(f, params.k_hat_s_la, travel=params.travel_la,
                                 k_stop=params.k_stop_la)
        np.testing.assert_allclose(got, delta, rtol=0, atol=1e-9)
    q = model.mid_range()
    kin = model.kinematics(q)
    delta = np.array([0.013, -0.002, -0.011])
    planner = Planner(model, params, t_s=RIG.t_s)
    planner.reset(q, np.zeros(4))
    out = planner.step(q, np.zeros(4), np.zeros(3), spring.force(delta))
    np.testing.assert_allclose(out.x_hat_h_la, kin.x_la - kin.R_la @ delta, atol=1e-9)
