"""Simulated CiA 402 drives and a CiA 401 analog module on python-can buses.

python-canopen `LocalNode`s from the master's EDS; on every SYNC the rig applies the
RPDOs received before it, steps the `Plant` one t_s and sends the new sample's TPDOs.
One worker thread, time counted in SYNCs (deterministic).  Timing and the fault
injection hooks: docs/design/can_rig.devices.md.
"""

from __future__ import annotations

import queue
import struct
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any, NamedTuple

import can
import canopen
import numpy as np
from exo4_drivers.canopen.boot import struct_code
from numpy.typing import NDArray

from ..plant import Plant, RawSensors

__all__ = ["DriveSpec", "AnalogSpec", "Reaction", "SimDrive", "SimAnalog", "SimRig",
           "STATUS", "EMCY_RPDO_TIMEOUT", "EMCY_HEARTBEAT"]

Vec = NDArray[np.float64]

# Statusword of each state the simulated drive can be in (CiA 402 Table 30 patterns).
STATUS = {"SWITCH ON DISABLED": 0x0040, "READY TO SWITCH ON": 0x0021,
          "SWITCHED ON": 0x0023, "OPERATION ENABLED": 0x0027, "FAULT": 0x0008}
EMCY_RPDO_TIMEOUT = 0x8250       # CiA 301: RPDO timeout
EMCY_HEARTBEAT = 0x8130          # CiA 301: life guard / heartbeat error


class Reaction(NamedTuple):
    """A drive stopping on its own: why, its EMCY code, the states it went from and to,
    and when in device time (s)."""

    why: str
    emcy: int
    was: str
    state: str
    t: float
    last_rpdo_t: float        # the newest RPDO before it
    last_sync_t: float        # the newest SYNC before it


@dataclass(frozen=True)
class DriveSpec:
    """One simulated drive: node ID, bus, EDS, its joint, the master's scalings."""

    node_id: int
    bus: str
    eds: Path
    joint: int
    target_torque_per_volt: float
    sensor_volts_per_count: float
    torque_sensor: tuple[int, int]       # (index, subindex) of its analog input


@dataclass(frozen=True)
class AnalogSpec:
    """The simulated CiA 401 module."""

    node_id: int
    bus: str
    eds: Path
    inputs: int
    volts_per_count: float


def _codec(node: Any, pdo_map: Any) -> tuple[str, tuple[tuple[int, int], ...]]:
    fmt, refs = "<", []
    for var in pdo_map.map:
        od = var.od
        fmt += struct_code(od)
        refs.append((var.index, var.subindex))
    return fmt, tuple(refs)


class _Device:
    """What both device kinds share: the LocalNode, NMT, heartbeat, TPDO sending."""

    def __init__(self, rig: SimRig, node_id: int, bus: str, eds: Path) -> None:
        self.rig = rig
        self.bus = bus
        self.node: Any = canopen.LocalNode(node_id, str(eds))
        # The heartbeat is produced on the rig's SYNC-counted time, not python-can's
        # wall-clock periodic task.
        self.node._write_callbacks.remove(self.node.nmt.on_write)
        self.node.add_read_callback(self._read)
        self.nmt_state = 0
        self.values: dict[tuple[int, int], int] = {}
        self.silence_heartbeat = False
        self.drop_tpdo = 0            # cycles whose TPDOs are not sent
        self.late_tpdo = 0            # cycles whose TPDOs are sent one SYNC late
        self.short_tpdo = 0           # cycles whose first TPDO is sent one byte short
        self.wrong_mapping_readback = False
        self._late: list[tuple[int, bytes]] = []
        self._tpdo: list[tuple[int, str, tuple[tuple[int, int], ...]]] = []
        self._hb_next = 0.0

    @property
    def id(self) -> int:
        return int(self.node.id)

    def attach(self, net: canopen.Network) -> None:
        net.add_node(self.node)
        net.subscribe(0, self._on_nmt)

    def _read(self, index: int, subindex: int, od: Any) -> int | None:
        if self.wrong_mapping_readback and index == 0x1A00 and subindex == 1:
            return 0x60770010          # torque actual instead of the statusword
        return self.values.get((index, subindex))

    def _on_nmt(self, can_id: int, data: bytearray, timestamp: float) -> None:
        cmd, nid = struct.unpack_from("BB", data)
        if nid not in (0, self.id):
            return
        if cmd in (0x81, 0x82):                         # reset node / communication
            self.nmt_state = 127
            self.node.nmt._state = 127
            self.rig.send(self.bus, 0x700 + self.id, b"\x00")    # boot-up
            self.on_reset()
        elif cmd == 0x01:
            self.nmt_state = 5
            self._tpdo = []
            for pdo_map in self.node.tpdo.map.values():
                pdo_map.read()
                if pdo_map.enabled and pdo_map.map:
                    fmt, refs = _codec(self.node, pdo_map)
                    self._tpdo.append((int(pdo_map.cob_id), fmt, refs))
            self.on_operational()
        elif cmd == 0x80:
            self.nmt_state = 127
        elif cmd == 0x02:
            self.nmt_state = 4

    def on_reset(self) -> None:
        """NMT reset communication: back to the EDS defaults of the PDO setup."""

    def on_operational(self) -> None:
        """NMT start: read the RPDO mapping the master wrote."""

    def heartbeat(self, t: float, period: float) -> None:
        if period > 0 and t >= self._hb_next and self.nmt_state and not self.silence_heartbeat:
            self._hb_next = t + period
            self.rig.send(self.bus, 0x700 + self.id, bytes([self.nmt_state]))

    def send_tpdos(self) -> None:
        if self.nmt_state != 5:
            return
        late, self._late = self._late, []
        for cob, data in late:
            self.rig.send(self.bus, cob, data)
        frames = [(cob, struct.pack(fmt, *(self.values.get(r, 0) for r in refs)))
                  for cob, fmt, refs in self._tpdo]
        if self.drop_tpdo > 0:
            self.drop_tpdo -= 1
            return
        if self.late_tpdo > 0:
            self.late_tpdo -= 1
            self._late = frames
            return
        if self.short_tpdo > 0 and frames:
            self.short_tpdo -= 1
            frames[0] = (frames[0][0], frames[0][1][:-1])
        for cob, data in frames:
            self.rig.send(self.bus, cob, data)

    def emcy(self, code: int, register: int = 0x01) -> None:
        self.rig.send(self.bus, 0x80 + self.id, struct.pack("<HB5s", code, register, b""))


