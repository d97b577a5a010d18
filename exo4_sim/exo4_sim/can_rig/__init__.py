"""The simulated CANopen rig: CiA 402 / CiA 401 device simulators on python-can's virtual
bus around exo4_sim's plant (devices), and the process that runs drive_io with the
canopen backend beside them (runner)."""

from .devices import STATUS, AnalogSpec, DriveSpec, SimAnalog, SimDrive, SimRig

__all__ = ["STATUS", "AnalogSpec", "DriveSpec", "SimAnalog", "SimDrive", "SimRig"]
