"""Named trips: why the drives were stopped, with the value that caused it.

A trip is latched by the supervisor (exo4_drivers.supervisor) until an explicit
re-enable.  Each name is a constant here so diagnostics, the protective_stop topic and
the tests agree on the spelling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from exo4_description.controller import REFERENCE_STALE  # the hosted law's own stop

from .errors import DriversConfigError

__all__ = ["Trip", "WATCHDOG", "NON_FINITE_COMMAND", "EMERGENCY_STOP", "PROTECTIVE_STOP",
           "NON_FINITE_SENSOR", "JOINT_RANGE", "JOINT_VELOCITY", "JOINT_TORQUE",
           "SENSOR_STALE", "SENSOR_FROZEN", "SENSOR_OUT_OF_RANGE", "ENCODER_INVALID",
           "UPPER_ARM_FORCE", "LOWER_ARM_FORCE", "CAN_EMCY", "CAN_HEARTBEAT_LOST",
           "CAN_NMT_STATE", "CAN_PDO_MALFORMED", "CAN_ERROR_PASSIVE", "CAN_BUS_OFF",
           "CAN_SEND_FAILED", "DRIVE_FAULT", "CONTROLLER_FAULT", "CONTROLLER_OVERRUN",
           "REFERENCE_STALE",
           "parse_protective_stop"]

WATCHDOG = "watchdog"                      # no fresh finite i_r within N periods
NON_FINITE_COMMAND = "non_finite_command"  # NaN/inf in i_r
EMERGENCY_STOP = "emergency_stop"          # e-stop topic, service or hardware line
PROTECTIVE_STOP = "protective_stop"        # a named trip from another node
NON_FINITE_SENSOR = "non_finite_sensor"    # NaN/inf in q, dq or tau_L
JOINT_RANGE = "joint_range"                # q outside the Table C4 range (+ margin)
JOINT_VELOCITY = "joint_velocity"          # |dq| above dq_max
JOINT_TORQUE = "joint_torque"              # |tau_L| above the trip torque
SENSOR_STALE = "sensor_stale"              # no raw sample for sample_timeout (wall clock), a
                                           # stamp that does not advance, or forces lagging
                                           # behind joint_states
SENSOR_FROZEN = "sensor_frozen"            # an analog channel bit-identical for N samples
                                           # while the other channels change
SENSOR_OUT_OF_RANGE = "sensor_out_of_range"  # an analog channel at/beyond its input range
ENCODER_INVALID = "encoder_invalid"        # encoder counts that are not integers
UPPER_ARM_FORCE = "upper_arm_force"        # |f_ua| above its ISO/TS 15066 limit
LOWER_ARM_FORCE = "lower_arm_force"        # |f_la| above its ISO/TS 15066 limit
# CANopen backend (exo4_drivers.canopen); a missing TPDO is sensor_stale.
CAN_EMCY = "can_emcy"                      # an EMCY frame from a drive or the I/O module
CAN_HEARTBEAT_LOST = "can_heartbeat_lost"  # a device silent longer than its heartbeat timeout
CAN_NMT_STATE = "can_nmt_state"            # a device left OPERATIONAL (e.g. it rebooted)
CAN_PDO_MALFORMED = "can_pdo_malformed"    # a TPDO whose length is not its verified mapping's
CAN_ERROR_PASSIVE = "can_error_passive"    # a CAN controller went error passive
CAN_BUS_OFF = "can_bus_off"                # bus-off, or the bus stopped receiving
CAN_SEND_FAILED = "can_send_failed"        # a frame could not be sent
DRIVE_FAULT = "drive_fault"                # a CiA 402 drive in FAULT (statusword)
CONTROLLER_FAULT = "controller_fault"      # the in-thread control law raised
CONTROLLER_OVERRUN = "controller_overrun"  # the in-thread law held the command too long


@dataclass(frozen=True)
class Trip:
    """One trip: `name`, the offending `value` (in `unit`), the joint/axis if any.

    `sample` is the index of the raw sample at which it happened (-1 if none).
    """

    name: str
    value: float
    unit: str = ""
    index: int = -1          # joint (0..3) or support axis (0..2), -1 = not per joint
    sample: int = -1
    detail: str = ""

    def __post_init__(self) -> None:
        if not self.name or any(c.isspace() for c in self.name):
            raise DriversConfigError(f"Trip: a name without spaces expected, got {self.name!r}")

    def describe(self) -> str:
        """One line for logs, diagnostics and the protective_stop topic."""
        where = f" joint/axis {self.index}" if self.index >= 0 else ""
        value = f"{self.value:.6g}" if math.isfinite(self.value) else str(self.value)
        unit = f" {self.unit}" if self.unit else ""
        text = f"{self.name}: {value}{unit}{where}"
        return f"{text} ({self.detail})" if self.detail else text


def parse_protective_stop(text: str) -> tuple[str, str]:
    """(name, rest) of a protective_stop message "name: value unit ..." (name alone is ok)."""
    name, _, rest = text.strip().partition(":")
    name = name.strip() or PROTECTIVE_STOP
    return ("".join(c if not c.isspace() else "_" for c in name), rest.strip())
