"""The exact-following demand: the load torques of an arm that moves exactly with the human.

For a trial whose human moves by joint angles (`trials.HumanJointMotion`, the Section 5
step) and an exoskeleton aligned with the arm (q = q_h), exact following leaves the
support springs undeflected (eq. 20: f_h = 0), so eq. (2) gives the load torque at the
output shafts as the rigid-body inverse dynamics of the human's motion::

    tau_L,exact(t) = M(q_h) ddq_h + C(q_h, dq_h) dq_h + g(q_h)            (2), f_h = 0

It is the physical bound of Fig. 10: no controller that follows the human can ask less
of the joints over the step (docs/design/section5.md).
"""

from __future__ import annotations

import numpy as np
from exo4_description.model import ExoModel
from numpy.typing import NDArray

from .errors import SimError
from .trials import HumanJointMotion, Trial

__all__ = ["exact_following_torque"]

Vec = NDArray[np.float64]


def exact_following_torque(trial: Trial, model: ExoModel, t: Vec) -> Vec:
    """(N, 4) Nm, eq. (2) with f_h = 0 along the human's joint motion at the times t (N,) s.

    model: the rig's model (the nominal one: Fig. 10's arm); the trial must move the
    human by joint angles (a step trial)."""
    motion = trial.motion
    if not isinstance(motion, HumanJointMotion):
        raise SimError(f"exact_following_torque: trial {trial.name!r} does not move the human "
                       "by joint angles")
    out = np.empty((len(t), 4))
    for k, tk in enumerate(np.asarray(t, dtype=np.float64)):
        q, dq, ddq = motion.joints(float(tk))
        out[k] = model.inverse_dynamics(q, dq, ddq)
    return out
