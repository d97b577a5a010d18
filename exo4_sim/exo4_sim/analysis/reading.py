"""Reading a trial bag: the force, current, position and metadata topics as time series.

rosbags alone (no ROS install needed); one time source per trial (header stamps when all
are valid, else the bag's receive times), t = 0 at the trial's first sample.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rosbags.interfaces import Connection
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from exo4_description import topics

from ..errors import SimError

__all__ = ["METADATA_TOPIC", "AnalysisError", "Series", "TrialData", "read_trial"]

Vec = NDArray[np.float64]

METADATA_TOPIC = "trial/metadata"
_TYPES = {
    **{t: topics.TYPES[t] for t in (topics.LOWER_ARM_FORCE, topics.CURRENT_COMMAND,
                                    topics.HUMAN_POSITION_ESTIMATE, topics.TRUE_HUMAN_POSITION)},
    METADATA_TOPIC: "std_msgs/msg/String",
}

_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


class AnalysisError(SimError):
    """A bag cannot be analysed: missing, unreadable, a topic missing or malformed."""


@dataclass(frozen=True)
class Series:
    """Samples of one topic: t (N,) s from the trial's start, strictly increasing;
    values (N, m)."""

    t: Vec
    values: Vec

    def __post_init__(self) -> None:
        t = np.array(self.t, dtype=np.float64)
        v = np.array(self.values, dtype=np.float64)
        if t.ndim != 1 or v.ndim != 2 or v.shape[0] != t.size:
            raise AnalysisError(f"Series: expected t (N,) and values (N, m), got {t.shape} "
                                f"and {v.shape}")
        if t.size > 1 and np.any(np.diff(t) <= 0):
            raise AnalysisError("Series: sample times must increase strictly")
        t.setflags(write=False)
        v.setflags(write=False)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "values", v)

    def window(self, start: float) -> Series:
        """The samples at t >= start."""
        keep = self.t >= start
        return Series(self.t[keep], self.values[keep])


@dataclass(frozen=True)
class TrialData:
    """What one bag holds for the analysis."""

    bag: Path
    label: str
    namespace: str
    metadata: Mapping[str, Any]
    time_source: str              # "header" or "bag"
    force: Series                 # (N, 3) N, f_h_la in lower_arm_support
    current: Series               # (M, n) V, i_r
    x_hat: Series | None          # (K, 3) m, x_hat_h_la in base
    x_true: Series | None         # (L, 3) m, true x_h_la in base (simulation)



def _open_reader(bag: Path) -> Reader:
    if not bag.exists():
        raise AnalysisError(f"{bag}: no such bag")
    if bag.is_dir() and not (bag / "metadata.yaml").exists():
        raise AnalysisError(
            f"{bag} has no metadata.yaml: the recording was not closed (was the recorder "
            f"killed?).  Recover it first with `trial_recorder --reindex {bag}`")
    try:
        reader = Reader(bag)
        reader.open()
    except Exception as exc:  # rosbags raises ReaderError, OSError, sqlite errors, ...
        raise AnalysisError(f"{bag}: not a readable rosbag2 bag (a directory with "
                            f"metadata.yaml and an .mcap or .db3 file): {exc}") from exc
    return reader


def _find(reader: Reader, bag: Path, rel: str, namespace: str | None, *,
          required: bool) -> Connection | None:
    """The connection of `rel` (relative topic) in the bag, or None if optional."""
    if namespace is not None:
        want = namespace.rstrip("/") + "/" + rel
        found = [c for c in reader.connections if c.topic == want]
    else:
        found = [c for c in reader.connections
                 if c.topic == "/" + rel or c.topic.endswith("/" + rel)]
    names = sorted({c.topic for c in found})
    if len(names) > 1:
        raise AnalysisError(f"{bag}: several topics match {rel!r}: {names}; choose one with "
                            f"--namespace")
    if not found:
        if required:
            have = sorted({c.topic for c in reader.connections})
            raise AnalysisError(f"{bag}: no topic {rel!r}"
                                + (f" in namespace {namespace}" if namespace else "")
                                + f" (the bag has {have})")
        return None
    conn = found[0]
    if conn.msgtype != _TYPES[rel]:
        raise AnalysisError(f"{bag}: topic {conn.topic} is {conn.msgtype}, expected "
                            f"{_TYPES[rel]}")
    return conn


def _messages(reader: Reader, conn: Connection) -> list[tuple[int, Any]]:
    return [(t, _TYPESTORE.deserialize_cdr(raw, conn.msgtype))
            for _c, t, raw in reader.messages(connections=[conn])]


def _stamp(msg: Any) -> int:
    """Header stamp, integer ns (exact: float seconds of a 1e9 s epoch lose 0.2 us)."""
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _ordered(t: Vec, values: Vec) -> tuple[Vec, Vec]:
    """Sorted by time, a repeated time keeping its last sample (strictly increasing t)."""
    order = np.argsort(t, kind="stable")
    t, values = t[order], values[order]
    keep = np.append(np.diff(t) > 0, True)
    return t[keep], values[keep]


def read_trial(bag: str | Path, *, namespace: str | None = None) -> TrialData:
    """Read one bag's force, current, position and metadata topics (AnalysisError if a
    required one is missing or empty)."""
    path = Path(bag)
    reader = _open_reader(path)
    try:
        c_f = _find(reader, path, topics.LOWER_ARM_FORCE, namespace, required=True)
        c_i = _find(reader, path, topics.CURRENT_COMMAND, namespace, required=True)
        c_x = _find(reader, path, topics.HUMAN_POSITION_ESTIMATE, namespace, required=False)
        c_xt = _find(reader, path, topics.TRUE_HUMAN_POSITION, namespace, required=False)
        c_m = _find(reader, path, METADATA_TOPIC, namespace, required=False)
        assert c_f is not None and c_i is not None
        raw = {"force": _messages(reader, c_f), "current": _messages(reader, c_i),
               "x_hat": _messages(reader, c_x) if c_x else [],
               "x_true": _messages(reader, c_xt) if c_xt else []}
        meta_msgs = _messages(reader, c_m) if c_m else []
    finally:
        reader.close()
    for key, conn in (("force", c_f), ("current", c_i)):
        if not raw[key]:
            raise AnalysisError(f"{path}: topic {conn.topic} has no messages")
    metadata: dict[str, Any] = {}
    if meta_msgs:
        try:
            parsed = json.loads(meta_msgs[-1][1].data)
        except json.JSONDecodeError as exc:
            raise AnalysisError(f"{path}: trial/metadata is not JSON: {exc}") from exc
        if isinstance(parsed, dict):
            metadata = parsed

    def values(key: str, msgs: list[tuple[int, Any]]) -> Vec:
        if key == "force":
            return np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z]
                             for _, m in msgs], dtype=np.float64)
        if key == "current":
            widths = {len(m.effort) for _, m in msgs}
            if len(widths) != 1 or 0 in widths:
                raise AnalysisError(f"{path}: current_command efforts have lengths "
                                    f"{sorted(widths)}; expected one fixed number of joints")
            return np.array([np.asarray(m.effort, dtype=np.float64) for _, m in msgs])
        return np.array([[m.point.x, m.point.y, m.point.z] for _, m in msgs],
                        dtype=np.float64)

    # One time source for the whole trial, so that the topics line up.
    used = {k: v for k, v in raw.items() if v}
    header_ok = all(
        all(_stamp(m) > 0 for _, m in msgs)
        and np.all(np.diff([_stamp(m) for _, m in msgs]) > 0) for msgs in used.values())
    source = "header" if header_ok else "bag"
    stamped: dict[str, tuple[NDArray[np.int64], Vec]] = {}
    for key, msgs in used.items():
        t_ns = np.array([_stamp(m) if header_ok else ts for ts, m in msgs], dtype=np.int64)
        vals = values(key, msgs)
        if not np.all(np.isfinite(vals)):
            raise AnalysisError(f"{path}: non-finite values on the {key} topic")
        stamped[key] = (t_ns, vals)
    t0 = min(int(stamped[k][0].min()) for k in ("force", "current"))
    shifted = {}
    for key, (t_ns, vals) in stamped.items():
        t, v = _ordered((t_ns - t0).astype(np.float64) * 1e-9, vals)
        shifted[key] = Series(t, v)
    ns = c_f.topic[: -len(topics.LOWER_ARM_FORCE) - 1] or "/"
    return TrialData(bag=path, label=path.name, namespace=ns, metadata=metadata,
                     time_source=source, force=shifted["force"], current=shifted["current"],
                     x_hat=shifted.get("x_hat"), x_true=shifted.get("x_true"))

