"""Imperfections of a real rig the plant can add, each switched on by name (rig.yaml).

`gear_coulomb`, `backlash`, `sensor_drift`, `mount_compliance` (k = k_s k_m / (k_s + k_m)
per axis) and `no_quantization`.  How each is modelled: docs/design/imperfections.md;
the sources of the values: rig.yaml and docs/design/section5.md, "A rig that lags".
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from exo4_description.params import check_fields, from_rig, param
from numpy.typing import NDArray

from exo4_description.config import N_JOINTS, RigConfig, load_rig

from .errors import SimError

__all__ = ["IMPERFECTIONS", "Imperfections", "ImperfectionValues", "fine_encoders"]

Vec = NDArray[np.float64]
IMPERFECTIONS = ("gear_coulomb", "backlash", "sensor_drift", "mount_compliance",
                 "no_quantization")


@dataclass(frozen=True)
class ImperfectionValues:
    """rig.yaml `imperfections`, each declared once here (exo4_description.params)."""

    gear_coulomb: Vec = param(shape=N_JOINTS, unit="Nm", rig="imperfections.gear_coulomb",
                              rule=">= 0", description="load-independent Coulomb drag at "
                                                       "each gear output")
    backlash_deg: Vec = param(shape=N_JOINTS, unit="deg", rig="imperfections.backlash_deg",
                              rule=">= 0", bounds=(0.0, 10.0),
                              description="full play of each gear at the output")
    drift_tc: float = param(unit="1/K", rig="imperfections.drift_tc", rule=">= 0",
                            description="conditioners' zero drift per kelvin, of full scale")
    drift_full_scale: float = param(unit="V", rig="imperfections.drift_full_scale",
                                    rule="> 0", description="conditioners' full scale")
    drift_temperature_rate: float = param(unit="K/s",
                                          rig="imperfections.drift_temperature_rate",
                                          rule=">= 0", description="warm-up rate of the "
                                                                   "electronics")
    mount_stiffness: float = param(unit="N/m", rig="imperfections.mount_stiffness",
                                   rule="> 0", description="base mount stiffness, in "
                                                           "series with each support")
    fine_encoder_factor: int = param(int, unit="-", rig="imperfections.fine_encoder_factor",
                                     rule="> 0", description="encoder lines multiplier of "
                                                             "no_quantization")

    def __post_init__(self) -> None:
        check_fields(self, SimError, "imperfections")

    @property
    def backlash(self) -> Vec:
        """(4,) rad full play at the outputs."""
        return np.radians(self.backlash_deg)

    @property
    def drift_rate(self) -> float:
        """V/s, |d offset / dt| of every conditioner: TC x full scale x dT/dt."""
        return self.drift_tc * self.drift_full_scale * self.drift_temperature_rate


@dataclass(frozen=True)
class Imperfections:
    """The imperfections switched on (names of IMPERFECTIONS) and their values."""

    on: tuple[str, ...] = ()
    values: ImperfectionValues | None = None

    def __post_init__(self) -> None:
        unknown = sorted(set(self.on) - set(IMPERFECTIONS))
        if unknown:
            raise SimError(f"imperfections: unknown {unknown}; known are {IMPERFECTIONS}")
        if self.on and self.values is None:
            raise SimError("imperfections: values needed when any is on")

    @classmethod
    def from_rig_yaml(cls, on: tuple[str, ...], rig: RigConfig | None = None
                      ) -> Imperfections:
        """`on` with rig.yaml's values (default: the installed rig.yaml)."""
        if not on:
            return cls()
        values = from_rig(ImperfectionValues, rig if rig is not None else load_rig(),
                          SimError, "imperfections")
        return cls(on=tuple(on), values=values)

    def __contains__(self, name: object) -> bool:
        return name in self.on

    def coulomb(self) -> Vec | None:
        """(4,) Nm output-side Coulomb friction, or None."""
        return self.values.gear_coulomb if "gear_coulomb" in self and self.values else None

    def backlash(self) -> Vec | None:
        """(4,) rad full play at the outputs, or None (docs/design/imperfections.md)."""
        if "backlash" not in self or self.values is None:
            return None
        return self.values.backlash

    def drift_rates(self, seed: int) -> tuple[Vec, Vec] | None:
        """((4,), (6,)) V/s zero drift of the torque and force channels, or None."""
        if "sensor_drift" not in self or self.values is None:
            return None
        signs = np.where(np.random.default_rng(seed + 7919).random(N_JOINTS + 6) < 0.5,
                         -1.0, 1.0)
        rate = self.values.drift_rate * signs
        return rate[:N_JOINTS], rate[N_JOINTS:]

    def series_stiffness(self, k_s: Vec) -> Vec:
        """(3,) N/m, k_s in series with the mount when mount_compliance is on."""
        if "mount_compliance" not in self or self.values is None:
            return k_s
        k_m = self.values.mount_stiffness
        return np.asarray(k_s * k_m / (k_s + k_m), dtype=np.float64)

    def rig(self, rig: RigConfig) -> RigConfig:
        """The rig both sides see: finer encoders with no_quantization."""
        if "no_quantization" not in self or self.values is None:
            return rig
        return fine_encoders(rig, self.values.fine_encoder_factor)


def fine_encoders(rig: RigConfig, factor: int) -> RigConfig:
    """`rig` with encoders `factor` times finer."""
    lines = np.array(rig.joints.encoder_lines) * factor
    lines.setflags(write=False)
    return dataclasses.replace(rig, joints=dataclasses.replace(rig.joints,
                                                               encoder_lines=lines))
