"""Recovery of a bag whose recorder was killed (no metadata.yaml).

An MCAP file is rewritten from its complete chunks; a sqlite3 database has its WAL
replayed and goes back to a rollback journal.  Then metadata.yaml is written from the
contents, trial metadata and merged parameter snapshots included.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.typesys.store import Typestore

from .. import mcap_bag
from .snapshots import CUSTOM_PARAMETERS, custom_key, merge_parameter_snapshots, parse_json
from .writer import BAG_VERSION, STRING_TYPE, BagError, TrialBagWriter, jazzy_typestore

__all__ = ["reindex_bag"]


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
            key = custom_key(name)
            if key is None or msgtype != STRING_TYPE:
                continue
            texts = [str(ts.deserialize_cdr(bytes(row[0]), STRING_TYPE).data)  # type: ignore
                     for row in conn.execute("SELECT data FROM messages WHERE topic_id = ? "
                                             "ORDER BY timestamp, id", (tid,))]
            if not texts:
                continue
            if key == CUSTOM_PARAMETERS:
                merged = merge_parameter_snapshots([parse_json(t) for t in texts])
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
    """Rewrite a killed MCAP bag from its complete chunks (docs/design/bagio.md)."""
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
                if ch.msgtype == STRING_TYPE and custom_key(ch.topic) is not None:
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
