"""Find the package's installed data (config/, urdf/): ament index first, then pip, then source."""

from __future__ import annotations

import sys
from pathlib import Path

from .errors import ConfigError

__all__ = ["share_dir", "share_file"]

PACKAGE = "exo4_description"


def share_dir() -> Path:
    """The share directory of exo4_description.

    Order: the ament index (colcon install on the rig), `<prefix>/share/<pkg>`
    (a non-editable pip install), then the source tree (an editable install).
    """
    try:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )
        try:
            return Path(get_package_share_directory(PACKAGE))
        except (PackageNotFoundError, ValueError, LookupError, OSError):
            pass
    except ImportError:
        pass
    for candidate in (Path(sys.prefix) / "share" / PACKAGE, Path(__file__).resolve().parents[1]):
        if (candidate / "config" / "rig.yaml").is_file():
            return candidate
    raise ConfigError(f"cannot find the share directory of {PACKAGE}")


def share_file(*parts: str) -> Path:
    """A file below the share directory; ConfigError when it is not there."""
    path = share_dir().joinpath(*parts)
    if not path.is_file():
        raise ConfigError(f"{PACKAGE}: missing data file {path}")
    return path
