"""exo4_control: the control laws of Fig. 4 as pure numpy cores (no rclpy here).

- `Planner` (planner.py): impedance of the lower-arm support with null-space force
  control of the upper-arm support, eqs. (3)-(8), (19)-(24), integrated to q_r.
- `CurrentLoop` (current_loop.py): per-joint DOB-based DLTC, eqs. (10)-(18), (25).
- Building blocks: `DriveModel` (App. C), `FilterBank`, `TransferFunction`, the DLTC,
  DOB, lead controller, human-position estimate, impedance law and null space.

The ROS nodes (`*_node.py`) wrap these cores; the plant simulator must not import them.
"""

from .current_loop import CurrentLoop
from .dltc import DynamicLoadTorqueCompensator, n_dc_f, q_dc
from .dob import DisturbanceObserver, q_o
from .drive_model import DriveModel
from .errors import ControlError, ControlInputError, ParameterError
from .filterbank import FilterBank
from .human_estimate import HumanMotionFilter, human_position_estimate, support_deflection
from .impedance import desired_position, min_joint_bandwidth, reference_task_acceleration
from .nullspace import (
    TaskResolution,
    damped_inverse,
    null_space_acceleration,
    null_space_torque,
    resolve,
    resolve_acceleration,
)
from .params import MODES, CurrentLoopParams, PlannerParams, blend
from .planner import Planner, PlannerOutput
from .position_control import LeadDesign, PositionController, design_lead
from .transfer_function import TransferFunction

__all__ = [
    "CurrentLoop", "CurrentLoopParams", "MODES", "Planner", "PlannerOutput", "PlannerParams",
    "blend", "DriveModel", "FilterBank", "TransferFunction", "DynamicLoadTorqueCompensator",
    "n_dc_f", "q_dc", "DisturbanceObserver", "q_o", "LeadDesign", "PositionController",
    "design_lead", "HumanMotionFilter", "human_position_estimate", "support_deflection",
    "desired_position",
    "reference_task_acceleration", "min_joint_bandwidth", "TaskResolution", "damped_inverse",
    "null_space_acceleration",
    "null_space_torque", "resolve", "resolve_acceleration", "ControlError", "ControlInputError",
    "ParameterError",
]
