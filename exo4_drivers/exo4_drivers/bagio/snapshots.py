"""Trial metadata and parameter snapshots in a bag: their topics, custom_data keys, merge.

Both are std_msgs/String JSON on `<ns>/trial/metadata` and `<ns>/trial/parameters`;
metadata.yaml's custom_data keeps the last metadata under `exo4.trial` and all snapshots
merged under `exo4.parameters`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["CUSTOM_TRIAL", "CUSTOM_PARAMETERS", "METADATA_TOPIC", "PARAMETERS_TOPIC",
           "custom_key", "parse_json", "merge_parameter_snapshots"]

CUSTOM_TRIAL = "exo4.trial"         # custom_data key: the trial metadata JSON
CUSTOM_PARAMETERS = "exo4.parameters"   # custom_data key: the last parameter snapshot JSON
METADATA_TOPIC = "trial/metadata"   # relative to the recorder's namespace
PARAMETERS_TOPIC = "trial/parameters"

_CUSTOM_KEY_OF_TOPIC = {METADATA_TOPIC: CUSTOM_TRIAL, PARAMETERS_TOPIC: CUSTOM_PARAMETERS}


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


def parse_json(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return None


def custom_key(topic: str) -> str | None:
    """The custom_data key of a recorder-written topic (matched on its relative tail)."""
    for tail, key in _CUSTOM_KEY_OF_TOPIC.items():
        if topic == "/" + tail or topic.endswith("/" + tail):
            return key
    return None
