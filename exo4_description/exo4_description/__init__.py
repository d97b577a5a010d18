"""exo4_description: the rig as data (config/rig.yaml, URDF) and as a pinocchio model."""

from .config import (
    N_JOINTS,
    DriveParams,
    JointParams,
    LinkInertia,
    RigConfig,
    SupportParams,
    load_rig,
)
from .errors import ConfigError, Exo4Error, InputError
from .model import ExoModel, SupportKinematics
from .urdf import BASE_FRAME, LOWER_ARM_FRAME, UPPER_ARM_FRAME, build_urdf

__all__ = [
    "N_JOINTS", "DriveParams", "JointParams", "LinkInertia", "RigConfig", "SupportParams",
    "load_rig", "ConfigError", "Exo4Error", "InputError", "ExoModel", "SupportKinematics",
    "BASE_FRAME", "LOWER_ARM_FRAME", "UPPER_ARM_FRAME", "build_urdf",
]
