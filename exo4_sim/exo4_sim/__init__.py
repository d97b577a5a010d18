"""exo4_sim: the numpy plant simulator (the "true" rig), the human arm and the trials.

The plant imports exo4_description only; it never uses exo4_control or exo4_drivers.
"""

from .drives import DriveBank
from .errors import SimError, TrialError
from .human import MAN_75KG, Anthropometry, HumanArm, HumanImpedance
from .perturbation import DRAW_BOUNDS, PlantPerturbation
from .plant import DEFAULT_SUBSTEPS, Plant, PlantEnergy, PlantState, PlantTruth, RawSensors
from .rigid_body import ArmDynamics, JointStops, SupportFrames
from .sensors import ANALOG_RANGE, SensorModel
from .supports import SupportSpring, reaction
from .trials import (
    KUKA_START_ANGLE,
    STEP_AMPLITUDE,
    STEP_RISE,
    CircleMotion,
    ContactMotion,
    HumanJointMotion,
    SmoothStep,
    StillContacts,
    Trial,
    idle_trial,
    kuka_trial,
    step_trial,
    step_trials,
    task_circle_trial,
    track_ik,
)

__all__ = [
    "SimError", "TrialError",
    "Plant", "PlantTruth", "RawSensors", "PlantState", "PlantEnergy", "DEFAULT_SUBSTEPS",
    "PlantPerturbation", "DRAW_BOUNDS",
    "DriveBank", "ArmDynamics", "JointStops", "SupportFrames",
    "SupportSpring", "reaction", "SensorModel", "ANALOG_RANGE",
    "Anthropometry", "MAN_75KG", "HumanArm", "HumanImpedance",
    "Trial", "ContactMotion", "SmoothStep", "HumanJointMotion", "CircleMotion",
    "StillContacts", "step_trial", "step_trials", "kuka_trial", "task_circle_trial",
    "idle_trial", "track_ik", "STEP_AMPLITUDE", "STEP_RISE", "KUKA_START_ANGLE",
]
