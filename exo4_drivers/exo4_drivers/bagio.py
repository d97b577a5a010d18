"""Trial bags on disk: a crash-tolerant rosbag2 writer and the recovery of a killed bag.

No rclpy here (the recorder node feeds it serialized CDR bytes); only rosbags, sqlite3
and the MCAP records of `mcap_bag`.

Format: rosbag2 metadata version 9 (Jazzy).  Storage `mcap` by default, as Jazzy's
rosbag2 records (Foxglove and PlotJuggler open it directly), or `sqlite3`:

- mcap: the `ros2` profile with every message definition as a schema (`ros2msg`), each
  channel's `offered_qos_profiles` and `topic_type_hash` (RIHS01) and the `rosbag2`
  serialized-metadata record, as rosbag2 Jazzy writes them (`mcap_bag`); `flush()`
  closes the open chunk and flushes the file.
- sqlite3: messages go into one open transaction and `flush()` commits it; WAL mode with
  synchronous=NORMAL (rosbag2's "resilient" preset).

Either way `flush()` runs every `FlushPolicy.period` s (the node's timer) or every
`FlushPolicy.max_messages` messages, whichever comes first, and what it wrote survives
the death of the process (it is in the OS page cache; not a power cut): after a SIGKILL
at most `max_messages` messages or `period` s of data are lost.

A killed bag has no metadata.yaml (an MCAP file also lacks its summary and footer; a
sqlite3 database may hold its newest data in the -wal file, which rosbags' reader does
not see).  `reindex_bag()` recovers it: an MCAP file is rewritten from its complete
chunks, a database has its WAL replayed and goes back to a rollback journal; then
metadata.yaml is written from the contents, the trial metadata and the parameter
snapshot included.  ros2 CLI equivalent on a full ROS install: `ros2 bag reindex BAG`
(metadata only).

A closed bag is a normal rosbag2 bag: `ros2 bag info`, `ros2 bag play`,
`rosbags.rosbag2.Reader` and, for mcap, the MCAP project's own readers open it.  Trial
metadata and parameter snapshots are std_msgs/String JSON messages on
`<ns>/trial/metadata` and `<ns>/trial/parameters`.  metadata.yaml's `custom_data` holds
the last trial metadata under `exo4.trial` and, under `exo4.parameters`, all parameter
snapshots merged (`merge_parameter_snapshots`: each node's newest parameters, and the
list of snapshots taken).
"""

from __future__ import annotations

import json
import math
import sqlite3
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Final, Literal

import yaml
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
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from . import mcap_bag
from .errors import DriversError

__all__ = [
    "BAG_VERSION", "STORAGE_ID", "STORAGE_IDS", "STRING_TYPE", "CUSTOM_TRIAL", "CUSTOM_PARAMETERS",
    "METADATA_TOPIC", "PARAMETERS_TOPIC", "BagError", "FlushPolicy", "TrialBagWriter",
    "fresh_bag_path", "qos", "jazzy_typestore", "reindex_bag", "merge_parameter_snapshots",
]

BAG_VERSION: Final[Literal[9]] = 9  # rosbag2 metadata version of Jazzy
STORAGE_ID = "mcap"                 # the default storage, as Jazzy's rosbag2
STORAGE_IDS = ("mcap", "sqlite3")
STRING_TYPE = "std_msgs/msg/String"
CUSTOM_TRIAL = "exo4.trial"         # custom_data key: the trial metadata JSON
CUSTOM_PARAMETERS = "exo4.parameters"   # custom_data key: the last parameter snapshot JSON
METADATA_TOPIC = "trial/metadata"   # relative to the recorder's namespace
PARAMETERS_TOPIC = "trial/parameters"

_CUSTOM_KEY_OF_TOPIC = {METADATA_TOPIC: CUSTOM_TRIAL, PARAMETERS_TOPIC: CUSTOM_PARAMETERS}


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
    of `period` s, are lost by a kill (see the module docstring).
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
        key = _custom_key(conn.topic)
        if key == CUSTOM_PARAMETERS:
            self._snapshots.append(_parse_json(text))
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


