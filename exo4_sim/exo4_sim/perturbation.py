"""How the "true" rig differs from the nominal one in config/rig.yaml.

A `PlantPerturbation` holds relative errors, true = nominal * (1 + e), and absolute
sensor offsets (V).  `default()` is the documented modest mismatch, `nominal()` the exact
rig, `draw(seed)` a seeded rig within `DRAW_BOUNDS`.  What is not perturbed, and why:
docs/design/perturbation.md.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields

import numpy as np
from numpy.typing import ArrayLike, NDArray

from exo4_description.config import N_JOINTS, RigConfig

from .errors import SimError

__all__ = ["PlantPerturbation", "DRAW_BOUNDS"]

Vec = NDArray[np.float64]

# Field name -> length.  Relative unless the name ends in "_offset" (volts).
_SHAPES: dict[str, int] = {
    "r_a": N_JOINTS, "l_a": N_JOINTS, "k_t": N_JOINTS, "j_m": N_JOINTS, "j_g": N_JOINTS,
    "f_g": N_JOINTS, "i_0": N_JOINTS, "link_mass": N_JOINTS, "link_inertia": N_JOINTS,
    "k_s_ua": 3, "k_s_la": 3, "torque_gain": N_JOINTS, "torque_offset": N_JOINTS,
    "force_gain": 6, "force_offset": 6,
}

# Half-widths of the uniform distribution `draw` samples from (relative, or V).
# ASSUMPTION: typical data-sheet tolerances and what the unpublished values could be.
DRAW_BOUNDS: dict[str, float] = {
    "r_a": 0.10,          # winding temperature (+0.39 %/K) and tolerance
    "l_a": 0.10,          # data-sheet tolerance, saturation
    "k_t": 0.05,          # +/-5 % is a usual torque-constant tolerance
    "j_m": 0.05,
    "j_g": 0.20,          # the GP 52 C figure stands in for the GP 42 C (rig.yaml)
    "f_g": 0.30,          # an ASSUMPTION in rig.yaml; lubricant temperature
    "i_0": 0.30,          # "uncertain" for the 24 V motor (rig-data.md)
    "link_mass": 0.05,
    "link_inertia": 0.10,
    "k_s_ua": 0.05,       # spring-rate tolerance
    "k_s_la": 0.05,
    "torque_gain": 0.02,  # sensor calibration
    "torque_offset": 0.01,  # V, conditioner drift
    "force_gain": 0.02,
    "force_offset": 0.02,   # V
}


def _zeros4() -> Vec:
    return np.zeros(N_JOINTS)


def _zeros3() -> Vec:
    return np.zeros(3)


def _zeros6() -> Vec:
    return np.zeros(6)


def _vector(value: ArrayLike, n: int, name: str) -> Vec:
    arr = np.array(value, dtype=np.float64)
    if arr.shape == ():
        arr = np.full(n, float(arr))
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise SimError(f"PlantPerturbation.{name}: expected a finite scalar or ({n},) array, "
                       f"got {np.asarray(value).tolist()!r}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class PlantPerturbation:
    """Relative errors of the true rig against rig.yaml (offsets in V).

    Any field may be given as a scalar (same error on every element) or an array:
    per joint (4,) for the drive, link and torque-sensor fields, per axis (3,) for
    k_s_ua / k_s_la, per channel (6,: ua x, y, z, la x, y, z) for the force sensors.
    Relative errors must be > -0.9 so every parameter stays positive.
    """

    r_a: Vec = field(default_factory=_zeros4)
    l_a: Vec = field(default_factory=_zeros4)
    k_t: Vec = field(default_factory=_zeros4)  # k_b follows (same constant)
    j_m: Vec = field(default_factory=_zeros4)
    j_g: Vec = field(default_factory=_zeros4)
    f_g: Vec = field(default_factory=_zeros4)
    i_0: Vec = field(default_factory=_zeros4)  # motor friction f_m = i_0 k_t / dq_max
    link_mass: Vec = field(default_factory=_zeros4)
    link_inertia: Vec = field(default_factory=_zeros4)  # whole tensor scaled
    k_s_ua: Vec = field(default_factory=_zeros3)
    k_s_la: Vec = field(default_factory=_zeros3)
    torque_gain: Vec = field(default_factory=_zeros4)
    torque_offset: Vec = field(default_factory=_zeros4)  # V added
    force_gain: Vec = field(default_factory=_zeros6)
    force_offset: Vec = field(default_factory=_zeros6)  # V added

    def __post_init__(self) -> None:
        for name, n in _SHAPES.items():
            arr = _vector(getattr(self, name), n, name)
            if not name.endswith("_offset") and np.any(arr <= -0.9):
                raise SimError(f"PlantPerturbation.{name}: relative errors must be > -0.9, "
                               f"got {arr.tolist()}")
            object.__setattr__(self, name, arr)

    # -- constructors --------------------------------------------------------
    @classmethod
    def nominal(cls) -> PlantPerturbation:
        """No mismatch: the plant is exactly rig.yaml."""
        return cls()

    @classmethod
    def default(cls) -> PlantPerturbation:
        """The documented modest mismatch the plant uses by default.

        - k_t +5 %: a usual torque-constant tolerance (the brief's example);
        - r_a +8 %: the winding ~20 K above the data sheet's 25 C (copper +0.39 %/K);
        - j_g +10 %, f_g +20 %: both are assumptions in rig.yaml, the friction also
          changes with lubricant temperature;
        - link masses +3 %, link inertias +5 %: cables, screws and the sensor housings
          Table A2's identification may have missed;
        - torque-sensor offsets +5 mV (20-40 mNm), force-sensor offsets +10 mV (0.2 N):
          conditioner drift after the drivers' zeroing.
        The support stiffness is left nominal, so a k_s_la sweep means what it says.
        """
        four = np.ones(N_JOINTS)
        return cls(r_a=0.08 * four, k_t=0.05 * four, j_g=0.10 * four, f_g=0.20 * four,
                   link_mass=0.03 * four, link_inertia=0.05 * four,
                   torque_offset=0.005 * four, force_offset=np.full(6, 0.01))

    @classmethod
    def draw(cls, seed: int, *, scale: float = 1.0) -> PlantPerturbation:
        """A seeded random mismatch, uniform within `scale` * DRAW_BOUNDS per element."""
        if not scale >= 0:
            raise SimError(f"PlantPerturbation.draw: scale must be >= 0, got {scale}")
        rng = np.random.default_rng(seed)
        return cls(**{name: rng.uniform(-1.0, 1.0, n) * DRAW_BOUNDS[name] * scale
                      for name, n in _SHAPES.items()})

    # -- use -----------------------------------------------------------------
    def is_nominal(self) -> bool:
        """True when every error is zero."""
        return all(not np.any(getattr(self, f.name)) for f in fields(self))

    def apply(self, rig: RigConfig) -> RigConfig:
        """The true rig: `rig` with these errors applied (a new frozen RigConfig)."""
        drives = []
        for j, d in enumerate(rig.drives):
            kt = 1.0 + float(self.k_t[j])
            drives.append(dataclasses.replace(
                d, r_a=d.r_a * (1.0 + float(self.r_a[j])), l_a=d.l_a * (1.0 + float(self.l_a[j])),
                k_t=d.k_t * kt, k_s=d.k_s / kt,   # k_b = 1/k_s scales with k_t
                j_m=d.j_m * (1.0 + float(self.j_m[j])), j_g=d.j_g * (1.0 + float(self.j_g[j])),
                f_g=d.f_g * (1.0 + float(self.f_g[j])), i_0=d.i_0 * (1.0 + float(self.i_0[j]))))
        links = tuple(
            dataclasses.replace(link, mass=link.mass * (1.0 + float(self.link_mass[j])),
                                inertia=_frozen(link.inertia * (1.0 + float(self.link_inertia[j]))))
            for j, link in enumerate(rig.links))
        ts = rig.torque_sensors
        torque = dataclasses.replace(ts, gain=_frozen(ts.gain * (1.0 + self.torque_gain)),
                                     offset=_frozen(ts.offset + self.torque_offset))
        ua, la = rig.upper_arm, rig.lower_arm
        upper = dataclasses.replace(
            ua, k_s=_frozen(ua.k_s * (1.0 + self.k_s_ua)),
            force_gain=_frozen(ua.force_gain * (1.0 + self.force_gain[:3])),
            force_offset=_frozen(ua.force_offset + self.force_offset[:3]))
        lower = dataclasses.replace(
            la, k_s=_frozen(la.k_s * (1.0 + self.k_s_la)),
            force_gain=_frozen(la.force_gain * (1.0 + self.force_gain[3:])),
            force_offset=_frozen(la.force_offset + self.force_offset[3:]))
        return dataclasses.replace(rig, drives=tuple(drives), links=links,
                                   torque_sensors=torque, upper_arm=upper, lower_arm=lower,
                                   source=f"{rig.source} (perturbed)")


def _frozen(arr: NDArray[np.float64]) -> Vec:
    out = np.array(arr, dtype=np.float64)
    out.setflags(write=False)
    return out
