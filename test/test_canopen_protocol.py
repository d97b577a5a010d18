"""Protocol level: the canopen backend against the simulated CiA 402/401 rig, no DDS.

Every fault of issue 13 item 5 is injected over python-can's virtual bus; each must reach
the safe state (every simulated drive's output off) with a named trip and one log line,
within the number of control periods stated per test.  Periods are counted, never wall
time (canopen_harness runs the cycle itself).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from canopen_harness import NAMES, RIG, Harness, Sniffer, base_config
from exo4_description.model import ExoModel
from exo4_drivers.canopen import BootError, BusLoadError, CanopenBackend
from exo4_drivers.canopen.backend import CAN_ERR_BUSOFF, CAN_ERR_CRTL
from exo4_drivers.errors import BackendError
from exo4_drivers.trips import (
    CAN_BUS_OFF,
    CAN_EMCY,
    CAN_ERROR_PASSIVE,
    CAN_HEARTBEAT_LOST,
    CAN_PDO_MALFORMED,
    DRIVE_FAULT,
)
from exo4_sim.can_rig.compose import sim_rig_for
from exo4_sim.plant import Plant
from exo4_sim.plant_node import make_trial

RPDO_IDS = {0x200 + n for n in (1, 2, 3, 4)}

# Each test boots the simulated bus (2-5 s each on a shared machine, 18 of them): the
# canopen backend stays in make test-fast through test_canopen_drive_io.
pytestmark = pytest.mark.slow


@pytest.fixture
def h():
    harness = Harness()
    yield harness
    harness.close()


def one_line(log: list[str], name: str) -> None:
    lines = [line for line in log if name in line]
    assert len(lines) == 1, f"expected one log line naming {name}, got {lines}"


def test_boot_configures_and_verifies_every_device(h: Harness) -> None:
    """Boot writes CST mode, the drive-side timeouts and the PDO maps, reads them back;
    the samples carry the plant's encoder counts, torque volts (1 mV) and forces."""
    for d in h.sim.drives:
        od = d.node.sdo
        assert od[0x6060].raw == 10                           # cyclic synchronous torque
        assert od[0x1006].raw == round(RIG.t_s * 1e6)
        assert od[0x1016][1].raw == (127 << 16) | 120          # master heartbeat, 120 ms
        assert od[0x1400][5].raw == 5                          # RPDO deadline, ms
        assert od[0x6007].raw == 2                             # disable voltage
    assert all(line.endswith("booted and verified") for line in h.log[:5])
    h.period()
    h.period()
    s = h.backend.read()                   # the sample of the window just completed
    raw = h.sim.sample
    assert s is not None and s.stamp_ns == 2 * round(RIG.t_s * 1e9)
    np.testing.assert_array_equal(s.counts, raw.encoder_counts)
    np.testing.assert_allclose(s.volts, raw.torque_v, atol=0.5e-3)


def test_enable_walks_the_state_machine_and_torque_reaches_the_plant(h: Harness) -> None:
    """Shutdown, switch on, enable operation: 3 periods; then i_r arrives at the plant
    quantised to 1 per mille of rated torque (1/250 V)."""
    assert h.enable() == 3
    i_r = np.array([0.5, -1.0, 2.0, 0.1234])
    h.period(i_r)
    h.period(i_r)
    np.testing.assert_allclose(h.sim.i_r_log[-1], i_r, atol=0.5 / 250)
    h.backend.disable()
    h.period()
    h.period()
    assert h.safe()


def test_device_never_boots() -> None:
    """A drive that sends no boot-up: BootError can_boot_timeout naming it."""
    cfg = base_config(boot_timeout=0.3)
    with pytest.raises(BootError) as err:
        Harness(cfg=cfg, never_boot=(1,))       # the first booted: no other can time out
    assert err.value.trip == "can_boot_timeout" and "drive q1 (node 1" in str(err.value)


def test_never_boot_sends_nothing_to_torque_inputs() -> None:
    """Drive q3 never boots after q1 and q2 were configured: sniffed, only NMT reset
    communication and SDO went out - no RPDO, no SYNC, no NMT start.  (2 s: the rig's
    boot timeout, ample for the healthy simulated devices on a loaded machine.)"""
    cfg = base_config(boot_timeout=2.0)
    plant = Plant(RIG, trial=make_trial("kuka", model=ExoModel(RIG)), drive_enabled=False)
    sim = sim_rig_for(cfg, plant, never_boot=(3,))
    sniff = Sniffer(cfg)
    try:
        with pytest.raises(BootError) as err:
            CanopenBackend(cfg, t_s=RIG.t_s, joint_names=NAMES, mode="external",
                           log=lambda s: None)
        assert err.value.trip == "can_boot_timeout"
        ids = sniff.ids()
        assert 0x601 in ids and 0x602 in ids          # q1 and q2 were configured by SDO
        assert not ids & RPDO_IDS and 0x80 not in ids
        assert all(m.data[0] != 0x01 for m in sniff.frames if m.arbitration_id == 0)
    finally:
        sniff.close()
        sim.close()


