"""The simulated CAN rig built from the drivers' canopen configuration.

This is where exo4_drivers' configuration meets exo4_sim's devices (the devices
themselves take plain specs): the same canopen.yaml, the same EDS files, its buses moved
to python-can's in-process `virtual` interface.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Sequence
from dataclasses import replace

from exo4_drivers.canopen.config import CanopenConfig

from ..plant import Plant
from .devices import AnalogSpec, DriveSpec, SimRig

__all__ = ["virtual_config", "sim_rig_for"]

_count = itertools.count()


def virtual_config(cfg: CanopenConfig, *, tag: str | None = None,
                   sdo_timeout: float = 5.0, boot_timeout: float = 10.0) -> CanopenConfig:
    """cfg on python-can virtual channels unique to this process and call.

    The SDO and boot-up timeouts are raised to at least these: the simulated devices
    answer from a thread of this process, which a loaded machine may not run for longer
    than a real device's 0.3 s.
    """
    tag = tag if tag is not None else f"{os.getpid()}_{next(_count)}"
    timing = replace(cfg.timing, sdo_timeout=max(cfg.timing.sdo_timeout, sdo_timeout),
                     boot_timeout=max(cfg.timing.boot_timeout, boot_timeout))
    return replace(cfg.with_buses(tuple(replace(b, interface="virtual",
                                                channel=f"exo4_{b.name}_{tag}")
                                        for b in cfg.buses)), timing=timing)


def sim_rig_for(cfg: CanopenConfig, plant: Plant, *, never_boot: Sequence[int] = (),
                fault_at_start: Sequence[int] = ()) -> SimRig:
    """The simulated devices of `cfg` (its buses must be virtual) around `plant`."""
    o = cfg.drive_objects["torque_sensor"]
    drives = [DriveSpec(d.node_id, d.bus, cfg.drive_eds, i, d.target_torque_per_volt,
                        d.sensor_volts_per_count, (o.index, o.subindex))
              for i, d in enumerate(cfg.drives)]
    a = cfg.analog
    return SimRig(plant, buses={b.name: b.channel for b in cfg.buses}, drives=drives,
                  analog=AnalogSpec(a.node_id, a.bus, a.eds, a.inputs, a.volts_per_count),
                  master_node_id=cfg.master_node_id, t_s=plant.t_s, never_boot=never_boot,
                  fault_at_start=fault_at_start)