class SimDrive(_Device):
    """A CiA 402 drive in cyclic synchronous torque mode on one joint of the plant."""

    def __init__(self, rig: SimRig, spec: DriveSpec, *, fault_at_start: bool = False) -> None:
        super().__init__(rig, spec.node_id, spec.bus, spec.eds)
        self.spec = spec
        self.state = "FAULT" if fault_at_start else "SWITCH ON DISABLED"
        self.controlword = 0
        self._pending: tuple[int, int] | None = None   # RPDO received since the last SYNC
        self.target_raw = 0
        self.last_rpdo_t = 0.0
        self.last_master_hb_t = 0.0
        self.timeouts_armed = False
        self.reactions: list[Reaction] = []   # the drive stopped on its own
        self._rpdo: tuple[int, str, tuple[tuple[int, int], ...]] | None = None
        self._set_status()

    def attach(self, net: canopen.Network) -> None:
        super().attach(net)
        net.subscribe(0x200 + self.id, self._on_rpdo)
        net.subscribe(0x700 + self.rig.master_node_id, self._on_master_hb)

    def _set_status(self) -> None:
        self.values[(0x6041, 0)] = STATUS[self.state]

    def on_operational(self) -> None:
        m = self.node.rpdo.map[1]
        m.read()
        fmt, refs = _codec(self.node, m)
        self._rpdo = (int(m.cob_id), fmt, refs)
        self.last_rpdo_t = self.last_master_hb_t = self.rig.t
        self.timeouts_armed = True

    def _on_rpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if self._rpdo is None or self.nmt_state != 5:
            return
        _, fmt, refs = self._rpdo
        if len(data) != struct.calcsize(fmt):
            return
        vals = dict(zip(refs, struct.unpack(fmt, bytes(data)), strict=True))
        self._pending = (vals.get((0x6040, 0), 0), vals.get((0x6071, 0), 0))
        self.last_rpdo_t = self.rig.t

    def _on_master_hb(self, can_id: int, data: bytearray, timestamp: float) -> None:
        self.last_master_hb_t = self.rig.t

    def _param(self, index: int, subindex: int = 0) -> int:
        var = self.node.sdo[index]
        if subindex:
            var = var[subindex]
        return int(var.raw)

    def check_timeouts(self, t: float) -> None:
        """The drive's own protection: RPDO deadline and consumer heartbeat (0x6007)."""
        if not self.timeouts_armed or self.state not in ("OPERATION ENABLED", "SWITCHED ON",
                                                         "READY TO SWITCH ON"):
            return
        deadline = self._param(0x1400, 5) * 1e-3
        consumer = (self._param(0x1016, 1) & 0xFFFF) * 1e-3
        why = None
        if deadline > 0 and t - self.last_rpdo_t > deadline + 1e-9:
            why, code = f"RPDO deadline {deadline:g} s", EMCY_RPDO_TIMEOUT
        elif consumer > 0 and t - self.last_master_hb_t > consumer + 1e-9:
            why, code = f"master heartbeat {consumer:g} s", EMCY_HEARTBEAT
        if why is None:
            return
        option = self._param(0x6007)
        was = self.state
        if option in (2, 3):           # disable voltage (3 = quick stop, ends disabled here)
            self.state = "SWITCH ON DISABLED"
        elif option == 1:
            self.state = "FAULT"
        self._set_status()
        self.reactions.append(Reaction(why, code, was, self.state, t, self.last_rpdo_t,
                                       self.rig.sync_t))
        self.emcy(code)

    def apply_sync(self) -> None:
        """A SYNC: the RPDO received before it takes effect, the state machine steps."""
        if self._pending is not None:
            self.controlword, self.target_raw = self._pending
            self._pending = None
        cw, s = self.controlword, self.state
        if s == "FAULT":
            if cw & 0x80 and not self._prev_cw & 0x80:
                s = "SWITCH ON DISABLED"
        elif cw & 0x02 == 0:                                    # disable voltage
            s = "SWITCH ON DISABLED"
        elif cw & 0x0F == 0x0F and s in ("SWITCHED ON", "OPERATION ENABLED"):
            s = "OPERATION ENABLED"
        elif cw & 0x0F == 0x07 and s in ("READY TO SWITCH ON", "OPERATION ENABLED",
                                         "SWITCHED ON"):
            s = "SWITCHED ON"
        elif cw & 0x07 == 0x06 and s in ("SWITCH ON DISABLED", "SWITCHED ON",
                                         "OPERATION ENABLED", "READY TO SWITCH ON"):
            s = "READY TO SWITCH ON"
        self._prev_cw = cw
        self.state = s
        self._set_status()

    _prev_cw = 0

    @property
    def enabled(self) -> bool:
        return self.state == "OPERATION ENABLED"

    def i_r(self) -> float:
        """The analog-equivalent current reference (V) of the applied target torque."""
        return self.target_raw / self.spec.target_torque_per_volt if self.enabled else 0.0

    def set_sample(self, raw: RawSensors) -> None:
        j = self.spec.joint
        self.values[(0x6064, 0)] = int(raw.encoder_counts[j])
        mv = round(float(raw.torque_v[j]) / self.spec.sensor_volts_per_count)
        self.values[self.spec.torque_sensor] = max(-32768, min(32767, mv))

    def fault(self, code: int = 0x2310) -> None:
        """A drive fault (default: CiA 402 continuous over-current) with its EMCY."""
        self.state = "FAULT"
        self._set_status()
        self.emcy(code)


