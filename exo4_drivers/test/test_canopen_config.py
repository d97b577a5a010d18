"""Layer 1: the canopen backend's configuration, bus-load budget and CiA 402 steps (pure)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from exo4_drivers.canopen import CanopenConfigError, bus_loads, frame_bits, load_canopen_config
from exo4_drivers.canopen.cia402 import controlword_for, state_of
from exo4_drivers.canopen.config import default_config_path

NAMES = ("q1", "q2", "q3", "q4")
SRC = default_config_path()


def write_variant(tmp_path: Path, edit) -> Path:  # type: ignore[no-untyped-def]
    raw = yaml.safe_load(SRC.read_text())
    edit(raw)
    for key in ("drives", "analog_input"):      # EDS paths stay those of the package
        if not Path(raw[key]["eds"]).is_absolute():
            raw[key]["eds"] = str(SRC.parent / raw[key]["eds"])
    out = tmp_path / "canopen.yaml"
    out.write_text(yaml.safe_dump(raw))
    return out


def test_installed_config_loads() -> None:
    """The shipped canopen.yaml checks out: 4 drives on two buses, the module on can0."""
    cfg = load_canopen_config(joint_names=NAMES)
    assert [d.bus for d in cfg.drives] == ["can0", "can0", "can1", "can1"]
    assert cfg.analog.bus == "can0" and cfg.analog.node_id == 10


def test_frame_bits_worst_case_stuffing() -> None:
    """8n + 47 + floor((34 + 8n - 1) / 4): 55 bits for SYNC, 95 for 4 bytes, 135 for 8."""
    assert [frame_bits(n) for n in (0, 1, 4, 8)] == [55, 65, 95, 135]


def test_bus_load_of_the_reference_rig() -> None:
    """4 drives + the module at 1 kHz on two 1 Mbit/s buses: 74.8 % and 51.8 %."""
    loads = bus_loads(load_canopen_config(joint_names=NAMES), 0.001)
    assert [round(100 * b.load, 1) for b in loads] == [74.8, 51.8]
    assert all(b.load <= 0.75 for b in loads)


@pytest.mark.parametrize(("edit", "message"), [
    (lambda r: r["drives"].__setitem__("eds", "/nonexistent/drive.eds"),
     r"drives\.eds: EDS file /nonexistent/drive\.eds does not exist"),
    (lambda r: r["drives"]["objects"].__setitem__("torque_sensor", [0x3161, 1]),
     r"object torque_sensor 0x3161:01 is not in the EDS"),
    (lambda r: r["drives"]["objects"].__setitem__("target_torque", 0x6076),
     r"object target_torque 0x6076:00 is not PDO-mappable"),
    (lambda r: r["drives"]["joints"][2].__setitem__("node_id", 128),
     r"drives\.joints\[2\]\.node_id: a CANopen node ID is 1\.\.127, got 128"),
    (lambda r: r["analog_input"].__setitem__("node_id", 2),
     r"node ID 2 on bus can0 is also used by drive q2"),
    (lambda r: r["drives"]["joints"][0].__setitem__("bus", "can7"),
     r"no bus named 'can7'"),
    (lambda r: r["drives"]["joints"][1].__setitem__("target_torque_per_volt", 0.0),
     r"target_torque_per_volt: expected a finite number"),
])
def test_bad_config_fails_with_one_line(tmp_path: Path, edit, message: str) -> None:  # type: ignore[no-untyped-def]
    """Missing EDS, unknown object, node ID out of range, ...: one CanopenConfigError line
    naming the entry (nothing is opened: loading never touches a bus)."""
    with pytest.raises(CanopenConfigError, match=message) as err:
        load_canopen_config(write_variant(tmp_path, edit), joint_names=NAMES)
    assert "\n" not in str(err.value)


def test_missing_config_file(tmp_path: Path) -> None:
    with pytest.raises(CanopenConfigError, match="does not exist"):
        load_canopen_config(tmp_path / "nope.yaml")


@pytest.mark.parametrize(("status", "state"), [
    (0x0040, "SWITCH ON DISABLED"), (0x0021, "READY TO SWITCH ON"), (0x0023, "SWITCHED ON"),
    (0x0027, "OPERATION ENABLED"), (0x0008, "FAULT"), (0x0237, "OPERATION ENABLED")])
def test_state_of(status: int, state: str) -> None:
    assert state_of(status) == state


def test_controlword_walks_to_enabled_and_disables() -> None:
    """Enable: shutdown 0x06, switch on 0x07, enable operation 0x0F; disable: 0x00."""
    steps = [controlword_for(s, enable=True, reset_fault=False, previous=0)
             for s in (0x0040, 0x0021, 0x0023, 0x0027)]
    assert steps == [0x06, 0x07, 0x0F, 0x0F]
    assert controlword_for(0x0027, enable=False, reset_fault=False, previous=0x0F) == 0x00


def test_fault_is_reset_only_when_asked() -> None:
    """In FAULT: 0x00 without reset_fault; with it the 0x80 edge (0x00 after a 0x80)."""
    assert controlword_for(0x0008, enable=True, reset_fault=False, previous=0x0F) == 0x00
    assert controlword_for(0x0008, enable=True, reset_fault=True, previous=0x00) == 0x80
    assert controlword_for(0x0008, enable=True, reset_fault=True, previous=0x80) == 0x00