def merge_parameter_snapshots(snapshots: Sequence[Any]) -> dict[str, Any]:
    """One view of a trial's parameter snapshots (oldest first): each node's newest
    parameters under "nodes", and what each snapshot held under "snapshots".

    A snapshot is {"when", "stamp_ns", "nodes": {node: {param: value}}, "unreachable"};
    entries that are not JSON objects are skipped.
    """
    nodes: dict[str, Any] = {}
    log: list[dict[str, Any]] = []
    for snap in snapshots:
        if not isinstance(snap, Mapping):
            continue
        held = snap.get("nodes", {})
        if isinstance(held, Mapping):
            nodes.update(held)
        log.append({"when": snap.get("when"), "stamp_ns": snap.get("stamp_ns"),
                    "nodes": sorted(held) if isinstance(held, Mapping) else [],
                    "unreachable": list(snap.get("unreachable", []))})
    return {"nodes": dict(sorted(nodes.items())), "snapshots": log}


def _parse_json(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return None


def _custom_key(topic: str) -> str | None:
    """The custom_data key of a recorder-written topic (matched on its relative tail)."""
    for tail, key in _CUSTOM_KEY_OF_TOPIC.items():
        if topic == "/" + tail or topic.endswith("/" + tail):
            return key
    return None


def reindex_bag(path: str | Path, *, typestore: Typestore | None = None) -> Path:
    """Recover a bag whose recorder was killed: replay the WAL, write metadata.yaml.

    Returns the path of the written metadata.yaml.  BagError if `path` is no bag
    directory, already has a metadata.yaml (it was closed properly), or its database is
    damaged.  Safe to run once the recorder is dead; never run it on a bag being recorded.
    """
    bag = Path(path)
    if not bag.is_dir():
        raise BagError(f"{bag}: expected a bag directory")
    meta = bag / "metadata.yaml"
    if meta.exists():
        raise BagError(f"{bag} has a metadata.yaml already: it was closed properly, "
                       f"there is nothing to recover")
    ts = typestore if typestore is not None else jazzy_typestore()
    mcaps = sorted(bag.glob("*.mcap"))
    if mcaps:
        return _reindex_mcap(bag, mcaps, ts)
    dbs = sorted(bag.glob("*.db3"))
    if len(dbs) != 1:
        raise BagError(f"{bag}: expected exactly one .mcap or .db3 file, found "
                       f"{[d.name for d in dbs]}")
    db = dbs[0]
    try:
        # A read-write connection replays a -wal file (or rolls back a hot journal).
        conn = sqlite3.connect(db)
    except sqlite3.Error as exc:
        raise BagError(f"{db}: cannot open the database: {exc}") from exc
    try:
        conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        conn.execute("PRAGMA journal_mode=DELETE")
        check = conn.execute("PRAGMA quick_check").fetchone()[0]
        if check != "ok":
            raise BagError(f"{db}: the database is damaged ({check})")
        topics = conn.execute(
            "SELECT id, name, type, serialization_format, offered_qos_profiles, "
            "type_description_hash FROM topics ORDER BY id").fetchall()
        counts = dict(conn.execute(
            "SELECT topic_id, COUNT(*) FROM messages GROUP BY topic_id").fetchall())
        t_min, t_max, total = conn.execute(
            "SELECT MIN(timestamp), MAX(timestamp), COUNT(*) FROM messages").fetchone()
        custom: dict[str, str] = {}
        for tid, name, msgtype, *_ in topics:
            key = _custom_key(name)
            if key is None or msgtype != STRING_TYPE:
                continue
            texts = [str(ts.deserialize_cdr(bytes(row[0]), STRING_TYPE).data)  # type: ignore
                     for row in conn.execute("SELECT data FROM messages WHERE topic_id = ? "
                                             "ORDER BY timestamp, id", (tid,))]
            if not texts:
                continue
            if key == CUSTOM_PARAMETERS:
                merged = merge_parameter_snapshots([_parse_json(t) for t in texts])
                custom[key] = json.dumps(merged, sort_keys=True)
            else:
                custom[key] = texts[-1]
        info = _metadata(db.name, topics, counts, t_min, t_max, total, custom)
        inner = yaml.safe_dump(info["rosbag2_bagfile_information"], default_flow_style=False)
        conn.execute("INSERT INTO metadata(metadata_version, metadata) VALUES(?, ?)",
                     (BAG_VERSION, inner.strip()))
        conn.commit()
    except sqlite3.Error as exc:
        raise BagError(f"{db}: cannot recover the database: {exc}") from exc
    finally:
        conn.close()
    tmp = meta.with_suffix(".yaml.tmp")
    tmp.write_text(yaml.safe_dump(info, default_flow_style=False), "utf8")
    tmp.replace(meta)
    return meta


def _reindex_mcap(bag: Path, files: list[Path], ts: Typestore) -> Path:
    """Rewrite a killed MCAP bag from its complete chunks (module docstring)."""
    if len(files) != 1:
        raise BagError(f"{bag}: expected exactly one .mcap file, found "
                       f"{[f.name for f in files]}")
    src = files[0]
    try:
        content = mcap_bag.read_records(src)
    except (OSError, mcap_bag.McapBagError) as exc:
        raise BagError(f"{src}: cannot recover: {exc}") from exc
    work = bag.parent / f".{bag.name}.reindex"
    if work.exists():
        raise BagError(f"{work} exists: an earlier reindex did not finish; remove it")
    work.mkdir()
    out_path = work / bag.name
    try:
        with TrialBagWriter(out_path, storage="mcap", typestore=ts) as out:
            handles: dict[int, int] = {}
            for cid, ch in content.channels.items():
                qos = parse_qos(ch.metadata.get("offered_qos_profiles", "") or "[]")
                handles[cid] = out.add_topic(ch.topic, ch.msgtype, offered_qos=tuple(qos))
            for cid, stamp, data in content.messages:
                if cid not in handles:
                    continue
                ch = content.channels[cid]
                if ch.msgtype == STRING_TYPE and _custom_key(ch.topic) is not None:
                    text = str(ts.deserialize_cdr(data, STRING_TYPE).data)  # type: ignore
                    out.write_text(handles[cid], stamp, text)
                else:
                    out.write(handles[cid], stamp, data)
        written = out_path / f"{bag.name}.mcap"
        written.replace(bag / written.name)
        if src.name != written.name:
            src.unlink()
        (out_path / "metadata.yaml").replace(bag / "metadata.yaml")
    except (BagError, OSError, KeyError) as exc:
        raise BagError(f"{bag}: cannot rewrite the recovered bag: {exc}") from exc
    finally:
        for leftover in sorted(work.rglob("*"), reverse=True):
            leftover.unlink() if leftover.is_file() else leftover.rmdir()
        work.rmdir()
    return bag / "metadata.yaml"


def _metadata(db_name: str, topics: list[tuple[Any, ...]], counts: Mapping[int, int],
              t_min: int | None, t_max: int | None, total: int,
              custom: Mapping[str, str]) -> dict[str, Any]:
    """metadata.yaml (version 9) in the layout rosbags' Writer.close writes."""
    start = int(t_min) if t_min is not None else 0
    duration = int(t_max) - start if t_max is not None else 0
    return {
        "rosbag2_bagfile_information": {
            "version": BAG_VERSION,
            "storage_identifier": "sqlite3",   # the layout of a recovered database
            "relative_file_paths": [db_name],
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": int(total),
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": name,
                        "type": msgtype,
                        "serialization_format": fmt,
                        "offered_qos_profiles": dump_qos_v9(parse_qos(qos_text)),
                        "type_description_hash": digest,
                    },
                    "message_count": int(counts.get(tid, 0)),
                }
                for tid, name, msgtype, fmt, qos_text, digest in topics
            ],
            "compression_format": "",
            "compression_mode": "",
            "files": [{
                "path": db_name,
                "starting_time": {"nanoseconds_since_epoch": start},
                "duration": {"nanoseconds": duration},
                "message_count": int(total),
            }],
            "custom_data": dict(custom) or None,
            "ros_distro": "rosbags",
        },
    }
