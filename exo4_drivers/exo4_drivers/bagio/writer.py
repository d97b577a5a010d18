"""A crash-tolerant rosbag2 writer (metadata version 9, storage mcap or sqlite3).

Fed serialized CDR bytes (no rclpy).  `flush()` runs every `FlushPolicy.period` s or
every `FlushPolicy.max_messages` messages, so a SIGKILL loses at most that much; the
storage details are in docs/design/bagio.md.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Final, Literal

from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from .. import mcap_bag
from ..errors import DriversError
from .snapshots import CUSTOM_PARAMETERS, custom_key, merge_parameter_snapshots, parse_json

__all__ = ["BAG_VERSION", "STORAGE_ID", "STORAGE_IDS", "STRING_TYPE", "BagError",
           "FlushPolicy", "TrialBagWriter", "fresh_bag_path", "qos", "jazzy_typestore"]

BAG_VERSION: Final[Literal[9]] = 9  # rosbag2 metadata version of Jazzy
STORAGE_ID = "mcap"                 # the default storage, as Jazzy's rosbag2
STORAGE_IDS = ("mcap", "sqlite3")
STRING_TYPE = "std_msgs/msg/String"


class BagError(DriversError):
    """A bag cannot be created, written, closed or recovered as asked."""


class _Writer(Writer):
    """rosbags' Writer with rosbag2 Jazzy's MCAP records (`mcap_bag`)."""

    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS,
                       StoragePlugin.MCAP: mcap_bag.Rosbag2McapWriter}


def jazzy_typestore() -> Typestore:
    """rosbags' type store of ROS 2 Jazzy's standard messages (definitions and RIHS01)."""
    return get_typestore(Stores.ROS2_JAZZY)


@dataclass(frozen=True)
class FlushPolicy:
    """When the writer commits: every `period` s or every `max_messages` messages.

    This is also the SIGKILL loss bound: at most `max_messages` messages, or the messages
    of `period` s, are lost by a kill (docs/design/bagio.md).
    """

    period: float = 0.25       # s. ASSUMPTION: 4 commits/s cost ~1 ms each at 10 kHz in
                               # total (measured), and a kill loses a quarter second
    max_messages: int = 2500   # messages; 0.25 s of the 10 topics at 1 kHz

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period) and self.period > 0):
            raise BagError(f"FlushPolicy.period: expected a time > 0 s, got {self.period}")
        if self.max_messages < 1:
            raise BagError(f"FlushPolicy.max_messages: expected >= 1, got {self.max_messages}")

    def describe(self) -> str:
        """The SIGKILL loss bound in words, for logs and docs."""
        return (f"a SIGKILL loses at most the messages received since the last commit: "
                f"<= {self.max_messages} messages or <= {self.period:g} s of data")


def qos(*, reliable: bool = True, depth: int = 10, transient_local: bool = False) -> Qos:
    """A rosbags QoS record (the offered profile stored with a topic, for `ros2 bag play`)."""
    zero = QosTime(0, 0)
    return Qos(
        QosHistory.KEEP_LAST, depth,
        QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
        zero, zero, QosLiveliness.AUTOMATIC, zero, False,
    )


def fresh_bag_path(path: str | Path, *, numbered: bool = False) -> Path:
    """`path` if nothing is there; else, with `numbered`, the first free `path_1`, `path_2`...

    Without `numbered` an existing path is a BagError: a bag is never overwritten.
    """
    p = Path(path)
    if not p.exists():
        return p
    if not numbered:
        raise BagError(f"{p} exists already; refusing to overwrite a bag (pick another "
                       f"output path, or ask for a fresh numbered name)")
    for k in range(1, 10000):
        cand = p.with_name(f"{p.name}_{k}")
        if not cand.exists():
            return cand
    raise BagError(f"no free numbered name next to {p} (tried {p.name}_1 .. _9999)")


class TrialBagWriter:
    """A rosbag2 writer (version 9, mcap or sqlite3) from serialized messages, flushed
    periodically.

    Use from one thread (sqlite3 connections are bound to their thread).  Usage::

        with TrialBagWriter(path) as bag:          # creates the directory, never overwrites
            h = bag.add_topic("/exo4/joint_states", "sensor_msgs/msg/JointState")
            bag.write(h, t_ns, cdr_bytes)
            bag.flush_if_due(time.monotonic())
        # leaving the block closes the bag: final commit, metadata.yaml
    """

    def __init__(self, path: str | Path, *, flush: FlushPolicy | None = None,
                 typestore: Typestore | None = None, storage: str = STORAGE_ID) -> None:
        self._path = Path(path)
        if self._path.exists():
            raise BagError(f"{self._path} exists already; refusing to overwrite a bag")
        if storage not in STORAGE_IDS:
            raise BagError(f"storage {storage!r}: expected one of {list(STORAGE_IDS)}")
        self._storage_id = storage
        self._policy = flush if flush is not None else FlushPolicy()
        self._typestore = typestore if typestore is not None else jazzy_typestore()
        self._writer: Writer | None = None
        self._storage: Sqlite3Writer | McapWriter | None = None
        self._connections: list[Connection] = []
        self._counts: list[int] = []
        self._committed: list[int] = []
        self._pending = 0
        self._last_flush: float | None = None
        self._custom: dict[str, str] = {}
        self._snapshots: list[Any] = []
        self._closed = False

    # -- properties -----------------------------------------------------------------

    @property
    def path(self) -> Path:
        """The bag directory."""
        return self._path

    @property
    def policy(self) -> FlushPolicy:
        """The commit policy (and SIGKILL loss bound)."""
        return self._policy

    @property
    def storage_id(self) -> str:
        """"mcap" or "sqlite3"."""
        return self._storage_id

    @property
    def is_open(self) -> bool:
        """True between `open()` and `close()`/`abort()`."""
        return self._writer is not None

    @property
    def topics(self) -> tuple[str, ...]:
        """The registered topic names, in handle order."""
        return tuple(c.topic for c in self._connections)

    def counts(self) -> dict[str, int]:
        """Messages written per topic (committed or pending)."""
        return {c.topic: n for c, n in zip(self._connections, self._counts, strict=True)}

    def committed_counts(self) -> dict[str, int]:
        """Messages per topic that are committed, i.e. would survive a SIGKILL now."""
        return {c.topic: n for c, n in zip(self._connections, self._committed, strict=True)}

    @property
    def pending(self) -> int:
        """Messages written since the last commit."""
        return self._pending

    # -- life cycle -----------------------------------------------------------------

    def open(self) -> None:
        """Create the bag directory and database (BagError if the path exists)."""
        if self._writer is not None or self._closed:
            raise BagError(f"{self._path}: open() called twice")
        mcap = self._storage_id == "mcap"
        writer = _Writer(self._path, version=BAG_VERSION,
                         storage_plugin=StoragePlugin.MCAP if mcap else StoragePlugin.SQLITE3)
        try:
            writer.open()
        except (WriterError, FileExistsError) as exc:
            raise BagError(f"{self._path}: {exc} (refusing to overwrite a bag)") from exc
        storage = writer.storage
        if mcap:
            if not isinstance(storage, mcap_bag.Rosbag2McapWriter):
                writer.abort()
                raise BagError("rosbags' MCAP storage changed; exo4 needs rosbags 0.11.x")
        else:
            if not isinstance(storage, Sqlite3Writer) or not hasattr(storage, "conn"):
                writer.abort()
                raise BagError("rosbags' sqlite3 storage changed (no .conn); periodic "
                               "commits need rosbags 0.11.x")
            storage.conn.commit()
            # WAL + NORMAL: commits append without fsync, a killed process loses no commit.
            storage.conn.execute("PRAGMA journal_mode=WAL")
            storage.conn.execute("PRAGMA synchronous=NORMAL")
        self._writer, self._storage = writer, storage

    def add_topic(self, topic: str, msgtype: str, *, offered_qos: tuple[Qos, ...] = (),
                  ) -> int:
        """Register a topic (absolute name) of a ROS 2 type; returns its handle for `write`."""
        writer = self._require_open()
        if not topic.startswith("/"):
            raise BagError(f"topic {topic!r}: expected an absolute (resolved) name")
        if topic in self.topics:
            raise BagError(f"topic {topic!r} is registered already")
        if msgtype not in self._typestore.types:
            raise BagError(f"topic {topic!r}: type {msgtype!r} is not in rosbags' Jazzy "
                           f"type store; cannot write its definition into the bag")
        conn = writer.add_connection(topic, msgtype, typestore=self._typestore,
                                     offered_qos_profiles=list(offered_qos))
        self._connections.append(conn)
        self._counts.append(0)
        self._committed.append(0)
        self._commit()  # a topic list on disk from the start, even if killed right away
        return len(self._connections) - 1

    def write(self, handle: int, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Write one serialized (CDR) message received at `timestamp_ns` (ns since epoch)."""
        writer = self._require_open()
        if not 0 <= handle < len(self._connections):
            raise BagError(f"write: unknown topic handle {handle}")
        writer.write(self._connections[handle], int(timestamp_ns), data)
        self._counts[handle] += 1
        self._pending += 1
        if self._pending >= self._policy.max_messages:
            self.flush()

    def write_text(self, handle: int, timestamp_ns: int, text: str) -> None:
        """Write a std_msgs/String; on `trial/metadata` / `trial/parameters` also keep it
        for custom_data.  Committed at once: metadata must survive a kill."""
        conn = self._connections[handle] if 0 <= handle < len(self._connections) else None
        if conn is None or conn.msgtype != STRING_TYPE:
            raise BagError(f"write_text: handle {handle} is not a {STRING_TYPE} topic")
        msg = self._typestore.types[STRING_TYPE](data=text)
        self.write(handle, timestamp_ns, self._typestore.serialize_cdr(msg, STRING_TYPE))
        key = custom_key(conn.topic)
        if key == CUSTOM_PARAMETERS:
            self._snapshots.append(parse_json(text))
            self._custom[key] = json.dumps(merge_parameter_snapshots(self._snapshots),
                                           sort_keys=True)
        elif key is not None:
            self._custom[key] = text
        self.flush()

    def write_json(self, handle: int, timestamp_ns: int, obj: Any) -> None:
        """`write_text` of `obj` as JSON (sorted keys)."""
        self.write_text(handle, timestamp_ns, json.dumps(obj, sort_keys=True))

    def set_custom_data(self, key: str, value: str) -> None:
        """An extra custom_data entry of metadata.yaml (strings only, as rosbag2 wants)."""
        if not isinstance(value, str):
            raise BagError(f"custom_data {key!r}: expected a string, got {type(value)}")
        self._custom[key] = value

    def flush_if_due(self, now: float) -> bool:
        """Commit if `period` s passed since the last commit (`now`: a monotonic clock, s)."""
        if self._last_flush is None:
            self._last_flush = now
            return False
        if now - self._last_flush < self._policy.period:
            return False
        self._last_flush = now
        self.flush()
        return True

    def flush(self) -> None:
        """Commit every message written so far (they now survive a SIGKILL)."""
        self._require_open()
        self._commit()

    def close(self) -> Path:
        """Commit, write metadata.yaml (custom_data included) and close; returns the path."""
        writer = self._require_open()
        assert self._storage is not None
        self._commit()
        if isinstance(self._storage, Sqlite3Writer):
            # Back to a rollback journal: one self-contained file read-only readers open.
            self._storage.conn.execute("PRAGMA journal_mode=DELETE")
        for key, value in self._custom.items():
            writer.set_custom_data(key, value)
        writer.close()
        self._writer = self._storage = None
        self._closed = True
        return self._path

    def abort(self) -> None:
        """Close without committing pending messages or writing metadata.yaml."""
        writer, self._writer, self._storage = self._writer, None, None
        self._closed = True
        if writer is not None:
            writer.abort()

    def __enter__(self) -> TrialBagWriter:
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._writer is None:
            return
        if exc is None:
            self.close()
            return
        # On an error the received data is still worth keeping: close if it can be done.
        try:
            self.close()
        except Exception:
            self.abort()

    # -- internals ------------------------------------------------------------------

    def _require_open(self) -> Writer:
        if self._writer is None:
            raise BagError(f"{self._path}: the bag is not open")
        return self._writer

    def _commit(self) -> None:
        assert self._storage is not None
        if isinstance(self._storage, Sqlite3Writer):
            self._storage.conn.commit()
        else:
            mcap_bag.flush(self._storage)
        self._committed = list(self._counts)
        self._pending = 0

