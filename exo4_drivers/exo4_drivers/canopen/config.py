"""The CANopen backend's configuration (config/canopen.yaml), loaded and checked.

Everything is checked here, before a bus is opened: the EDS files exist and parse, every
configured object is in its EDS (and PDO-mappable where it is mapped), node IDs are 1..127
and unique per bus, each device names a configured bus, scalings are finite and non-zero.
A failure raises `CanopenConfigError` with one line naming the file and the entry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from ..errors import DriversConfigError

__all__ = ["CanopenConfigError", "BusConfig", "ObjectRef", "DriveConfig", "AnalogConfig",
           "Timing", "CanopenConfig", "load_canopen_config", "default_config_path"]

N_SUPPORT_CHANNELS = 6


class CanopenConfigError(DriversConfigError):
    """canopen.yaml is malformed or names something that does not exist."""


@dataclass(frozen=True)
class ObjectRef:
    """An object dictionary entry: index, subindex."""

    index: int
    subindex: int = 0

    def __str__(self) -> str:
        return f"0x{self.index:04X}:{self.subindex:02X}"


@dataclass(frozen=True)
class BusConfig:
    """One CAN bus: python-can interface and channel, bit rate in bit/s."""

    name: str
    interface: str
    channel: str
    bitrate: int


@dataclass(frozen=True)
class DriveConfig:
    """One CiA 402 drive: its joint, bus, node ID and scalings."""

    joint: str
    bus: str
    node_id: int
    target_torque_per_volt: float     # 0x6071 units (per mille of rated torque) per V of i_r
    sensor_volts_per_count: float     # V per count of the torque-sensor analog input


@dataclass(frozen=True)
class AnalogConfig:
    """The CiA 401 analog input module of the six support force channels."""

    eds: Path
    bus: str
    node_id: int
    inputs: int                       # array index; sub 1..6 = topics.SUPPORT_CHANNELS
    volts_per_count: float


@dataclass(frozen=True)
class Timing:
    """Boot, heartbeat and timeout settings (s)."""

    boot_timeout: float
    sdo_timeout: float
    device_heartbeat_period: float
    device_heartbeat_timeout: float
    drive_heartbeat_timeout: float
    rpdo_timeout: float
    tpdo_timeout: float


@dataclass(frozen=True)
class CanopenConfig:
    """The whole backend configuration (see config/canopen.yaml)."""

    path: Path
    master_node_id: int
    master_heartbeat_period: float
    buses: tuple[BusConfig, ...]
    max_bus_load: float
    timing: Timing
    drive_eds: Path
    drive_objects: dict[str, ObjectRef]
    abort_connection_option: int
    fault_reaction_option: int
    drives: tuple[DriveConfig, ...]
    analog: AnalogConfig

    def bus(self, name: str) -> BusConfig:
        for b in self.buses:
            if b.name == name:
                return b
        raise CanopenConfigError(f"{self.path}: no bus named {name!r}")

    def with_buses(self, buses: tuple[BusConfig, ...]) -> CanopenConfig:
        """The same configuration on other buses (same names), e.g. python-can's virtual."""
        from dataclasses import replace
        if sorted(b.name for b in buses) != sorted(b.name for b in self.buses):
            raise CanopenConfigError(f"with_buses: expected buses {[b.name for b in self.buses]}"
                                     f", got {[b.name for b in buses]}")
        return replace(self, buses=tuple(buses))


DRIVE_OBJECTS = ("controlword", "statusword", "modes_of_operation", "target_torque",
                 "position_actual", "torque_sensor", "comm_cycle_period", "consumer_heartbeat",
                 "producer_heartbeat", "abort_connection", "quick_stop_option",
                 "disable_operation_option", "fault_reaction_option")
# Mapped into the drives' PDOs (must be PDO-mappable in the EDS).
DRIVE_RPDO = ("controlword", "target_torque")
DRIVE_TPDO = ("statusword", "position_actual", "torque_sensor")


def default_config_path() -> Path:
    """config/canopen.yaml of the installed (or source) exo4_drivers."""
    here = Path(__file__).resolve().parents[2] / "config" / "canopen.yaml"
    try:
        from ament_index_python.packages import get_package_share_directory
        try:
            share = Path(get_package_share_directory("exo4_drivers")) / "config" / "canopen.yaml"
            if share.is_file():
                return share
        except Exception:  # noqa: BLE001 - not in the ament index: the source tree
            pass
    except ImportError:
        pass
    return here


