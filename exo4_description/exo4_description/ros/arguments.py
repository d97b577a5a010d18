"""Command lines of node processes: `--ros-args` with namespace, remaps and parameters."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..errors import Exo4Error
from ..topics import DEFAULT_NAMESPACE

__all__ = ["format_param", "ros_arguments"]


def format_param(value: Any) -> str:
    """A value as the YAML text `-p name:=value` expects (strings quoted, bools lowercase)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, float):
        text = repr(value)
        return text if any(c in text for c in ".en") else text + ".0"
    if isinstance(value, int):
        return str(value)
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, list | tuple):
        return "[" + ", ".join(format_param(v) for v in value) + "]"
    raise Exo4Error(f"format_param: cannot pass {value!r} on the command line")


def ros_arguments(*, namespace: str = DEFAULT_NAMESPACE,
                  params: Mapping[str, Any] | None = None,
                  remaps: Mapping[str, str] | None = None,
                  params_files: Sequence[str | Path] = (),
                  extra: Sequence[str] = ()) -> list[str]:
    """`--ros-args -r __ns:=<ns> [-r from:=to] [--params-file f] [-p name:=value] ...`.

    Parameter files come before the -p values because rcl lets the later one win.
    """
    out = ["--ros-args", "-r", f"__ns:={namespace}"]
    for src, dst in (remaps or {}).items():
        out += ["-r", f"{src}:={dst}"]
    for path in params_files:
        out += ["--params-file", str(path)]
    for name, value in (params or {}).items():
        out += ["-p", f"{name}:={format_param(value)}"]
    return out + list(extra)