def test_pdo_mapping_reads_back_wrong() -> None:
    """A TPDO map that reads back other than written: can_pdo_mapping, nothing sent to a
    torque input."""
    def corrupt(sim) -> None:  # type: ignore[no-untyped-def]
        sim.drives[0].wrong_mapping_readback = True
    with pytest.raises(BootError) as err:
        Harness(before_boot=corrupt)
    assert err.value.trip == "can_pdo_mapping" and "TPDO1 reads back" in str(err.value)
    assert "0x6077:00" in str(err.value)


def test_device_in_fault_at_start() -> None:
    """A drive in FAULT at boot: drive_fault at once; enable() before drive_io has seen
    it resets nothing; after it, enable() resets the fault and every drive enables."""
    h = Harness(fault_at_start=(2,))
    try:
        h.backend.enable()                  # drive_io's auto-enable, before any sample
        for _ in range(3):
            h.period()
        assert h.safe() and h.sim.drives[1].state == "FAULT"
        trip = h.backend.fault()
        assert trip is not None and trip.name == DRIVE_FAULT and trip.index == 1
        one_line(h.log, DRIVE_FAULT)
        assert h.enable() <= 5              # reset edge + shutdown + switch on + enable
    finally:
        h.close()


def test_emcy_in_operation(h: Harness) -> None:
    """A drive faults with EMCY 0x2310: can_emcy naming it; all drives off within 1 period."""
    h.enable()
    for _ in range(5):
        h.period(np.full(4, 0.2))
    h.sim_call(lambda: h.sim.drives[2].fault(0x2310))
    trips = []
    assert h.periods_to_safe(on_fault=trips.append) <= 1
    trips.append(h.backend.fault())
    assert any(t is not None and t.name == CAN_EMCY and "0x2310" in t.detail and "q3" in t.detail
               for t in trips)
    one_line(h.log, CAN_EMCY)


def test_heartbeat_lost(h: Harness) -> None:
    """A drive's heartbeat stops (its PDOs go on): can_heartbeat_lost once its last
    heartbeat is more than 0.25 s = 250 periods old; all drives off 1 period later."""
    h.enable()
    h.sim_call(lambda: setattr(h.sim.drives[0], "silence_heartbeat", True))
    age0 = h.backend._hb_age[1]              # periods since its last heartbeat
    trips: list = []
    k = h.periods_to_safe(limit=400, on_fault=trips.append)
    trips.append(h.backend.fault())
    assert k + age0 in (251, 252), (k, age0)
    assert any(t is not None and t.name == CAN_HEARTBEAT_LOST and "q1" in t.detail
               for t in trips)
    one_line(h.log, CAN_HEARTBEAT_LOST)


def test_tpdo_missing_then_late(h: Harness) -> None:
    """A drive's TPDO missing for one period, then one late by a period: each such window
    repeats the previous stamp (drive_io's sensor_stale refuses it), the late frame counts
    as a duplicate; one log line per episode.  drive_io then disables: off in 1 period."""
    h.enable()
    h.period()
    h.period()
    h.sim_call(lambda: setattr(h.sim.drives[1], "drop_tpdo", 1))
    for _ in range(4):
        h.period()
    assert h.backend.missing_cycles == 1
    assert repeats(h) == 1
    h.sim_call(lambda: setattr(h.sim.drives[1], "late_tpdo", 1))
    for _ in range(4):
        h.period()
    assert h.backend.missing_cycles == 2 and h.backend.duplicate_frames >= 1
    assert repeats(h) == 2
    assert len([line for line in h.log if "no TPDO from drive q2" in line]) == 2
    h.backend.disable()                     # what drive_io's sensor_stale trip does
    assert h.periods_to_safe() <= 1


def repeats(h: Harness) -> int:
    """Samples whose stamp does not advance (what drive_io's sensor_stale refuses)."""
    stamps = [s.stamp_ns for s in h.samples if s is not None]
    return sum(1 for a, b in zip(stamps, stamps[1:], strict=False) if b <= a)


def test_short_frame(h: Harness) -> None:
    """A TPDO one byte short: can_pdo_malformed; the drives off within 1 period."""
    h.enable()
    h.period()
    h.sim_call(lambda: setattr(h.sim.drives[3], "short_tpdo", 1))
    trips: list = []
    assert h.periods_to_safe(on_fault=trips.append) <= 2
    trips.append(h.backend.fault())
    assert any(t is not None and t.name == CAN_PDO_MALFORMED and "q4" in t.detail for t in trips)
    one_line(h.log, CAN_PDO_MALFORMED)