def _err(path: Path, where: str, what: str) -> CanopenConfigError:
    return CanopenConfigError(f"{path}: {where}: {what}")


def _get(d: Any, key: str, path: Path, where: str) -> Any:
    if not isinstance(d, dict) or key not in d:
        raise _err(path, where, f"missing key {key!r}")
    return d[key]


def _num(d: Any, key: str, path: Path, where: str, *, lo: float = 0.0,
         hi: float = math.inf, nonzero: bool = True) -> float:
    v = _get(d, key, path, where)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or \
            not (lo <= v <= hi) or (nonzero and v == 0):
        raise _err(path, f"{where}.{key}", f"expected a finite number in [{lo:g}, {hi:g}]"
                   f"{' other than 0' if nonzero else ''}, got {v!r}")
    return float(v)


def _node_id(d: Any, path: Path, where: str) -> int:
    v = _get(d, "node_id", path, where)
    if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 127:
        raise _err(path, f"{where}.node_id", f"a CANopen node ID is 1..127, got {v!r}")
    return v


def _ref(v: Any, path: Path, where: str) -> ObjectRef:
    if isinstance(v, int) and not isinstance(v, bool):
        return ObjectRef(v, 0)
    if isinstance(v, list) and len(v) == 2 and all(isinstance(x, int) for x in v):
        return ObjectRef(v[0], v[1])
    raise _err(path, where, f"expected an index or [index, subindex], got {v!r}")


def _eds(d: Any, path: Path, where: str) -> Path:
    rel = _get(d, "eds", path, where)
    eds = (path.parent / str(rel)).resolve()
    if not eds.is_file():
        raise _err(path, f"{where}.eds", f"EDS file {eds} does not exist")
    return eds


def _check_object(od: Any, ref: ObjectRef, eds: Path, name: str, *,
                  mappable: bool = False) -> None:
    import canopen
    try:
        obj = od[ref.index]
        if not isinstance(obj, canopen.objectdictionary.ODVariable):
            obj = obj[ref.subindex]
    except KeyError:
        raise CanopenConfigError(f"{eds.name}: object {name} {ref} is not in the EDS "
                                 f"({eds})") from None
    if mappable and not obj.pdo_mappable:
        raise CanopenConfigError(f"{eds.name}: object {name} {ref} is not PDO-mappable "
                                 f"({eds})")


def _import_od(eds: Path, node_id: int) -> Any:
    import canopen
    try:
        return canopen.import_od(str(eds), node_id)
    except Exception as exc:  # noqa: BLE001 - any parse error: one line naming the file
        raise CanopenConfigError(f"{eds}: not a readable EDS file: {exc}") from None