class SimAnalog(_Device):
    """The CiA 401 module: six 16-bit analog inputs, the support force sensors' volts."""

    def __init__(self, rig: SimRig, spec: AnalogSpec) -> None:
        super().__init__(rig, spec.node_id, spec.bus, spec.eds)
        self.spec = spec

    def set_sample(self, raw: RawSensors) -> None:
        for i, v in enumerate(raw.support_v):
            c = round(float(v) / self.spec.volts_per_count)
            self.values[(self.spec.inputs, i + 1)] = max(-32768, min(32767, c))


class SimRig:
    """The simulated CAN rig: devices on virtual buses around one `Plant` (module docstring).

    buses: bus name -> python-can channel of `interface`.  t_s: the control period (s).
    """

    def __init__(self, plant: Plant, *, buses: dict[str, str], drives: Sequence[DriveSpec],
                 analog: AnalogSpec, master_node_id: int, t_s: float,
                 interface: str = "virtual", never_boot: Sequence[int] = (),
                 fault_at_start: Sequence[int] = ()) -> None:
        self.plant = plant
        self.t_s = t_s
        self.master_node_id = master_node_id
        self.t = 0.0
        self.sync_t = 0.0             # device time of the newest SYNC
        self.sync_wall = 0.0          # time.monotonic() when it was handled
        self.syncs = 0                # SYNCs seen (on every bus)
        self.handled = 0              # SYNCs whose frames have all been sent
        self.off_at = -1              # SYNC index at which the outputs last all went off
        self._any_on = False
        self.steps = 0
        self.sent = 0                 # frames sent by the devices
        self.sample: RawSensors = plant.sample()
        self.i_r_log: list[Vec] = []
        self._q: queue.Queue[tuple[str, can.Message] | None] = queue.Queue()
        self._sync_count = dict.fromkeys(buses, 0)
        self._nets: dict[str, canopen.Network] = {}
        self._buses: dict[str, can.BusABC] = {}
        self._notifiers = []
        self._send_lock = threading.Lock()
        self._count_lock = threading.Lock()
        for name, channel in buses.items():
            bus = _CountingBus(self, interface, channel)
            net = canopen.Network(bus)
            self._buses[name] = bus
            self._nets[name] = net
            net.subscribe(0x80, partial(self._sync_frame, name))
            self._notifiers.append(can.Notifier(bus, [_Feed(self._q, name)], 0.1))
        self.drives = [SimDrive(self, d, fault_at_start=d.node_id in fault_at_start)
                       for d in drives]
        self.analog = SimAnalog(self, analog)
        for dev in [*self.drives, self.analog]:
            if dev.id not in never_boot:
                dev.attach(self._nets[dev.bus])
        self._publish(self.sample)
        self._stop = False
        self._worker = threading.Thread(target=self._run, name="can-rig", daemon=True)
        self._worker.start()

    # --- the worker ---------------------------------------------------------------
    def _run(self) -> None:
        while True:
            item = self._q.get()
            if item is None:
                return
            name, msg = item
            if isinstance(msg, _Call):
                msg.fn()
                continue
            if msg.is_error_frame or msg.is_remote_frame:
                continue
            self._nets[name].notify(msg.arbitration_id, msg.data, msg.timestamp)

    def send(self, bus: str, can_id: int, data: bytes) -> None:
        with self._send_lock:
            self._buses[bus].send(can.Message(arbitration_id=can_id, data=data,
                                              is_extended_id=False))

    def error_frame(self, bus: str, arbitration_id: int, data: bytes = b"") -> None:
        """Put an error frame on `bus` as SocketCAN reports one (python-can Message)."""
        with self._send_lock:
            self._buses[bus].send(can.Message(arbitration_id=arbitration_id, data=data,
                                              is_error_frame=True, is_extended_id=False))

    def _sync_frame(self, bus: str, can_id: int, data: bytearray, timestamp: float) -> None:
        self._on_sync(bus)

    def _on_sync(self, bus: str) -> None:
        self._sync_count[bus] += 1
        n = min(self._sync_count.values())
        if n <= self.syncs:
            return
        self.syncs = n
        if n > 1:          # SYNC 0 samples the start state; each later one steps
            self.t += self.t_s
        self.sync_t = self.t
        self.sync_wall = time.monotonic()
        for d in self.drives:
            d.apply_sync()
        for d in self.drives:
            d.check_timeouts(self.t)
        on = any(d.enabled for d in self.drives)
        if self._any_on and not on:
            self.off_at = n - 1       # the SYNC index at which every drive's output went off
        self._any_on = on
        if n > 1:
            i_r = np.array([d.i_r() for d in self.drives])
            self.plant.drive_enabled = all(d.enabled for d in self.drives)
            self.sample = self.plant.step(i_r)
            self.steps += 1
            self.i_r_log.append(i_r)
        self._publish(self.sample)
        hb = self.analog.node.sdo[0x1017].raw * 1e-3
        for dev in [*self.drives, self.analog]:
            dev.send_tpdos()
        for dev in [*self.drives, self.analog]:
            dev.heartbeat(self.t, hb)
        self.handled = n              # everything of this SYNC has been sent

    def _publish(self, raw: RawSensors) -> None:
        for d in self.drives:
            d.set_sample(raw)
        self.analog.set_sample(raw)

    def idle(self, seconds: float) -> None:
        """Device time passes without a SYNC (the host stopped): the drives' own checks
        run on the worker thread; returns once they have."""
        self.call(lambda: self.advance(seconds))

    def advance(self, seconds: float) -> None:
        """Device time passes without a SYNC; on the worker thread only (`call`)."""
        self.t += seconds
        for d in self.drives:
            d.check_timeouts(self.t)
        self.plant.drive_enabled = all(d.enabled for d in self.drives)

    def call(self, fn: Any) -> None:
        """Run fn() on the worker thread, after every frame received so far."""
        done = threading.Event()

        def run() -> None:
            fn()
            done.set()
        self._q.put(("__call__", _Call(run)))
        done.wait(10.0)

    def close(self) -> None:
        for n in self._notifiers:
            n.stop(0.5)
        self._q.put(None)
        self._worker.join(timeout=2.0)
        for bus in self._buses.values():
            bus.shutdown()


class _CountingBus(can.BusABC):
    """A python-can bus of `interface`; every frame the devices send (SDO answers
    included) counts in the rig's `sent`."""

    def __init__(self, rig: Any, interface: str, channel: str) -> None:
        self._inner = can.Bus(interface=interface, channel=channel,
                              receive_own_messages=False)
        self._rig = rig
        super().__init__(channel=channel)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self._inner.recv(timeout), True

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        with self._rig._count_lock:          # the worker and a test's thread both send
            self._inner.send(msg, timeout)
            self._rig.sent += 1

    def shutdown(self) -> None:
        super().shutdown()
        self._inner.shutdown()


class _Call(can.Message):
    """A function queued for the worker thread (not a frame)."""

    def __init__(self, fn: Any) -> None:
        super().__init__()
        self.fn = fn


class _Feed(can.Listener):
    def __init__(self, q: queue.Queue[Any], name: str) -> None:
        self._q = q
        self._name = name

    def on_message_received(self, msg: can.Message) -> None:
        self._q.put((self._name, msg))
