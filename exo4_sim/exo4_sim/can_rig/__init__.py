"""The simulated CANopen rig: CiA 402 / CiA 401 device simulators on python-can buses
around exo4_sim's plant (devices), the process that runs drive_io with the canopen backend
beside them on the in-process virtual bus (runner), the devices alone in a process of
their own (devices_process, `can_devices`) and the bus between two processes that needs
(udp_bus, python-can interface exo4_udp)."""

from .devices import STATUS, AnalogSpec, DriveSpec, SimAnalog, SimDrive, SimRig

__all__ = ["STATUS", "AnalogSpec", "DriveSpec", "SimAnalog", "SimDrive", "SimRig"]
