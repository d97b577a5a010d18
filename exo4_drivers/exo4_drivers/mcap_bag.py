"""MCAP storage for trial bags: rosbag2 Jazzy's record layout, chunk flushes, killed-file recovery.

`Rosbag2McapWriter` adds each channel's `topic_type_hash` (RIHS01); `flush(storage)`
closes the open chunk; `read_records` reads a killed file up to its last complete chunk.
No rclpy here.  What is and is not written: docs/design/mcap_bag.md.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path

from rosbags.interfaces import Connection, ConnectionExtRosbag2
from rosbags.rosbag2.storage_mcap import (
    Channel,
    McapWriter,
    write_channel,
    write_string,
)

from .errors import DriversError

__all__ = ["MAGIC", "McapBagError", "Rosbag2McapWriter", "McapChannel", "McapContent",
           "flush", "read_records"]

MAGIC = b"\x89MCAP0\r\n"
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x03, 0x04, 0x05, 0x06
_OP_FOOTER, _OP_DATA_END = 0x02, 0x0F


class McapBagError(DriversError):
    """An MCAP file cannot be read as a trial bag."""


class Rosbag2McapWriter(McapWriter):
    """rosbags' McapWriter with rosbag2 Jazzy's channel metadata (topic_type_hash)."""

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        metadata = BytesIO()
        for key, value in (("offered_qos_profiles", offered_qos_profiles),
                           ("topic_type_hash", connection.digest)):
            write_string(metadata, key)
            write_string(metadata, value)
        ext = connection.ext
        fmt = ext.serialization_format if isinstance(ext, ConnectionExtRosbag2) else "cdr"
        self.channels.append(Channel(connection.id, connection.msgtype, connection.topic,
                                     fmt, metadata.getvalue()))
        self.channel_stats[connection.id] = 0
        write_channel(self.chunk.bio, self.channels[-1], self.schemas)


def flush(storage: McapWriter) -> None:
    """Close the open chunk (if it holds anything) and flush the file to the OS."""
    if storage.chunk.bio.tell():
        storage.close_chunk()
    storage.bio.flush()


@dataclass(frozen=True)
class McapChannel:
    """A channel of a recovered file."""

    id: int
    topic: str
    msgtype: str
    encoding: str
    metadata: dict[str, str]


@dataclass
class McapContent:
    """What a (possibly truncated) MCAP file holds: channels and messages in file order."""

    channels: dict[int, McapChannel]
    messages: list[tuple[int, int, bytes]]    # (channel id, log time ns, CDR data)
    complete: bool                            # the file ends with its footer


def _u16(b: bytes, o: int) -> tuple[int, int]:
    return struct.unpack_from("<H", b, o)[0], o + 2


def _u32(b: bytes, o: int) -> tuple[int, int]:
    return struct.unpack_from("<I", b, o)[0], o + 4


def _u64(b: bytes, o: int) -> tuple[int, int]:
    return struct.unpack_from("<Q", b, o)[0], o + 8


def _str(b: bytes, o: int) -> tuple[str, int]:
    n, o = _u32(b, o)
    return b[o:o + n].decode(), o + n


def _records(data: bytes) -> Iterator[tuple[int, bytes]]:
    """(opcode, body) of every complete record; stops at a truncated one."""
    o = 0
    while o + 9 <= len(data):
        op = data[o]
        n = struct.unpack_from("<Q", data, o + 1)[0]
        if o + 9 + n > len(data):
            return
        yield op, data[o + 9:o + 9 + n]
        o += 9 + n


def _inner(op: int, body: bytes, schemas: dict[int, str], content: McapContent) -> None:
    if op == _OP_SCHEMA:
        sid, o = _u16(body, 0)
        name, o = _str(body, o)
        schemas[sid] = name
    elif op == _OP_CHANNEL:
        cid, o = _u16(body, 0)
        sid, o = _u16(body, o)
        topic, o = _str(body, o)
        enc, o = _str(body, o)
        size, o = _u32(body, o)
        end, meta = o + size, {}
        while o < end:
            key, o = _str(body, o)
            meta[key], o = _str(body, o)
        content.channels[cid] = McapChannel(cid, topic, schemas.get(sid, ""), enc, meta)
    elif op == _OP_MESSAGE:
        cid, o = _u16(body, 0)
        _, o = _u32(body, o)
        log_time, o = _u64(body, o)
        content.messages.append((cid, log_time, body[o + 8:]))


def read_records(path: Path) -> McapContent:
    """Channels and messages of an MCAP file, up to its last complete record (chunks
    uncompressed, as the trial recorder writes them)."""
    data = path.read_bytes()
    if not data.startswith(MAGIC):
        raise McapBagError(f"{path}: not an MCAP file (no magic)")
    content = McapContent(channels={}, messages=[], complete=False)
    schemas: dict[int, str] = {}
    for op, body in _records(data[len(MAGIC):]):
        if op == _OP_CHUNK:
            o = 8 + 8 + 8 + 4
            compression, o = _str(body, o)
            size, o = _u64(body, o)
            if compression:
                raise McapBagError(f"{path}: compressed chunks ({compression}) are not "
                                   f"recovered")
            for iop, ibody in _records(body[o:o + size]):
                _inner(iop, ibody, schemas, content)
        elif op in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE):
            _inner(op, body, schemas, content)
        elif op in (_OP_DATA_END, _OP_FOOTER):
            content.complete = True
            break
    return content
