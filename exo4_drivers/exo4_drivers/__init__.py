"""exo4_drivers: drive I/O (encoders, joint torque sensors, drive supervisor), the arm
supports' force sensing, and the trial recorder.

The cores imported here are pure numpy (no rclpy): `encoders`, `torque_sensing`,
`force_sensing`, `supervisor`, `trips`, `lowpass`, `backend`.  The nodes
(`drive_io_node`, `support_sensing_node`, `recorder_node`) and `topic_backend` import
rclpy and are imported on their own.
"""

from .backend import DaqBackend, HardwareBackend, RawJointSample
from .encoders import EncoderParams, JointEncoders, JointEstimate, q_from_counts
from .errors import BackendError, DriversConfigError, DriversError, SampleError
from .force_sensing import ForceCalibration, ForceSensorParams, SupportForceSensor
from .lowpass import FirstOrderLowPass
from .supervisor import SAMPLE_CHECKS, DriveState, Supervisor, SupervisorParams
from .torque_sensing import TorqueCalibration, tau_from_volts
from .trips import Trip

__all__ = [
    "DaqBackend", "HardwareBackend", "RawJointSample",
    "EncoderParams", "JointEncoders", "JointEstimate", "q_from_counts",
    "BackendError", "DriversConfigError", "DriversError", "SampleError",
    "ForceCalibration", "ForceSensorParams", "SupportForceSensor",
    "FirstOrderLowPass",
    "SAMPLE_CHECKS", "DriveState", "Supervisor", "SupervisorParams",
    "TorqueCalibration", "tau_from_volts", "Trip",
]
