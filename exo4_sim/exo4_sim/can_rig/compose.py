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


def virtual_config(cfg: CanopenConfig, *, tag: str | None = None) -> CanopenConfig:
    """cfg on python-can virtual channels unique to this process and call."""
    tag = tag if tag is not None else f"{os.getpid()}_{next(_count)}"
    return cfg.with_buses(tuple(replace(b, interface="virtual", channel=f"exo4_{b.name}_{tag}")
                                for b in cfg.buses))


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
