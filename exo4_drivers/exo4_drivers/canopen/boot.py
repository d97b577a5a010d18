"""Boot of one CANopen device: NMT reset communication, boot-up, SDO configuration, PDO
mapping written and read back; nothing is sent to a torque input before it passes.

Drive-side protection written here (CiA 301 / CiA 402, standard objects):
0x1006 communication cycle period (t_s in us), 0x1016:1 consumer heartbeat time (the
master's heartbeat: the drive reacts when the host loop stops), 0x1017 producer
heartbeat, RPDO 0x1400:05 event timer = RPDO deadline monitoring (CiA 301 4.2: a drive
whose RPDO stops coming signals 0x8250 "RPDO timeout"), 0x6007 abort connection option
code (what it does on either: 2 = disable voltage), 0x605E fault reaction option code.
EPOS4-class drives also have vendor sync-loss checks; they are not used here (see the
drive's firmware manual).
"""

from __future__ import annotations

import struct
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import canopen
from canopen.sdo.exceptions import SdoError

from ..errors import BackendError
from .config import ObjectRef

__all__ = ["BootError", "PdoLayout", "DeviceSetup", "boot_device", "read_back_map",
           "struct_code"]

PDO_NOT_VALID = 1 << 31


class BootError(BackendError):
    """A device did not boot or its configuration did not verify; `trip` names why."""

    def __init__(self, trip: str, message: str) -> None:
        super().__init__(f"{trip}: {message}")
        self.trip = trip


_FMT = {(8, True): "b", (8, False): "B", (16, True): "h", (16, False): "H",
        (32, True): "i", (32, False): "I"}
_SIGNED = {canopen.objectdictionary.INTEGER8, canopen.objectdictionary.INTEGER16,
           canopen.objectdictionary.INTEGER32}


@dataclass(frozen=True)
class PdoLayout:
    """A verified PDO's COB-ID and a struct codec for its mapped objects."""

    cob_id: int
    objects: tuple[ObjectRef, ...]
    fmt: str            # struct format, little-endian
    size: int           # bytes

    def pack(self, *values: int) -> bytes:
        return struct.pack(self.fmt, *values)

    def unpack(self, data: bytes) -> tuple[int, ...]:
        return struct.unpack(self.fmt, data)


@dataclass(frozen=True)
class DeviceSetup:
    """What to write into one device: SDO values, then PDO maps (num -> objects)."""

    label: str                                   # "drive q3 (node 3 on can1)"
    device_type: int                             # expected 0x1000 low 16 bits (402 / 401)
    sdo: tuple[tuple[ObjectRef, int], ...]
    tpdo: dict[int, tuple[ObjectRef, ...]]
    rpdo: dict[int, tuple[ObjectRef, ...]]
    rpdo_deadline_ms: int                        # 0x1400+n:05, 0 = off
    statusword: ObjectRef | None = None          # read at the end (a drive in fault)


def struct_code(od: Any) -> str:
    """The little-endian struct code of a mapped integer object (its bits and sign)."""
    return _FMT[(len(od), od.data_type in _SIGNED)]


def _layout(pdo_map: Any, node: Any, refs: tuple[ObjectRef, ...]) -> PdoLayout:
    fmt = "<"
    for r in refs:
        od = node.object_dictionary[r.index]
        if not isinstance(od, canopen.objectdictionary.ODVariable):
            od = od[r.subindex]
        fmt += struct_code(od)
    return PdoLayout(cob_id=int(pdo_map.cob_id), objects=refs, fmt=fmt,
                     size=struct.calcsize(fmt))


def _sdo_var(node: Any, ref: ObjectRef) -> Any:
    """The SDO variable of `ref` (a sub-object of a record/array, or a plain variable)."""
    var = node.sdo[ref.index]
    if ref.subindex or not isinstance(node.object_dictionary[ref.index],
                                      canopen.objectdictionary.ODVariable):
        var = var[ref.subindex]
    return var


def read_back_map(pdo_map: Any) -> tuple[int, int, tuple[ObjectRef, ...]]:
    """(COB-ID with flags, transmission type, mapped objects) as read by SDO now."""
    cob = int(pdo_map.com_record[1].raw)
    trans = int(pdo_map.com_record[2].raw)
    n = int(pdo_map.map_array[0].raw)
    objs = []
    for sub in range(1, n + 1):
        v = int(pdo_map.map_array[sub].raw)
        objs.append(ObjectRef(v >> 16, (v >> 8) & 0xFF))
    return cob, trans, tuple(objs)