def load_canopen_config(path: str | Path | None = None, *,
                        joint_names: tuple[str, ...] | None = None) -> CanopenConfig:
    """Load and check canopen.yaml (default: the installed one); nothing is opened."""
    p = Path(path) if path is not None else default_config_path()
    if not p.is_file():
        raise CanopenConfigError(f"{p}: CANopen configuration file does not exist")
    try:
        raw = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise CanopenConfigError(f"{p}: not valid YAML: {exc}") from None
    if not isinstance(raw, dict) or raw.get("schema_version") != 1:
        raise _err(p, "schema_version", "expected 1")
    master = _get(raw, "master", p, "top level")
    buses_raw = _get(raw, "buses", p, "top level")
    if not isinstance(buses_raw, list) or not 1 <= len(buses_raw) <= 2:
        raise _err(p, "buses", f"expected a list of 1 or 2 buses, got {buses_raw!r}")
    buses = []
    for i, b in enumerate(buses_raw):
        w = f"buses[{i}]"
        buses.append(BusConfig(name=str(_get(b, "name", p, w)),
                               interface=str(_get(b, "interface", p, w)),
                               channel=str(_get(b, "channel", p, w)),
                               bitrate=int(_num(b, "bitrate", p, w, lo=10_000, hi=1_000_000))))
    names = [b.name for b in buses]
    if len(set(names)) != len(names):
        raise _err(p, "buses", f"bus names must be unique, got {names}")
    t = _get(raw, "timing", p, "top level")
    timing = Timing(**{k: _num(t, k, p, "timing", hi=60.0) for k in Timing.__dataclass_fields__})
    mhb = _num(master, "heartbeat_period", p, "master", hi=10.0)
    if timing.drive_heartbeat_timeout <= 2 * mhb:
        raise _err(p, "timing.drive_heartbeat_timeout", f"{timing.drive_heartbeat_timeout:g} s "
                   f"must exceed 2 master heartbeat periods ({2 * mhb:g} s)")
    if timing.device_heartbeat_timeout <= 2 * timing.device_heartbeat_period:
        raise _err(p, "timing.device_heartbeat_timeout", "must exceed 2 device heartbeat "
                   "periods")
    dr = _get(raw, "drives", p, "top level")
    drive_eds = _eds(dr, p, "drives")
    objs_raw = _get(dr, "objects", p, "drives")
    objects = {name: _ref(_get(objs_raw, name, p, "drives.objects"), p, f"drives.objects.{name}")
               for name in DRIVE_OBJECTS}
    od = _import_od(drive_eds, 1)
    for name, ref in objects.items():
        _check_object(od, ref, drive_eds, name, mappable=name in DRIVE_RPDO + DRIVE_TPDO)
    joints_raw = _get(dr, "joints", p, "drives")
    if not isinstance(joints_raw, list):
        raise _err(p, "drives.joints", "expected a list")
    drives = []
    for i, j in enumerate(joints_raw):
        w = f"drives.joints[{i}]"
        bus = str(_get(j, "bus", p, w))
        if bus not in names:
            raise _err(p, f"{w}.bus", f"no bus named {bus!r} (buses: {names})")
        drives.append(DriveConfig(
            joint=str(_get(j, "joint", p, w)), bus=bus, node_id=_node_id(j, p, w),
            target_torque_per_volt=_num(j, "target_torque_per_volt", p, w, lo=1e-6, hi=1e6),
            sensor_volts_per_count=_num(j, "sensor_volts_per_count", p, w, lo=1e-9, hi=1.0)))
    if joint_names is not None and tuple(d.joint for d in drives) != tuple(joint_names):
        raise _err(p, "drives.joints", f"expected one drive per joint in the order "
                   f"{list(joint_names)}, got {[d.joint for d in drives]}")
    a = _get(raw, "analog_input", p, "top level")
    abus = str(_get(a, "bus", p, "analog_input"))
    if abus not in names:
        raise _err(p, "analog_input.bus", f"no bus named {abus!r} (buses: {names})")
    analog = AnalogConfig(eds=_eds(a, p, "analog_input"), bus=abus,
                          node_id=_node_id(a, p, "analog_input"),
                          inputs=_ref(_get(a, "inputs", p, "analog_input"), p,
                                      "analog_input.inputs").index,
                          volts_per_count=_num(a, "volts_per_count", p, "analog_input",
                                               lo=1e-9, hi=1.0))
    aod = _import_od(analog.eds, analog.node_id)
    for sub in range(1, N_SUPPORT_CHANNELS + 1):
        _check_object(aod, ObjectRef(analog.inputs, sub), analog.eds, "analog input",
                      mappable=True)
    master_id = _node_id(master, p, "master")
    seen: dict[tuple[str, int], str] = {}
    for who, bus, nid in ([(f"drive {d.joint}", d.bus, d.node_id) for d in drives]
                          + [("analog_input", analog.bus, analog.node_id)]
                          + [("master", b, master_id) for b in names]):
        if (bus, nid) in seen:
            raise _err(p, who, f"node ID {nid} on bus {bus} is also used by {seen[(bus, nid)]}")
        seen[(bus, nid)] = who
    return CanopenConfig(
        path=p, master_node_id=master_id, master_heartbeat_period=mhb, buses=tuple(buses),
        max_bus_load=_num(raw, "max_bus_load", p, "top level", hi=1.0), timing=timing,
        drive_eds=drive_eds, drive_objects=objects,
        abort_connection_option=int(_get(dr, "abort_connection_option", p, "drives")),
        fault_reaction_option=int(_get(dr, "fault_reaction_option", p, "drives")),
        drives=tuple(drives), analog=analog)
