"""The drive supervisor: the last line between the control law and the motors.

Every i_r (V) is checked for finite values, saturated at v_c_max, limited by the soft
walls at the Table C4 range ends and watched by a command watchdog counted in raw
samples; every raw sample runs the sample checks.  Roles: `params`, `checks`,
`command_limits`, `channels`, `recovery`, `machine`.  The policy: docs/design/supervisor.md.
"""

from .channels import ChannelCheckParams, ChannelMonitor
from .checks import (
    ALL_CHECKS,
    OPERATOR_ACTION,
    RAW_CHECKS,
    SAMPLE_CHECKS,
    SampleCheck,
    operator_action,
)
from .command_limits import saturate, soft_wall_limit
from .machine import DriveState, Supervisor
from .params import SupervisorParams

__all__ = ["DriveState", "SupervisorParams", "Supervisor", "SampleCheck", "SAMPLE_CHECKS",
           "RAW_CHECKS", "ALL_CHECKS", "OPERATOR_ACTION", "operator_action", "saturate",
           "soft_wall_limit", "ChannelCheckParams", "ChannelMonitor"]
