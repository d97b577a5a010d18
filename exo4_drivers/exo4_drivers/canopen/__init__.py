"""The CANopen backend of drive_io: CiA 402 drives (CST) and a CiA 401 analog module.

config (canopen.yaml, checked before a bus is opened), busload (worst-case budget), boot
(NMT, SDO configuration, PDO mapping read back), cia402 (the power state machine, one
step per period), backend (`CanopenBackend`).  See exo4_drivers/README.md.
"""

from .backend import CanopenBackend
from .boot import BootError
from .busload import BusLoad, BusLoadError, bus_loads, check_bus_load, frame_bits
from .config import CanopenConfig, CanopenConfigError, default_config_path, load_canopen_config

__all__ = ["CanopenBackend", "BootError", "BusLoad", "BusLoadError", "bus_loads",
           "check_bus_load", "frame_bits", "CanopenConfig", "CanopenConfigError",
           "default_config_path", "load_canopen_config"]
