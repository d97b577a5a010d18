"""The two-process CAN bus over UDP on 127/8 (exo4_sim.can_rig.udp_bus): frames round-trip
with their flags, error frames pass, recv times out, what is not a frame from the peer is
dropped, and a channel off this host is refused."""

from __future__ import annotations

import socket
from collections.abc import Iterator

import can
import pytest
from exo4_sim.can_rig.udp_bus import (
    FRAME,
    INTERFACE,
    UdpBus,
    free_ports,
    parse_channel,
    peer_channel,
)

WAIT = 10.0      # s, only ends a hung test


@pytest.fixture
def pair() -> Iterator[tuple[can.BusABC, can.BusABC]]:
    a, b = free_ports(2)
    channel = f"127.0.0.1:{a}:{b}"
    # By name, through the can.interface entry point, as drive_io's backend opens it.
    one = can.Bus(interface=INTERFACE, channel=channel, bitrate=1_000_000)
    other = can.Bus(interface=INTERFACE, channel=peer_channel(channel))
    yield one, other
    one.shutdown()
    other.shutdown()


FRAMES = [
    can.Message(arbitration_id=0x80, data=b"", is_extended_id=False),
    can.Message(arbitration_id=0x181, data=bytes(range(8)), is_extended_id=False),
    can.Message(arbitration_id=0x1ABCDEF0, data=b"\x01\x02\x03", is_extended_id=True),
    can.Message(arbitration_id=0x701, is_remote_frame=True, dlc=1, is_extended_id=False),
    can.Message(arbitration_id=0x040, data=b"\x00\x30", is_error_frame=True,
                is_extended_id=False),
]


def test_frames_round_trip_both_ways(pair: tuple[can.BusABC, can.BusABC]) -> None:
    """Every kind of frame arrives equal, in order (id, extended, remote, error, dlc, data),
    in both directions."""
    one, other = pair
    assert isinstance(one, UdpBus)
    for sender, receiver in ((one, other), (other, one)):
        for m in FRAMES:
            sender.send(m)
        got = [receiver.recv(WAIT) for _ in FRAMES]
        for sent, rx in zip(FRAMES, got, strict=True):
            assert rx is not None
            assert rx.equals(sent, timestamp_delta=None, check_channel=False), (sent, rx)


def test_recv_times_out_with_none(pair: tuple[can.BusABC, can.BusABC]) -> None:
    """No frame: recv(timeout) returns None (and recv(0) at once)."""
    one, _ = pair
    assert one.recv(0.05) is None
    assert one.recv(0) is None


def test_datagrams_that_are_not_frames_from_the_peer_are_dropped(
        pair: tuple[can.BusABC, can.BusABC]) -> None:
    """A datagram from a third socket, a short one and one with unknown flags are dropped;
    the frame after them arrives."""
    one, other = pair
    assert isinstance(one, UdpBus) and isinstance(other, UdpBus)
    stray = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        stray.bind(("127.0.0.1", 0))
        stray.sendto(FRAME.pack(0x181, 0, 1, b"\x01" * 8), one._sock.getsockname())
    finally:
        stray.close()
    other._sock.sendto(b"\x00" * (FRAME.size - 1), one._sock.getsockname())
    other._sock.sendto(FRAME.pack(0x181, 0x80, 1, b"\x01" * 8), one._sock.getsockname())
    other.send(can.Message(arbitration_id=0x182, data=b"\x02", is_extended_id=False))
    rx = one.recv(WAIT)
    assert rx is not None and rx.arbitration_id == 0x182
    assert one.dropped == 3


def test_send_with_nobody_listening_loses_the_frame() -> None:
    """The peer's port is closed (its process died): send() neither raises nor blocks."""
    a, b = free_ports(2)
    bus = UdpBus(f"127.0.0.1:{a}:{b}")
    try:
        for _ in range(3):
            bus.send(can.Message(arbitration_id=0x80, data=b"", is_extended_id=False))
        assert bus.recv(0.05) is None
    finally:
        bus.shutdown()


def test_not_a_classic_frame_is_refused(pair: tuple[can.BusABC, can.BusABC]) -> None:
    """An 11-bit id above 0x7FF or a CAN FD frame: CanOperationError, nothing sent."""
    one, other = pair
    with pytest.raises(can.CanOperationError, match="not a classic CAN frame"):
        one.send(can.Message(arbitration_id=0x800, data=b"", is_extended_id=False))
    with pytest.raises(can.CanOperationError, match="not a classic CAN frame"):
        one.send(can.Message(arbitration_id=0x10, data=bytes(12), is_fd=True,
                             is_extended_id=False))
    assert other.recv(0.05) is None


@pytest.mark.parametrize(("channel", "why"), [
    ("10.0.0.1:5000:5001", "must be in 127.0.0.0/8"),
    ("0.0.0.0:5000:5001", "must be in 127.0.0.0/8"),
    ("::1:5000:5001", "expected '127"),
    ("localhost:5000:5001", "expected '127"),
    ("127.0.0.1:5000", "expected '127"),
    ("127.0.0.1:5000:5000", "two different numbers"),
    ("127.0.0.1:0:5001", "two different numbers"),
    ("127.0.0.1:5000:70000", "two different numbers"),
])
def test_bad_channel_is_refused_in_one_line(channel: str, why: str) -> None:
    """Anything but two ports on a 127/8 address: CanInitializationError naming it."""
    with pytest.raises(can.CanInitializationError, match=why):
        can.Bus(interface=INTERFACE, channel=channel)


def test_a_port_in_use_is_refused() -> None:
    """The local port is bound already: CanInitializationError naming it."""
    a, b = free_ports(2)
    bus = UdpBus(f"127.0.0.1:{a}:{b}")
    try:
        with pytest.raises(can.CanInitializationError, match=f"cannot bind 127.0.0.1:{a}"):
            UdpBus(f"127.0.0.1:{a}:{b}")
    finally:
        bus.shutdown()


def test_peer_channel_mirrors_the_ports() -> None:
    """The other end binds the peer port and sends to the local one."""
    assert peer_channel("127.0.0.2:4000:4001") == "127.0.0.2:4001:4000"
    assert parse_channel("127.0.0.2:4000:4001") == ("127.0.0.2", 4000, 4001)