def _reset_and_wait_for_bootup(node: Any, timeout: float) -> bool:
    """NMT reset communication, then True once the node's boot-up frame arrived.

    The listener is subscribed before the command goes out: a device that answers at
    once (python-canopen's wait_for_bootup only listens from its call on) is not missed.
    """
    booted = threading.Event()
    cob_id = 0x700 + int(node.id)

    def on_frame(can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) >= 1 and data[0] & 0x7F == 0:
            booted.set()

    node.network.subscribe(cob_id, on_frame)
    try:
        node.nmt.send_command(0x82)
        return booted.wait(timeout)
    finally:
        node.network.unsubscribe(cob_id, on_frame)


def boot_device(node: Any, setup: DeviceSetup, *, boot_timeout: float,
                log: Callable[[str], None]) -> tuple[dict[int, PdoLayout], dict[int, PdoLayout],
                                                     int]:
    """Boot and configure `node` (a python-canopen RemoteNode on a connected network).

    Returns (tpdo layouts, rpdo layouts, statusword or -1).  Raises BootError naming the
    step and the device.  The device stays PRE-OPERATIONAL (the caller starts all
    devices together once every one verified).
    """
    label = setup.label
    if not _reset_and_wait_for_bootup(node, boot_timeout):
        raise BootError("can_boot_timeout", f"{label} sent no boot-up frame within "
                        f"{boot_timeout:g} s of NMT reset communication (power, wiring, "
                        f"node ID, bit rate?)")
    try:
        dtype = int(node.sdo[0x1000].raw)
        if dtype & 0xFFFF != setup.device_type:
            raise BootError("can_wrong_device", f"{label}: device type 0x{dtype:08X} is not "
                            f"a CiA {setup.device_type} device")
        for ref, value in setup.sdo:
            _sdo_var(node, ref).raw = value
        tl: dict[int, PdoLayout] = {}
        rl: dict[int, PdoLayout] = {}
        for maps, spec, out, base in ((node.tpdo, setup.tpdo, tl, 0x180),
                                      (node.rpdo, setup.rpdo, rl, 0x200)):
            for num, refs in spec.items():
                m = maps[num]
                m.clear()
                for r in refs:
                    m.add_variable(r.index, r.subindex)
                m.cob_id = base + 0x100 * (num - 1) + node.id
                m.trans_type = 1          # synchronous, every SYNC
                m.enabled = True
                if base == 0x200 and setup.rpdo_deadline_ms:
                    m.event_timer = setup.rpdo_deadline_ms
                m.save()
                out[num] = _layout(m, node, refs)
        # Read everything back by SDO and compare with what was written.
        for maps, spec, base, kind in ((node.tpdo, setup.tpdo, 0x180, "TPDO"),
                                       (node.rpdo, setup.rpdo, 0x200, "RPDO")):
            for num, refs in spec.items():
                cob, trans, objs = read_back_map(maps[num])
                want_cob = base + 0x100 * (num - 1) + node.id
                if objs != refs or (cob & 0x7FF) != want_cob or cob & PDO_NOT_VALID or \
                        trans != 1:
                    raise BootError("can_pdo_mapping", f"{label}: {kind}{num} reads back "
                                    f"COB-ID 0x{cob:X}, type {trans}, objects "
                                    f"{[str(o) for o in objs]}; wrote COB-ID 0x{want_cob:X}, "
                                    f"type 1, objects {[str(o) for o in refs]}")
                if kind == "RPDO" and setup.rpdo_deadline_ms:
                    got = int(maps[num].com_record[5].raw)
                    if got != setup.rpdo_deadline_ms:
                        raise BootError("can_pdo_mapping", f"{label}: RPDO{num} deadline "
                                        f"reads back {got} ms, wrote "
                                        f"{setup.rpdo_deadline_ms} ms")
        for ref, value in setup.sdo:
            var = _sdo_var(node, ref)
            if int(var.raw) != value:
                raise BootError("can_config_readback", f"{label}: {ref} reads back "
                                f"{int(var.raw)}, wrote {value}")
        status = -1 if setup.statusword is None else int(
            node.sdo[setup.statusword.index].raw)
    except SdoError as exc:
        raise BootError("can_sdo", f"{label}: SDO failed during configuration: {exc}") from None
    log(f"canopen: {label} booted and verified")
    return tl, rl, status