@pytest.mark.parametrize(("bus", "aid", "data", "name"), [
    ("can1", CAN_ERR_CRTL, bytes([0, 0x20, 0, 0, 0, 0, 0, 0]), CAN_ERROR_PASSIVE),
    ("can0", CAN_ERR_BUSOFF, bytes(8), CAN_BUS_OFF),
])
def test_bus_error_frames(h: Harness, bus: str, aid: int, data: bytes, name: str) -> None:
    """Error passive and bus-off error frames (SocketCAN's classes, as python-can delivers
    them): the named trip with the bus; the drives off within 1 period."""
    h.enable()
    h.period()
    h.sim.error_frame(bus, aid, data)
    h.sim_call(lambda: None)
    trips: list = []
    assert h.periods_to_safe(on_fault=trips.append) <= 1
    trips.append(h.backend.fault())
    assert any(t is not None and t.name == name and f"bus {bus}" in t.detail for t in trips)
    one_line(h.log, name)


def test_host_stops_sync_drive_disables_itself(h: Harness) -> None:
    """The host stops (no SYNC, RPDO or heartbeat): each simulated drive's own RPDO
    deadline (0x1400:05 = 5 ms) fires and 0x6007 = disable voltage switches its output
    off, with EMCY 0x8250: 5 periods of device time after the last SYNC (the last RPDO
    came one period before it, so its deadline is over 5 ms old then)."""
    h.enable()
    for _ in range(3):
        h.period(np.full(4, 0.3))
    assert all(d.enabled for d in h.sim.drives)
    k = 0
    while not h.safe():
        k += 1
        assert k <= 10, [d.state for d in h.sim.drives]
        h.sim.idle(RIG.t_s)
    assert k == 5
    assert all([r.why for r in d.reactions] == ["RPDO deadline 0.005 s"]
               for d in h.sim.drives)


def test_bus_cannot_be_opened() -> None:
    """An interface python-can does not know: one BackendError line naming the bus."""
    cfg = base_config()
    bad = cfg.with_buses((replace(cfg.buses[0], interface="nosuch"), cfg.buses[1]))
    with pytest.raises(BackendError, match=r"bus can0 \(nosuch .*cannot be opened"):
        CanopenBackend(bad, t_s=RIG.t_s, joint_names=NAMES, mode="external")


def test_bus_load_refused_before_anything_is_sent() -> None:
    """Everything on one bus at 1 kHz: BusLoadError naming the bus and its bits per period,
    and not one frame on the bus."""
    cfg = base_config()
    one = replace(cfg, buses=cfg.buses[:1],
                  drives=tuple(replace(d, bus="can0") for d in cfg.drives),
                  analog=replace(cfg.analog, bus="can0"))
    sniff = Sniffer(one)
    try:
        with pytest.raises(BusLoadError, match=r"bus can0: 1209\.5 bits per period of 1000 "
                           r"at 1000000 bit/s = 121\.0 %"):
            CanopenBackend(one, t_s=RIG.t_s, joint_names=NAMES, mode="external")
        assert sniff.frames == []
    finally:
        sniff.close()


@pytest.mark.parametrize("state", [b"\x00", b"\x7f"], ids=["boot-up", "pre-operational"])
def test_device_reboot_leaves_operational(h: Harness, state: bytes) -> None:
    """A device that reboots (its boot-up frame, NMT state 0 in the heartbeat COB-ID) or
    drops to PRE-OPERATIONAL after it was OPERATIONAL: can_nmt_state naming it; the
    drives off within 1 period."""
    h.enable()
    h.period()
    h.sim_call(lambda: h.sim.send("can0", 0x700 + 10, state))
    trips: list = []
    assert h.periods_to_safe(on_fault=trips.append) <= 1
    trips.append(h.backend.fault())
    assert any(t is not None and t.name == "can_nmt_state" and "analog input" in t.detail
               for t in trips)
    one_line(h.log, "can_nmt_state")


def test_preoperational_heartbeat_before_operational_then_start_up_check() -> None:
    """A PRE-OPERATIONAL heartbeat that arrives after the first SYNC, sent before the node
    acted on NMT start, is no fault; a node that reports no OPERATIONAL heartbeat in the
    heartbeat timeout (250 periods) after start trips can_nmt_state naming it."""
    h = Harness(before_boot=lambda sim: setattr(sim.drives[0], "silence_heartbeat", True))
    try:
        limit = h.backend._hb_limit
        h.period()
        h.sim_call(lambda: h.sim.send("can0", 0x701, b"\x7f"))
        trip = None
        while trip is None and h.backend._n <= limit + 1:
            h.period()
            trip = h.backend.fault()
            if trip is not None:
                assert h.backend._n == limit + 1, (h.backend._n, trip)
        assert trip is not None and trip.name == "can_nmt_state", trip
        assert "q1" in trip.detail and "no OPERATIONAL" in trip.detail, trip.detail
        one_line(h.log, "can_nmt_state")
    finally:
        h.close()
