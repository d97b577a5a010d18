"""A python-can bus between two processes on this host: CAN frames as UDP datagrams on 127/8.

Channel "127.0.0.1:<local>:<peer>", one `FRAME` datagram per frame, registered as
python-can's interface `exo4_udp`.  Loopback only; foreign or malformed datagrams are
dropped, and a frame sent while the peer is not listening is lost, as on a CAN bus.
"""

from __future__ import annotations

import ipaddress
import select
import socket
import struct
import time
from typing import Any

import can

__all__ = ["INTERFACE", "FRAME", "UdpBus", "parse_channel", "peer_channel", "free_ports"]

INTERFACE = "exo4_udp"            # the name in exo4_sim's can.interface entry point
FRAME = struct.Struct("<IBB8s")   # arbitration id, flags, dlc, data (zero-padded)
_EXTENDED, _REMOTE, _ERROR = 0x01, 0x02, 0x04
_LOOPBACK = ipaddress.ip_network("127.0.0.0/8")


def parse_channel(channel: Any) -> tuple[str, int, int]:
    """"127.0.0.1:<local port>:<peer port>" -> (address, local, peer); CanInitializationError
    naming what is wrong otherwise."""
    expected = "expected '127.x.y.z:<local port>:<peer port>'"
    parts = str(channel).split(":")
    if len(parts) != 3:
        raise can.CanInitializationError(f"{INTERFACE}: channel {channel!r}: {expected}")
    host = parts[0]
    try:
        addr = ipaddress.ip_address(host)
        local, peer = int(parts[1]), int(parts[2])
    except ValueError:
        raise can.CanInitializationError(f"{INTERFACE}: channel {channel!r}: {expected}"
                                         ) from None
    if addr.version != 4 or addr not in _LOOPBACK:
        raise can.CanInitializationError(f"{INTERFACE}: channel {channel!r}: the address "
                                         f"must be in 127.0.0.0/8 (this host only)")
    if not (1 <= local <= 65535 and 1 <= peer <= 65535) or local == peer:
        raise can.CanInitializationError(f"{INTERFACE}: channel {channel!r}: ports must be "
                                         f"two different numbers in 1..65535")
    return host, local, peer


def peer_channel(channel: str) -> str:
    """The channel the other end of `channel` opens (local and peer ports swapped)."""
    host, local, peer = parse_channel(channel)
    return f"{host}:{peer}:{local}"


def free_ports(n: int, host: str = "127.0.0.1") -> list[int]:
    """n UDP ports on `host` that are free now, for the channels of a test or a launch
    (another process may still take one before the bus binds it: the bus then refuses)."""
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    try:
        for s in socks:
            s.bind((parse_channel(f"{host}:1:2")[0], 0))   # refuses a host off 127/8
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def pack(msg: can.Message) -> bytes:
    """One frame as its datagram; CanOperationError for what a classic CAN frame cannot be."""
    limit = 0x1FFFFFFF if msg.is_extended_id else 0x7FF
    if msg.is_fd or msg.dlc > 8 or len(msg.data) > 8 or not 0 <= msg.arbitration_id <= limit:
        raise can.CanOperationError(f"{INTERFACE}: not a classic CAN frame: {msg}")
    flags = ((_EXTENDED if msg.is_extended_id else 0) | (_REMOTE if msg.is_remote_frame else 0)
             | (_ERROR if msg.is_error_frame else 0))
    return FRAME.pack(msg.arbitration_id, flags, msg.dlc, bytes(msg.data))


def unpack(data: bytes, *, channel: str) -> can.Message | None:
    """The frame in a datagram, or None if it is not one."""
    if len(data) != FRAME.size:
        return None
    can_id, flags, dlc, payload = FRAME.unpack(data)
    if dlc > 8 or flags & ~(_EXTENDED | _REMOTE | _ERROR):
        return None
    remote = bool(flags & _REMOTE)
    return can.Message(timestamp=time.time(), arbitration_id=can_id,
                       is_extended_id=bool(flags & _EXTENDED), is_remote_frame=remote,
                       is_error_frame=bool(flags & _ERROR), dlc=dlc,
                       data=b"" if remote else payload[:dlc], channel=channel)


class UdpBus(can.BusABC):
    """One end of a two-process CAN bus over UDP on 127/8 (docs/design/can_rig.udp_bus.md)."""

    def __init__(self, channel: str, can_filters: Any = None, **kwargs: Any) -> None:
        host, local, peer = parse_channel(channel)
        self.channel_info = f"{INTERFACE} {channel}"
        self._channel = str(channel)
        self._peer = (host, peer)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, local))
        except OSError as exc:
            self._sock.close()
            raise can.CanInitializationError(f"{INTERFACE}: channel {channel!r}: cannot "
                                             f"bind {host}:{local}: {exc}") from None
        self.dropped = 0      # datagrams that were not a frame from the peer
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        data = pack(msg)
        try:
            self._sock.sendto(data, self._peer)
        except ConnectionRefusedError:
            pass               # nobody listening: the frame is lost, as on a CAN bus
        except OSError as exc:
            raise can.CanOperationError(f"{INTERFACE} {self._channel}: send failed: {exc}"
                                        ) from None

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        try:
            ready, _, _ = select.select([self._sock], [], [], timeout)
            if not ready:
                return None, False
            data, sender = self._sock.recvfrom(64)
        except ConnectionRefusedError:
            return None, False     # an ICMP error of an earlier send: not a frame
        except (OSError, ValueError) as exc:     # ValueError: select on a closed socket
            raise can.CanOperationError(f"{INTERFACE} {self._channel}: receive failed: "
                                        f"{exc}") from None
        msg = unpack(data, channel=self._channel) if sender == self._peer else None
        if msg is None:
            self.dropped += 1
        return msg, False

    def fileno(self) -> int:
        return self._sock.fileno()

    def shutdown(self) -> None:
        super().shutdown()
        self._sock.close()

    @staticmethod
    def _detect_available_configs() -> list[Any]:
        return []              # the ports are chosen by whoever starts the two ends
