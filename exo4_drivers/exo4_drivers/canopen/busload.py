"""Bus-load budget of the configured PDO set, with worst-case bit stuffing.

A classic CAN frame with an 11-bit identifier and n data bytes has 44 + 8n bits from SOF
to the end of EOF plus 3 bits of intermission; of these, the 34 + 8n bits from SOF to the
end of the CRC are subject to stuffing, at worst one stuff bit per 4 bits after the first
(Davis, Burns, Bril, Lukkien 2007): floor((34 + 8n - 1) / 4).  So 55 bits for a SYNC, 95
for 4 data bytes, 135 for 8.  Periodic traffic is budgeted per control period; the
heartbeats are averaged over their period; EMCY and SDO are events and not budgeted (they
take the headroom the limit leaves).
"""

from __future__ import annotations

from dataclasses import dataclass

from .config import CanopenConfig, CanopenConfigError

__all__ = ["frame_bits", "BusLoad", "bus_loads", "check_bus_load", "BusLoadError"]

HEARTBEAT_BYTES = 1
DRIVE_RPDO_BYTES = 4     # controlword (16) + target torque (16)
DRIVE_TPDO_BYTES = 8     # statusword (16) + position actual (32) + torque-sensor input (16)
ANALOG_TPDO_BYTES = (8, 4)   # six 16-bit inputs: 4 + 2


class BusLoadError(CanopenConfigError):
    """The configured PDO set exceeds the bus-load limit on a bus."""


def frame_bits(n_bytes: int) -> int:
    """Worst-case bits on the wire of a standard (11-bit ID) data frame with n bytes."""
    if not 0 <= n_bytes <= 8:
        raise ValueError(f"a classic CAN frame carries 0..8 bytes, got {n_bytes}")
    return 8 * n_bytes + 47 + (34 + 8 * n_bytes - 1) // 4


@dataclass(frozen=True)
class BusLoad:
    """One bus's budget: bits per control period and the fraction of its capacity."""

    bus: str
    bitrate: int
    bits_per_period: float
    capacity_bits: float
    frames: tuple[tuple[str, int], ...]     # (what, bits) per period, heartbeats averaged

    @property
    def load(self) -> float:
        return self.bits_per_period / self.capacity_bits

    def describe(self) -> str:
        return (f"bus {self.bus}: {self.bits_per_period:.1f} bits per period of "
                f"{self.capacity_bits:.0f} at {self.bitrate} bit/s = {100 * self.load:.1f} %")


def bus_loads(cfg: CanopenConfig, t_s: float) -> tuple[BusLoad, ...]:
    """The worst-case load of each configured bus at control period t_s (s)."""
    out = []
    for bus in cfg.buses:
        frames: list[tuple[str, int]] = [("SYNC", frame_bits(0))]
        hb = frame_bits(HEARTBEAT_BYTES)
        heart = hb * t_s / cfg.master_heartbeat_period
        devices = 0
        for d in cfg.drives:
            if d.bus == bus.name:
                frames += [(f"RPDO {d.joint}", frame_bits(DRIVE_RPDO_BYTES)),
                           (f"TPDO {d.joint}", frame_bits(DRIVE_TPDO_BYTES))]
                devices += 1
        if cfg.analog.bus == bus.name:
            frames += [(f"TPDO{i + 1} analog", frame_bits(n))
                       for i, n in enumerate(ANALOG_TPDO_BYTES)]
            devices += 1
        heart += devices * hb * t_s / cfg.timing.device_heartbeat_period
        bits = sum(b for _, b in frames) + heart
        out.append(BusLoad(bus=bus.name, bitrate=bus.bitrate, bits_per_period=bits,
                           capacity_bits=bus.bitrate * t_s,
                           frames=tuple(frames) + (("heartbeats (average)", round(heart)),)))
    return tuple(out)


def check_bus_load(cfg: CanopenConfig, t_s: float) -> tuple[BusLoad, ...]:
    """bus_loads, raising BusLoadError for the first bus above cfg.max_bus_load."""
    loads = bus_loads(cfg, t_s)
    for b in loads:
        if b.load > cfg.max_bus_load:
            raise BusLoadError(
                f"{cfg.path}: {b.describe()} (worst-case bit stuffing) exceeds the "
                f"{100 * cfg.max_bus_load:.0f} % limit at t_s = {t_s:g} s; move devices to "
                f"a second bus or lower the rate")
    return loads
