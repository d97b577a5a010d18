"""The coupling trials: how the human (or the KUKA robot) moves the contacts (Sections 5, 7).

Roles: `motions` (prescribed contact motions), `trial` (the frozen `Trial`),
`factories` (the paper's trials and start poses), `ik` (`track_ik`).
"""

from .factories import (
    KUKA_START_ANGLE,
    START_POSES,
    STEP_AMPLITUDE,
    STEP_RISE,
    idle_trial,
    kuka_trial,
    start_pose,
    step_trial,
    step_trials,
    task_circle_trial,
)
from .ik import track_ik
from .motions import CircleMotion, ContactMotion, HumanJointMotion, SmoothStep, StillContacts
from .trial import Trial

__all__ = [
    "ContactMotion", "SmoothStep", "HumanJointMotion", "CircleMotion", "StillContacts",
    "Trial", "step_trial", "step_trials", "kuka_trial", "task_circle_trial", "idle_trial",
    "track_ik", "STEP_AMPLITUDE", "STEP_RISE", "KUKA_START_ANGLE", "START_POSES", "start_pose",
]
