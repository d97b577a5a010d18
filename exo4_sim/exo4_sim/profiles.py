"""Plant profiles: which modelling assumptions a simulated run makes (rig.yaml `sim_profiles`).

- `rig`: the plant as rig.yaml describes the rig of Section 7 (10 mm spring travel with a
  hard stop, the gearheads' torque-proportional loss, the documented mismatch, the
  ESCON's +/-10 V = +/-15 A scaling, q_r one period late as in the ROS graph).  The graph
  always runs it.
- `paper`: the assumptions of the paper's Section 5 Simulink study (rig.yaml
  `sim_profiles.paper`, each key with its reason there): pure springs (eq. 19), the
  drives of eqs. (10)-(11) without gear loss, the nominal plant, a drive scaling that
  makes Table C4's rated torque reachable at 10 V, and q_r used in the same tick.

A profile changes the rig in two places: `controller_rig` is what both the controller
and the plant see (the amplifier scaling is part of the drive, so the nominal model knows
it), `plant_rig` is the true rig's extra (gear loss).  docs/section5.md has the reasoning.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from exo4_description.config import RigConfig, default_rig_path

from .errors import SimError

__all__ = ["PlantProfile", "PROFILES", "profile", "rated_scaling"]

PROFILES = ("rig", "paper")
_KEYS = {"support_stops", "gear_loss", "perturbation", "rated_torque_at_v_c_max",
         "reference_same_tick"}


@dataclass(frozen=True)
class PlantProfile:
    """One set of modelling assumptions (module docstring); the defaults are the rig's."""

    name: str
    support_stops: bool = True            # the supports' travel ends in a hard stop
    gear_loss: bool = True                # the gearheads' torque-proportional loss
    perturbation: str = "default"         # "default" | "nominal" (exo4_sim.perturbation)
    rated_torque_at_v_c_max: bool = False  # 10 V = Table C4's rated torque (rated_scaling)
    reference_same_tick: bool = False     # the current loop uses this tick's q_r

    def __post_init__(self) -> None:
        if self.perturbation not in ("default", "nominal"):
            raise SimError(f"sim_profiles.{self.name}.perturbation: expected default or "
                           f"nominal, got {self.perturbation!r}")

    def controller_rig(self, rig: RigConfig) -> RigConfig:
        """The rig both the controller and the plant are built from under this profile."""
        return rated_scaling(rig) if self.rated_torque_at_v_c_max else rig

    def plant_rig(self, rig: RigConfig) -> RigConfig:
        """The nominal rig the plant perturbs: `controller_rig` plus the plant-only changes."""
        out = self.controller_rig(rig)
        if not self.gear_loss:
            out = dataclasses.replace(out, drives=tuple(
                dataclasses.replace(d, gear_efficiency=1.0) for d in out.drives))
        return out


def rated_scaling(rig: RigConfig) -> RigConfig:
    """The drives scaled so that i_r = v_c_max asks for the rated output torque.

    i_s_max = tau_rated / (eta k_t) (h_c = v_c_max / i_s_max), and k_c scaled by the
    inverse of h_c's change so h_c k_c, and with it the current loop's dynamics
    (rig.yaml: the technical optimum), stay as they were.
    """
    drives = []
    for d, tau in zip(rig.drives, rig.joints.tau_rated, strict=True):
        i_s = float(tau) / (d.eta * d.k_t)
        drives.append(dataclasses.replace(d, i_s_max=i_s, k_c=d.k_c * i_s / d.i_s_max))
    return dataclasses.replace(rig, drives=tuple(drives))


def _as_bool(value: Any, where: str) -> bool:
    if not isinstance(value, bool):
        raise SimError(f"{where}: expected true or false, got {value!r}")
    return value


@functools.lru_cache(maxsize=4)
def _load(path: str) -> dict[str, PlantProfile]:
    try:
        with open(path, encoding="utf-8") as stream:
            raw = yaml.safe_load(stream)
    except (OSError, yaml.YAMLError) as exc:
        raise SimError(f"sim_profiles: cannot read {path}: {exc}") from exc
    section = (raw or {}).get("sim_profiles") or {}
    out = {"rig": PlantProfile("rig")}
    for name, entry in section.items():
        if name not in PROFILES or not isinstance(entry, dict):
            raise SimError(f"{path}: sim_profiles.{name}: expected a mapping named one of "
                           f"{PROFILES}")
        unknown = sorted(set(entry) - _KEYS)
        if unknown:
            raise SimError(f"{path}: sim_profiles.{name}: unknown key(s) {unknown}")
        kwargs: dict[str, Any] = {k: _as_bool(v, f"sim_profiles.{name}.{k}")
                                  for k, v in entry.items() if k != "perturbation"}
        if "perturbation" in entry:
            kwargs["perturbation"] = str(entry["perturbation"])
        out[name] = PlantProfile(name, **kwargs)
    missing = sorted(set(PROFILES) - set(out))
    if missing:
        raise SimError(f"{path}: sim_profiles: missing {missing}")
    return out


def profile(name: str, path: str | Path | None = None) -> PlantProfile:
    """The named profile of rig.yaml (default: the installed one)."""
    if name not in PROFILES:
        raise SimError(f"profile: expected one of {PROFILES}, got {name!r}")
    return _load(str(Path(path).resolve() if path is not None else default_rig_path()))[name]
