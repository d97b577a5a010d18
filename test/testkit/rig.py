"""The checked-in rig, for module-level test constants (`parametrize`, tolerances).

Inside a test, prefer the `rig` fixture of conftest.py; both are the same cached object.
"""

from __future__ import annotations

from exo4_description.config import RigConfig, load_rig

__all__ = ["RIG"]

RIG: RigConfig = load_rig()
