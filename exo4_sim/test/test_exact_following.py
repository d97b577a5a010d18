"""The exact-following demand (exo4_sim.exact_following), Fig. 10's physical bound."""

from __future__ import annotations

import numpy as np
import pytest
from exo4_sim.errors import SimError
from exo4_sim.exact_following import exact_following_torque
from exo4_sim.trials import kuka_trial, start_pose, step_trial
from testkit.rig import RIG

from exo4_description import ExoModel


@pytest.mark.parametrize("joint", [None, 0, 2])
def test_the_work_done_equals_the_change_of_potential_energy(
        model: ExoModel, joint: int | None) -> None:
    """Along a step that starts and ends at rest, int tau^T dq dt = V(q_end) - V(q_start)
    (work-energy; the kinetic energy is zero at both ends): an invariant the inverse
    dynamics must meet, checked with the trapezoid rule at 0.1 ms to 1e-4 of the work's
    scale."""
    trial = step_trial(joint, model=model, t_step=0.1, duration=0.7)
    t = np.arange(0.0, 0.7, 1e-4)
    tau = exact_following_torque(trial, model, t)
    dq = np.array([trial.motion.joints(float(tk))[1] for tk in t])  # type: ignore[union-attr]
    power = np.sum(tau * dq, axis=1)
    work = float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t)))
    q0 = trial.q_start
    q1 = trial.motion.joints(0.7)[0]                                  # type: ignore[union-attr]
    dV = model.potential_energy(q1) - model.potential_energy(q0)
    scale = float(np.sum(np.abs(power[1:]) * np.diff(t)))
    assert work == pytest.approx(dV, abs=1e-4 * scale)


def test_q1_needs_more_than_its_rating_for_the_papers_step_at_mid_range(model: ExoModel) -> None:
    """20 deg of all four joints, 0.4 s Hann rise, mid-range: q1 peaks at 21.3 Nm (issue
    24's independent inverse-dynamics model gives 21.3 Nm), over its rated 18 Nm; from
    q2 = 245 deg, or with a 0.8 s rise, it stays under it."""
    t = np.arange(0.0, 1.5, 1e-3)
    peak = {}
    for name, kw in (("mid", {}), ("q2_245", {"q_start": start_pose(model, "q2_245")}),
                     ("slow", {"rise": 0.8})):
        trial = step_trial(None, model=model, t_step=0.2, duration=1.5, **kw)  # type: ignore[arg-type]
        peak[name] = np.abs(exact_following_torque(trial, model, t)).max(axis=0)
    assert peak["mid"][0] == pytest.approx(21.3, abs=0.05)
    assert peak["mid"][0] > RIG.joints.tau_rated[0]
    assert peak["q2_245"][0] < RIG.joints.tau_rated[0]
    assert peak["slow"][0] < RIG.joints.tau_rated[0]


def test_a_trial_without_joint_motion_is_refused(model: ExoModel) -> None:
    """The KUKA trial moves the contact in task space, not by joint angles."""
    with pytest.raises(SimError, match="joint angles"):
        exact_following_torque(kuka_trial(model=model), model, np.zeros(1))
