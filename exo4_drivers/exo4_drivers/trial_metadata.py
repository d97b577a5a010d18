"""The trial metadata the recorder writes (`trial/metadata`, custom_data `exo4.trial`):
its metadata parameters merged with the `trial_metadata` JSON object."""

from __future__ import annotations

import importlib.metadata
import json
from collections.abc import Mapping
from typing import Any

from exo4_description.errors import ConfigError
from exo4_description.ros.params import ParamValue

__all__ = ["META_UNSET", "trial_metadata"]

# Parameters that are trial metadata, with the value meaning "not given".
META_UNSET: Mapping[str, ParamValue] = {
    "stiffness": 0.0, "impedance": 0.0, "compensator": "", "trial_type": "", "seed": -1,
    "software_version": "",
}



def trial_metadata(values: Mapping[str, ParamValue]) -> dict[str, Any]:
    """The trial metadata: `trial_metadata` JSON merged with the metadata parameters.

    A parameter left at its "not given" value adds nothing; one that is given must agree
    with the same key in the JSON (ConfigError otherwise).  `software_version` defaults
    to the installed exo4 package versions.
    """
    text = str(values.get("trial_metadata", ""))
    meta: dict[str, Any] = {}
    if text.strip():
        try:
            parsed = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"trial_metadata: not valid JSON ({exc}); expected an object "
                              f"such as '{{\"trial_type\": \"kuka_circle\"}}'") from exc
        if not isinstance(parsed, dict):
            raise ConfigError(f"trial_metadata: expected a JSON object, got {text!r}")
        meta.update(parsed)
    for key, unset in META_UNSET.items():
        value = values.get(key, unset)
        if value == unset:
            continue
        if key in meta and meta[key] != value:
            raise ConfigError(f"trial metadata {key!r}: the parameter says {value!r} but "
                              f"trial_metadata says {meta[key]!r}; give it once")
        meta[key] = value
    if "software_version" not in meta:
        meta["software_version"] = _software_version()
    return meta


def _software_version() -> str:
    """`exo4_description 0.1.0, exo4_drivers 0.1.0, ...` of what is installed."""
    found = []
    for pkg in ("exo4_description", "exo4_control", "exo4_drivers", "exo4_sim"):
        try:
            found.append(f"{pkg} {importlib.metadata.version(pkg)}")
        except importlib.metadata.PackageNotFoundError:
            continue
    return ", ".join(found) or "unknown"
