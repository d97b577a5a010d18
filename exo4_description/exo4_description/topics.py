"""The exo4 topic and service contract: one place for names, types and meanings.

`TYPES` gives each topic's message type and `QOS` its publishers' QoS profile name
(ros.qos.CONTRACT_QOS).  Names are relative to the robot's namespace (default `/exo4`);
`/diagnostics` and `/clock` are absolute.  No rclpy here.  What each topic's fields
mean, and who publishes it: docs/design/topics.md.
"""

from __future__ import annotations

__all__ = [
    "JOINT_RAW", "SUPPORT_RAW", "DRIVE_COMMAND", "DRIVE_ENABLE", "JOINT_STATES",
    "UPPER_ARM_FORCE", "LOWER_ARM_FORCE", "JOINT_REFERENCE", "HUMAN_POSITION_ESTIMATE",
    "CURRENT_COMMAND", "TRUE_HUMAN_POSITION", "EMERGENCY_STOP", "PROTECTIVE_STOP",
    "ENABLE_INTERLOCK",
    "CLOCK", "DIAGNOSTICS", "TRIAL_DONE", "SUPPORT_CHANNELS",
    "DEFAULT_NAMESPACE", "LOOP_TOPICS", "TYPES", "QOS",
]

from collections.abc import Mapping
from types import MappingProxyType

DEFAULT_NAMESPACE = "/exo4"

JOINT_RAW = "hw/joint_raw"
SUPPORT_RAW = "hw/support_raw"
DRIVE_COMMAND = "hw/drive_command"
DRIVE_ENABLE = "hw/drive_enable"
JOINT_STATES = "joint_states"
UPPER_ARM_FORCE = "upper_arm_support/force"
LOWER_ARM_FORCE = "lower_arm_support/force"
JOINT_REFERENCE = "joint_reference"
HUMAN_POSITION_ESTIMATE = "human_position_estimate"
CURRENT_COMMAND = "current_command"
TRUE_HUMAN_POSITION = "trial/human_position"
EMERGENCY_STOP = "emergency_stop"      # std_msgs/Bool, True = stop now
PROTECTIVE_STOP = "protective_stop"    # std_msgs/String, a named trip, any node -> drive_io
ENABLE_INTERLOCK = "enable_interlock"  # std_msgs/String, why drive_io must not enable yet
CLOCK = "/clock"
DIAGNOSTICS = "/diagnostics"
TRIAL_DONE = "trial/done"              # std_msgs/Bool, latched, sim only

# Channel order of hw/support_raw: upper arm x, y, z then lower arm x, y, z.
SUPPORT_CHANNELS = ("ua_x", "ua_y", "ua_z", "la_x", "la_y", "la_z")

# What the trial recorder records by default.
LOOP_TOPICS = (JOINT_RAW, SUPPORT_RAW, DRIVE_COMMAND, JOINT_STATES, UPPER_ARM_FORCE,
               LOWER_ARM_FORCE, JOINT_REFERENCE, HUMAN_POSITION_ESTIMATE, CURRENT_COMMAND,
               TRUE_HUMAN_POSITION, DIAGNOSTICS)

# Message type of every topic of the contract.
TYPES: Mapping[str, str] = MappingProxyType({
    JOINT_RAW: "sensor_msgs/msg/JointState",
    SUPPORT_RAW: "sensor_msgs/msg/JointState",
    DRIVE_COMMAND: "sensor_msgs/msg/JointState",
    DRIVE_ENABLE: "std_msgs/msg/Bool",
    JOINT_STATES: "sensor_msgs/msg/JointState",
    UPPER_ARM_FORCE: "geometry_msgs/msg/WrenchStamped",
    LOWER_ARM_FORCE: "geometry_msgs/msg/WrenchStamped",
    JOINT_REFERENCE: "trajectory_msgs/msg/JointTrajectory",
    HUMAN_POSITION_ESTIMATE: "geometry_msgs/msg/PointStamped",
    CURRENT_COMMAND: "sensor_msgs/msg/JointState",
    TRUE_HUMAN_POSITION: "geometry_msgs/msg/PointStamped",
    EMERGENCY_STOP: "std_msgs/msg/Bool",
    PROTECTIVE_STOP: "std_msgs/msg/String",
    ENABLE_INTERLOCK: "std_msgs/msg/String",
    CLOCK: "rosgraph_msgs/msg/Clock",
    DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
    TRIAL_DONE: "std_msgs/msg/Bool",
})

# The publishers' QoS profile of each topic, by name (ros.qos.CONTRACT_QOS): "loop" =
# LOOP_QOS readers / WRITER_QOS writers, "latched", "stop_event", "clock", "diagnostics".
QOS: Mapping[str, str] = MappingProxyType({
    **{topic: "loop" for topic in TYPES},
    DRIVE_ENABLE: "latched", EMERGENCY_STOP: "latched", TRIAL_DONE: "latched",
    PROTECTIVE_STOP: "stop_event", ENABLE_INTERLOCK: "stop_event", CLOCK: "clock",
    DIAGNOSTICS: "diagnostics",
})
