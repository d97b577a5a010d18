"""`CanopenBackend`: drive_io's backend for CiA 402 drives (CST) and a CiA 401 analog module.

Per period: the TPDOs of SYNC n are collected, sample n goes to drive_io, its answer is
written as RPDOs (applied on the next SYNC), then this backend sends SYNC n+1
(`free_running` or `lockstep`).  Faults become named trips (`fault()`).  The period's
order and why: docs/design/canopen.backend.md.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import can
import canopen
import numpy as np
from canopen.profiles.p402 import BaseNode402, OperationMode
from numpy.typing import NDArray

from exo4_description.config import N_JOINTS

from ..backend import HardwareBackend, RawJointSample
from ..errors import BackendError
from ..trips import (
    CAN_BUS_OFF,
    CAN_EMCY,
    CAN_ERROR_PASSIVE,
    CAN_HEARTBEAT_LOST,
    CAN_NMT_STATE,
    CAN_PDO_MALFORMED,
    CAN_SEND_FAILED,
    DRIVE_FAULT,
    Trip,
)
from . import cia402
from .boot import DeviceSetup, PdoLayout, boot_device
from .busload import BusLoad, check_bus_load
from .config import N_SUPPORT_CHANNELS, CanopenConfig, ObjectRef

_ANSWER_BINS = 2001

__all__ = ["CanopenBackend", "MODES", "SYNC_ID", "CAN_ERR_BUSOFF", "CAN_ERR_CRTL"]

# free_running: the backend's thread sends SYNC every t_s (the rig); lockstep: SYNC n+1
# once sample n is answered (and the gate agrees; the simulated rig); external: the
# caller calls cycle() (protocol tests, bench).
MODES = ("free_running", "lockstep", "external")

Vec = NDArray[np.float64]
SYNC_ID = 0x80
CAN_ERR_CRTL = 0x004          # SocketCAN error class: controller problems (data[1])
CAN_ERR_BUSOFF = 0x040        # SocketCAN error class: bus off
_CRTL_PASSIVE = 0x10 | 0x20   # data[1]: RX / TX error passive
NMT_OPERATIONAL = 0x05


@dataclass
class _Drive:
    index: int
    label: str
    node: Any
    cfg: Any
    bus: str
    tpdo: PdoLayout | None = None
    rpdo: PdoLayout | None = None
    statusword: int = 0
    controlword: int = 0


class _ErrorListener(can.Listener):
    """Error frames and receive errors of one bus, as python-can reports them."""

    def __init__(self, backend: CanopenBackend, bus: str) -> None:
        self._backend = backend
        self._bus = bus
        self.frames = 0            # every frame this bus received (one thread writes it)

    def on_message_received(self, msg: can.Message) -> None:
        self.frames += 1
        if msg.is_error_frame:
            self._backend._on_error_frame(self._bus, msg)

    def on_error(self, exc: Exception) -> None:
        self._backend._fault(Trip(CAN_BUS_OFF, 1.0, detail=f"bus {self._bus}: receive "
                                  f"failed: {exc}"))


class CanopenBackend(HardwareBackend):
    """CiA 402 drives + a CiA 401 module over one or two CAN buses (module docstring)."""

    name = "canopen"
    reads_supports = True            # the CiA 401 module's channels come with each SYNC

    def __init__(self, cfg: CanopenConfig, *, t_s: float, joint_names: tuple[str, ...],
                 mode: str = "free_running", log: Callable[[str], None] = print,
                 on_support: Callable[[Vec, int], None] | None = None,
                 sync_gate: Callable[[int], bool] | None = None,
                 wakeup: Callable[[Callable[[], None]], Callable[[], None]] | None = None,
                 on_enable: Callable[[bool], None] | None = None,
                 on_write: Callable[[Vec, int], None] | None = None) -> None:
        if tuple(d.joint for d in cfg.drives) != tuple(joint_names):
            raise BackendError(f"canopen: {cfg.path} drives {[d.joint for d in cfg.drives]} "
                               f"do not match the joints {list(joint_names)}")
        self.loads: tuple[BusLoad, ...] = check_bus_load(cfg, t_s)   # before opening a bus
        self.cfg = cfg
        self.t_s = t_s
        self._t_s_ns = int(round(t_s * 1e9))
        if mode not in MODES:
            raise BackendError(f"canopen: mode must be one of {MODES}, got {mode!r}")
        self.mode = mode
        self.lockstep = mode == "lockstep"
        self._listeners: list[_ErrorListener] = []
        self._log = log
        self._on_support = on_support
        self._with_supports = False
        self._support_out: tuple[Vec, int] | None = None
        self._sync_gate = sync_gate
        self._wakeup = wakeup
        self._on_enable = on_enable
        self._on_write = on_write
        self._lock = threading.RLock()
        self._networks: dict[str, canopen.Network] = {}
        self._on_sample: Callable[[], None] | None = None
        self._pending: list[Trip] = []
        self._faulted = False
        self._fault_delivered = False
        self._want_enable = False
        self._reset_fault = False
        self._n = -1                       # SYNC index of the open window
        self._complete_n = -1
        self._answered_n = -1
        self._rx: dict[int, bytes] = {}
        # Samples not yet read: the newest complete one, behind a repeated (stale) one that
        # has not been read yet - a stale marker is never overwritten unseen.
        self._ready: list[tuple[Vec, Vec, Vec, int]] = []
        self._stale_pending = False
        self._last: tuple[Vec, Vec, Vec, int] | None = None
        self._sync_at = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._missing_logged = False
        self.missing_cycles = 0
        self.duplicate_frames = 0
        self.late_cycles = 0
        self.cycles = 0
        self.unanswered_cycles = 0   # SYNC n+1 went out before drive_io answered sample n
        self.bad_samples = 0
        # SYNC n -> drive_io's RPDOs for n, in 10 us bins (the last bin: 20 ms and more).
        self.answer_histogram = np.zeros(_ANSWER_BINS, dtype=np.int64)
        tm = cfg.timing
        self._hb_limit = max(1, math.ceil(tm.device_heartbeat_timeout / t_s))
        self._master_hb_every = max(1, round(cfg.master_heartbeat_period / t_s))
        self._hb_age: dict[int, int] = {}
        self._operational: set[int] = set()  # nodes that reported OPERATIONAL since start
        self._counts = np.zeros(N_JOINTS)
        self._volts = np.zeros(N_JOINTS)
        for b in cfg.buses:
            self._open(b)
        try:
            self._boot()
        except BaseException:
            self._shutdown_networks()
            raise

    # --- start-up -----------------------------------------------------------------
    def _open(self, b: Any) -> None:
        net = canopen.Network()
        listener = _ErrorListener(self, b.name)
        self._listeners.append(listener)
        try:
            net.connect(interface=b.interface, channel=b.channel, bitrate=b.bitrate)
        except Exception as exc:  # noqa: BLE001 - python-can raises many kinds: one line
            self._shutdown_networks()
            raise BackendError(f"canopen: bus {b.name} ({b.interface} {b.channel}, "
                               f"{b.bitrate} bit/s) cannot be opened: {exc}") from None
        if net.notifier is not None:       # made by connect(), before any SYNC is sent
            net.notifier.add_listener(listener)
        self._networks[b.name] = net

    def _shutdown_networks(self) -> None:
        for net in self._networks.values():
            try:
                net.disconnect()
            except Exception:  # noqa: BLE001, S110 - closing after a failure: keep the first
                pass
        self._networks.clear()

    def _boot(self) -> None:
        cfg, tm = self.cfg, self.cfg.timing
        o = cfg.drive_objects
        hb_ms = max(1, round(tm.device_heartbeat_period * 1000))
        consumer = (cfg.master_node_id << 16) | max(1, round(tm.drive_heartbeat_timeout * 1000))
        self._drives: list[_Drive] = []
        for i, d in enumerate(cfg.drives):
            node = BaseNode402(d.node_id, str(cfg.drive_eds))
            self._networks[d.bus].add_node(node)
            node.sdo.RESPONSE_TIMEOUT = tm.sdo_timeout
            self._drives.append(_Drive(i, f"drive {d.joint} (node {d.node_id} on {d.bus})",
                                       node, d, d.bus))
        a = cfg.analog
        self._analog = canopen.RemoteNode(a.node_id, str(a.eds))
        self._networks[a.bus].add_node(self._analog)
        self._analog.sdo.RESPONSE_TIMEOUT = tm.sdo_timeout
        self._analog_label = f"analog input module (node {a.node_id} on {a.bus})"
        drive_setup_sdo = (
            (o["modes_of_operation"], OperationMode.CYCLIC_SYNCHRONOUS_TORQUE),
            (o["comm_cycle_period"], round(self.t_s * 1e6)),
            (o["consumer_heartbeat"], consumer),
            (o["producer_heartbeat"], hb_ms),
            (o["abort_connection"], cfg.abort_connection_option),
            (o["fault_reaction_option"], cfg.fault_reaction_option))
        for dr in self._drives:
            setup = DeviceSetup(
                label=dr.label, device_type=402, sdo=drive_setup_sdo,
                tpdo={1: (o["statusword"], o["position_actual"], o["torque_sensor"])},
                rpdo={1: (o["controlword"], o["target_torque"])},
                rpdo_deadline_ms=max(1, round(tm.rpdo_timeout * 1000)),
                statusword=o["statusword"])
            tl, rl, status = boot_device(dr.node, setup, boot_timeout=tm.boot_timeout,
                                         log=self._log)
            dr.tpdo, dr.rpdo, dr.statusword = tl[1], rl[1], status
        inputs = tuple(ObjectRef(a.inputs, s) for s in range(1, N_SUPPORT_CHANNELS + 1))
        tl, _, _ = boot_device(self._analog, DeviceSetup(
            label=self._analog_label, device_type=401, sdo=((ObjectRef(0x1017), hb_ms),),
            tpdo={1: inputs[:4], 2: inputs[4:]}, rpdo={}, rpdo_deadline_ms=0),
            boot_timeout=tm.boot_timeout, log=self._log)
        self._analog_tpdo = (tl[1], tl[2])
        # Every device verified: only now subscribe, start heartbeat/EMCY monitoring and
        # put them in OPERATIONAL (RPDOs are only sent from here on, disabled).
        self._expected: dict[int, tuple[str, int]] = {}
        for dr in self._drives:
            assert dr.tpdo is not None
            self._expected[dr.tpdo.cob_id] = (dr.label, dr.tpdo.size)
            self._subscribe(dr.bus, dr.tpdo.cob_id, dr.node.tpdo[1])
            self._monitor(dr.node, dr.label)
            if cia402.state_of(dr.statusword) in (cia402.FAULT, cia402.FAULT_REACTION):
                self._fault(Trip(DRIVE_FAULT, float(dr.statusword), "statusword", dr.index,
                                 detail=f"{dr.label} is in FAULT at start (statusword "
                                        f"0x{dr.statusword:04X}); reset it with ~/enable"))
        for num, lay in enumerate(self._analog_tpdo, start=1):
            self._expected[lay.cob_id] = (self._analog_label, lay.size)
            self._subscribe(a.bus, lay.cob_id, self._analog.tpdo[num])
        self._monitor(self._analog, self._analog_label)
        for dr in self._drives:
            dr.node.nmt.send_command(0x01)
        self._analog.nmt.send_command(0x01)
        self._expected_set = frozenset(self._expected)
        self._log("canopen: " + "; ".join(b.describe() for b in self.loads))

    def _subscribe(self, bus: str, cob_id: int, pdo_map: Any) -> None:
        net = self._networks[bus]
        # python-canopen's own PdoMap callback (subscribed by save()) would decode every
        # frame a second time on the receive thread; this backend decodes the verified map.
        while pdo_map.on_message in net.subscribers.get(cob_id, []):
            net.unsubscribe(cob_id, pdo_map.on_message)
        net.subscribe(cob_id, self._on_tpdo)

    def _monitor(self, node: Any, label: str) -> None:
        nid = int(node.id)
        self._hb_age[nid] = 0

        def heartbeat(state: int) -> None:
            with self._lock:
                self._hb_age[nid] = 0
                if state == NMT_OPERATIONAL:
                    self._operational.add(nid)
                # A PRE-OPERATIONAL heartbeat sent before the node acted on NMT start may
                # arrive after the first SYNC; until its first OPERATIONAL one, the cycle's
                # start-up check (_hb_limit periods) covers a node that never gets there.
                left = state != NMT_OPERATIONAL and (nid in self._operational or state == 0)
            if left and self._n >= 0:
                self._fault(Trip(CAN_NMT_STATE, float(state), "", detail=f"{label} reports "
                                 f"NMT state 0x{state:02X}, not OPERATIONAL"))

        def emcy(err: Any) -> None:
            if err.code & 0xFF00:
                self._fault(Trip(CAN_EMCY, float(err.code), "", detail=(
                    f"{label}: EMCY 0x{err.code:04X} {err.get_desc() or ''} "
                    f"(error register 0x{err.register:02X})")))

        node.nmt.add_heartbeat_callback(heartbeat)
        node.emcy.add_callback(emcy)

    # --- faults -------------------------------------------------------------------
    def _fault(self, trip: Trip) -> None:
        with self._lock:
            first = not self._faulted
            self._faulted = True
            self._fault_delivered = False
            self._pending.append(trip)
            self._want_enable = False
            self._reset_fault = False
        if first:
            self._log(f"canopen: drives disabled: {trip.describe()}")
        if self._n >= 0:
            self._send_rpdos(np.zeros(N_JOINTS))

    def _on_error_frame(self, bus: str, msg: can.Message) -> None:
        aid = msg.arbitration_id
        if aid & CAN_ERR_BUSOFF:
            self._fault(Trip(CAN_BUS_OFF, float(aid), "", detail=f"bus {bus}: bus-off "
                             f"(error frame 0x{aid:X})"))
        elif aid & CAN_ERR_CRTL and len(msg.data) > 1 and msg.data[1] & _CRTL_PASSIVE:
            self._fault(Trip(CAN_ERROR_PASSIVE, float(msg.data[1]), "", detail=(
                f"bus {bus}: controller error passive (error frame 0x{aid:X}, "
                f"data[1] 0x{msg.data[1]:02X})")))

    def fault(self) -> Trip | None:
        """The oldest fault not yet reported (drive_io latches it as a trip), or None."""
        with self._lock:
            if not self._pending:
                return None
            self._fault_delivered = True
            return self._pending.pop(0)

    # --- the cycle ------------------------------------------------------------------
    def _on_tpdo(self, cob_id: int, data: bytearray, timestamp: float) -> None:
        label, size = self._expected[cob_id]
        if len(data) != size:
            self._fault(Trip(CAN_PDO_MALFORMED, float(len(data)), "bytes", detail=(
                f"{label}: TPDO 0x{cob_id:X} with {len(data)} bytes, its verified mapping "
                f"has {size}")))
            return
        wake = False
        with self._lock:
            if cob_id in self._rx:
                self.duplicate_frames += 1
            self._rx[cob_id] = bytes(data)
            if self._complete_n < self._n and len(self._rx) == len(self._expected_set):
                self._complete()
                wake = True
        if wake and self._on_sample is not None:
            self._on_sample()

    def _complete(self) -> None:
        """All TPDOs of window n are in: decode sample n (lock held)."""
        rx = self._rx
        counts, volts = self._counts, self._volts
        for dr in self._drives:
            assert dr.tpdo is not None
            status, pos, raw = dr.tpdo.unpack(rx[dr.tpdo.cob_id])
            dr.statusword = status
            counts[dr.index] = pos
            volts[dr.index] = raw * dr.cfg.sensor_volts_per_count
            if self._want_enable and not self._reset_fault and \
                    cia402.state_of(status) in (cia402.FAULT, cia402.FAULT_REACTION):
                self._lock.release()
                try:
                    self._fault(Trip(DRIVE_FAULT, float(status), "statusword", dr.index,
                                     detail=f"{dr.label} went to FAULT (statusword "
                                            f"0x{status:04X})"))
                finally:
                    self._lock.acquire()
        a, b = self._analog_tpdo
        vpc = self.cfg.analog.volts_per_count
        support = np.array(a.unpack(rx[a.cob_id]) + b.unpack(rx[b.cob_id]),
                           dtype=np.float64) * vpc
        sample = (counts.copy(), volts.copy(), support, self._n * self._t_s_ns)
        self._ready = [self._ready[0], sample] if self._stale_pending else [sample]
        self._last = sample
        self._complete_n = self._n
        self._missing_logged = False

    def cycle(self) -> None:
        """Close window n (a missing TPDO repeats the previous sample) and send SYNC n+1."""
        wake = False
        with self._lock:
            n = self._n
            if n >= 0 and self._complete_n < n:
                self.missing_cycles += 1
                missing = sorted({self._expected[c][0] for c in self._expected_set
                                  if c not in self._rx})
                if not self._missing_logged:
                    self._missing_logged = True
                    self._log(f"canopen: cycle {n}: no TPDO from {', '.join(missing)}; "
                              f"the previous sample is repeated (sensor_stale)")
                if self._last is not None:
                    self._ready = [self._last]
                    self._stale_pending = True
                    wake = True
            if n >= 0 and self._answered_n < n:
                self.unanswered_cycles += 1
            for nid in self._hb_age:
                self._hb_age[nid] += 1
            lost = [nid for nid, age in self._hb_age.items() if age == self._hb_limit + 1]
            never = [] if n != self._hb_limit else \
                [nid for nid in self._hb_age if nid not in self._operational]
            self._n = n + 1
            self._rx = {}
            self.cycles += 1
            send_hb = self._n % self._master_hb_every == 0
        for nid in never:
            self._fault(Trip(CAN_NMT_STATE, float(self._hb_limit), "", detail=(
                f"{self._label_of(nid)} reported no OPERATIONAL heartbeat in the "
                f"{self._hb_limit} periods after NMT start")))
        for nid in lost:
            self._fault(Trip(CAN_HEARTBEAT_LOST, self._hb_limit * self.t_s, "s", detail=(
                f"{self._label_of(nid)}: no heartbeat for more than "
                f"{self.cfg.timing.device_heartbeat_timeout:g} s ({self._hb_limit} periods)")))
        self._sync_at = time.monotonic()
        for name, net in self._networks.items():
            try:
                if send_hb:
                    net.send_message(0x700 + self.cfg.master_node_id, bytes([NMT_OPERATIONAL]))
                net.send_message(SYNC_ID, b"")
            except can.CanError as exc:
                self._fault(Trip(CAN_SEND_FAILED, 1.0, detail=f"bus {name}: {exc}"))
        if wake and self._on_sample is not None:
            self._on_sample()

    def _label_of(self, nid: int) -> str:
        for dr in self._drives:
            if dr.cfg.node_id == nid:
                return dr.label
        return self._analog_label

    def _send_rpdos(self, i_r: Vec) -> None:
        if not self._networks:
            return                      # closed
        with self._lock:
            on = self._want_enable
            reset = self._reset_fault
            frames = []
            for dr in self._drives:
                cw = cia402.controlword_for(dr.statusword, enable=on, reset_fault=reset,
                                            previous=dr.controlword)
                dr.controlword = cw
                torque = 0
                if on and cia402.state_of(dr.statusword) == cia402.OPERATION_ENABLED:
                    t = i_r[dr.index] * dr.cfg.target_torque_per_volt
                    torque = int(max(-32768, min(32767, round(t))))
                assert dr.rpdo is not None
                frames.append((dr.bus, dr.rpdo.cob_id, dr.rpdo.pack(cw, torque)))
            if reset and all(cia402.state_of(dr.statusword) not in
                             (cia402.FAULT, cia402.FAULT_REACTION) for dr in self._drives):
                self._reset_fault = False
        for bus, cob, data in frames:
            try:
                self._networks[bus].send_message(cob, data)
            except can.CanError as exc:
                self._fault(Trip(CAN_SEND_FAILED, 1.0, detail=f"bus {bus}: {exc}"))
                return

    def try_advance(self) -> None:
        """Lockstep: send SYNC n+1 once sample n is answered and the gate agrees."""
        with self._lock:
            answered = self._n < 0 or (self._answered_n >= self._n
                                       and self._complete_n >= self._n)
            ready = answered and (self._sync_gate is None or self._sync_gate(self._n))
        if ready:
            self.cycle()

    # --- the HardwareBackend contract ---------------------------------------------------
    def start(self, on_sample: Callable[[], None], *, supports: bool = False) -> None:
        self._with_supports = supports
        # Without `wakeup`, on_sample runs on the bus's receive thread (tests, bench).
        self._on_sample = on_sample if self._wakeup is None else self._wakeup(on_sample)
        self._send_rpdos(np.zeros(N_JOINTS))
        if self.mode != "external":
            self._thread = threading.Thread(
                target=self._watch if self.lockstep else self._tick, name="canopen-cycle",
                daemon=True)
        if self.lockstep and self._sync_gate is not None:
            self.try_advance()          # SYNC 0 once the gate opens (the graph is up)
        else:
            self.cycle()
        if self._thread is not None:
            self._thread.start()

    def _tick(self) -> None:
        """free_running: SYNC every t_s on absolute deadlines (steady clock)."""
        nxt = time.monotonic() + self.t_s
        while not self._stop.is_set():
            delay = nxt - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            self.cycle()
            nxt += self.t_s
            if time.monotonic() - nxt > self.t_s:
                self.late_cycles += 1
                nxt = time.monotonic() + self.t_s

    def _watch(self) -> None:
        """lockstep: close a window whose TPDOs are not all in after tpdo_timeout."""
        limit = self.cfg.timing.tpdo_timeout
        while not self._stop.wait(min(0.01, limit / 4)):
            with self._lock:
                stuck = self._complete_n < self._n and time.monotonic() - self._sync_at > limit
            if stuck:
                self.cycle()

    def read(self) -> RawJointSample | None:
        with self._lock:
            if not self._ready:
                return None
            sample = self._ready.pop(0)
            self._stale_pending = False
        counts, volts, support, stamp = sample
        if self._with_supports:
            self._support_out = (support, stamp)   # for the observers, after the write
        elif self._on_support is not None:
            self._on_support(support, stamp)       # support_sensing waits for it
        return RawJointSample(counts=counts, volts=volts, stamp_ns=stamp,
                              support=support if self._with_supports else None)

    def after_sample(self) -> None:
        out, self._support_out = self._support_out, None
        if out is not None and self._on_support is not None:
            self._on_support(*out)

    def write(self, i_r: Vec, stamp_ns: int) -> None:
        self._send_rpdos(i_r)
        if self._on_write is not None:
            self._on_write(i_r, stamp_ns)
        n = stamp_ns // self._t_s_ns
        with self._lock:
            if n == self._n and n > self._answered_n:
                b = int((time.monotonic() - self._sync_at) * 1e5)
                self.answer_histogram[min(b, _ANSWER_BINS - 1)] += 1
            self._answered_n = max(self._answered_n, n)
        if self.lockstep:
            self.try_advance()

    def health(self) -> dict[str, object]:
        """The bus cycle's counters and the SYNC -> answer time (us) for /diagnostics."""
        h = self.answer_histogram
        total = int(h.sum())

        def quantile(q: float) -> float:
            return float(10 * np.searchsorted(np.cumsum(h), q * total)) if total else math.nan
        return {"can_cycles": self.cycles, "can_late_syncs": self.late_cycles,
                "can_missing_windows": self.missing_cycles,
                "can_unanswered_cycles": self.unanswered_cycles,
                "can_answered": total, "can_answer_p50_us": quantile(0.5),
                "can_answer_p99_us": quantile(0.99),
                "can_answer_max_us": float(10 * np.flatnonzero(h)[-1]) if total else math.nan}

    def enable(self) -> None:
        with self._lock:
            if self._faulted and not self._fault_delivered:
                return                  # an unreported fault: drive_io has to see it first
            self._faulted = False
            self._pending.clear()
            self._want_enable = True
            self._reset_fault = True
            self._hb_age = dict.fromkeys(self._hb_age, 0)
        if self._on_enable is not None:
            self._on_enable(True)

    def disable(self) -> None:
        with self._lock:
            self._want_enable = False
            self._reset_fault = False
        if self._n >= 0 and self._networks:
            self._send_rpdos(np.zeros(N_JOINTS))
        if self._on_enable is not None:
            self._on_enable(False)

    def estop_active(self) -> bool:
        return False

    @property
    def rx_frames(self) -> int:
        """Frames received on all buses so far (after python-canopen handled each)."""
        return sum(li.frames for li in self._listeners)

    @property
    def drive_states(self) -> tuple[str, ...]:
        """The CiA 402 state of each drive from its latest statusword."""
        return tuple(cia402.state_of(dr.statusword) for dr in self._drives)

    def close(self) -> None:
        """Stop the cycle, leave the drives disabled (DISABLE VOLTAGE), close the buses."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
        notify, self._on_enable = self._on_enable, None
        try:
            self.disable()
        finally:
            self._shutdown_networks()
        if notify is not None:
            try:
                notify(False)
            except Exception as exc:  # noqa: BLE001 - e.g. the ROS context is already down
                self._log(f"canopen: closed; hw/drive_enable False not published: {exc}")
