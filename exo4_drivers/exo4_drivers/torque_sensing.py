"""Joint torque sensors: tau_L = gain (v - offset), per joint (rig.yaml torque_sensors).

tau_L is the load torque at the output shaft that the DOB-based DLTC compensates
(Sec. 4.3, Fig. 5); v is the conditioned analog output in V (ASSUMPTION in rig.yaml:
+/-10 V spans 2.2x the rated torque).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from exo4_description.validate import as_vector, frozen_array
from numpy.typing import ArrayLike, NDArray

from exo4_description.config import N_JOINTS, RigConfig

from . import kernels
from .errors import DriversConfigError

__all__ = ["TorqueCalibration", "tau_from_volts", "volts_from_tau"]

Vec = NDArray[np.float64]


@dataclass(frozen=True)
class TorqueCalibration:
    """gain (4,) Nm/V, offset (4,) V at zero torque."""

    gain: Vec
    offset: Vec

    def __post_init__(self) -> None:
        gain = frozen_array(self.gain, (N_JOINTS,), "torque gain")
        if np.any(gain <= 0):
            raise DriversConfigError(f"torque gain: every value must be > 0 Nm/V, got "
                                     f"{gain.tolist()}")
        object.__setattr__(self, "gain", gain)
        object.__setattr__(self, "offset", frozen_array(self.offset, (N_JOINTS,),
                                                        "torque offset"))

    @classmethod
    def from_rig(cls, rig: RigConfig) -> TorqueCalibration:
        return cls(gain=rig.torque_sensors.gain, offset=rig.torque_sensors.offset)


def tau_from_volts(v: ArrayLike, cal: TorqueCalibration, *, out: Vec | None = None,
                   compiled: bool = False) -> Vec:
    """tau_L (4,) Nm = gain (v - offset); InputError unless v is 4 finite numbers.

    out: a float64 (4,) array to write tau_L into (and return).  compiled: one compiled
    call (kernels.torque_from_volts, bit-identical) when numba is installed.
    """
    if compiled and kernels.COMPILED and out is not None and type(v) is np.ndarray \
            and v.dtype == np.float64 and v.shape == (N_JOINTS,):
        if kernels.torque_from_volts(v, cal.gain, cal.offset, out):
            return out
    tau = cal.gain * (as_vector(v, N_JOINTS, "torque sensor volts") - cal.offset)
    if out is None:
        return tau
    np.copyto(out, tau)
    return out


def volts_from_tau(tau_L: ArrayLike, cal: TorqueCalibration) -> Vec:
    """The sensor model this inverts: v = tau_L / gain + offset (V)."""
    return as_vector(tau_L, N_JOINTS, "tau_L") / cal.gain + cal.offset
