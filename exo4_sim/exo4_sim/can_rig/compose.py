"""The simulated CAN rig built from the drivers' canopen configuration.

This is where exo4_drivers' configuration meets exo4_sim's devices (the devices
themselves take plain specs): the same canopen.yaml, the same EDS files, its buses moved
to python-can's in-process `virtual` interface, or on exo4_udp (udp_bus) when the devices
run in a process of their own (devices_process).
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import yaml
from exo4_drivers.canopen.config import CanopenConfig, default_config_path

from ..errors import SimError
from ..plant import Plant
from .devices import AnalogSpec, DriveSpec, SimRig
from .udp_bus import INTERFACE as UDP_INTERFACE
from .udp_bus import free_ports, peer_channel

__all__ = ["virtual_config", "sim_rig_for", "write_udp_config"]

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


def write_udp_config(dest: Path, *, timing: Mapping[str, Any] | None = None,
                     master: Mapping[str, Any] | None = None) -> Path:
    """The installed canopen.yaml with every bus on exo4_udp (free localhost ports, its
    channels drive_io's ends) and the given timing / master entries, written to `dest`
    (which must not exist) for drive_io and can_devices in two processes."""
    src = default_config_path()
    raw = yaml.safe_load(src.read_text())
    ports = iter(free_ports(2 * len(raw["buses"])))
    for b in raw["buses"]:
        b["interface"] = UDP_INTERFACE
        b["channel"] = f"127.0.0.1:{next(ports)}:{next(ports)}"
    for part in ("drives", "analog_input"):
        raw[part]["eds"] = str((src.parent / raw[part]["eds"]).resolve())
    raw["master"].update(master or {})
    raw["timing"].update(timing or {})
    with open(dest, "x") as f:
        yaml.safe_dump(raw, f)
    return dest


def sim_rig_for(cfg: CanopenConfig, plant: Plant, *, never_boot: Sequence[int] = (),
                fault_at_start: Sequence[int] = ()) -> SimRig:
    """The simulated devices of the master's configuration `cfg` around `plant`.

    Its buses are all `virtual` (shared channels, one process) or all exo4_udp (the
    devices open the peer end of each channel); SimError otherwise.
    """
    o = cfg.drive_objects["torque_sensor"]
    drives = [DriveSpec(d.node_id, d.bus, cfg.drive_eds, i, d.target_torque_per_volt,
                        d.sensor_volts_per_count, (o.index, o.subindex))
              for i, d in enumerate(cfg.drives)]
    a = cfg.analog
    kinds = {b.interface for b in cfg.buses}
    if kinds == {"virtual"}:
        buses = {b.name: b.channel for b in cfg.buses}
    elif kinds == {UDP_INTERFACE}:
        buses = {b.name: peer_channel(b.channel) for b in cfg.buses}
    else:
        raise SimError(f"{cfg.path}: the simulated devices need every bus on interface "
                       f"virtual or every bus on {UDP_INTERFACE}, got {sorted(kinds)}")
    return SimRig(plant, buses=buses, interface=kinds.pop(), drives=drives,
                  analog=AnalogSpec(a.node_id, a.bus, a.eds, a.inputs, a.volts_per_count),
                  master_node_id=cfg.master_node_id, t_s=plant.t_s, never_boot=never_boot,
                  fault_at_start=fault_at_start)
