"""The drive supervisor: the last line between the control law and the motors.

Every i_r (V, the current reference of the CCDC drives, Sec. 4.3 / Fig. 6) passes here:

1. a non-finite i_r trips `non_finite_command` and writes zeros;
2. |i_r| is saturated at v_c_max (10 V, the converters' analog input range, Sec. 7) and
   the saturation duty (the fraction of commands clipped, per joint) is counted;
3. a command watchdog: once armed by the first accepted command after an enable, a raw
   sample that arrives more than `watchdog_periods` periods after the sample the last
   accepted command answered trips `watchdog` - zero commands, drives disabled.
4. soft walls (command side): within `soft_wall` rad of either end of a joint's Table C4
   range the part of i_r that drives the joint further towards that end is scaled down
   linearly, to zero at the end (`soft_wall_limit`); i_r away from the end passes.  The
   wall only takes the drive's own push away: gravity or the human can still move the
   joint to the end, where the joint_range check below makes a protective stop.  The
   fraction of commands the wall changed is counted per joint (`soft_wall_duty`).

Every raw sample runs the sample checks (`SAMPLE_CHECKS`, each one a named function):
non-finite q/dq/tau_L, joint range (Table C4, plus a margin: the protective stop at the
range end), joint velocity (joints.dq_max) and joint torque (the rated torque).  The
node's raw-signal checks (`ChannelMonitor`: non-finite, out-of-range and frozen analog
channels; the node's own encoder and stamp checks) come in as `raw_cause`; the names
are `RAW_CHECKS`.  An emergency stop (topic, service or the backend's hardware line)
and protective stops from other nodes (named trips, e.g. a support force over its
ISO/TS 15066 limit) trip too.

Modules by role: `params` (SupervisorParams), `checks` (the sample checks, RAW_CHECKS,
OPERATOR_ACTION), `command_limits` (saturation, soft walls), `channels` (ChannelMonitor:
frozen and out-of-range analog channels), `recovery` (the limits of a recovery enable
for a joint just outside its range), `machine` (the Supervisor state machine: latching,
watchdog, enable).  The watchdog counts raw samples, not seconds: in lockstep the
samples come in sim time and in free-running at t_s, so N periods mean the same in both,
and a paused simulation does not trip it.  (The drive node adds a wall-clock backstop
for a sample that waits for its command, which is what a dead controller looks like in
lockstep.)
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
