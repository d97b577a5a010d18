"""The rig's raw sensor signals, as the I/O cards deliver them::

    counts = floor(q_m * counts_per_rad),  q_m = q - q_0               (eq. 1)
    v = tau_L / gain + offset (+ noise)    joint torque sensors, V
    v = f^e_h / force_gain + offset (+ noise)   support force sensors, V

The plant uses the true (perturbed) gains and offsets.  Assumptions: docs/design/sensors.md.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from exo4_description.config import N_JOINTS, RigConfig

__all__ = ["SensorModel", "ANALOG_RANGE"]

Vec = NDArray[np.float64]

ANALOG_RANGE = 10.0   # V, +/- range of the conditioned analog inputs. ASSUMPTION (rig.yaml)


class SensorModel:
    """Encodes the true state into raw signals with the true rig's gains and offsets."""

    def __init__(self, rig: RigConfig) -> None:
        self.q_0 = np.array(rig.q_0)
        self.counts_per_rad = np.array(rig.joints.counts_per_rad)
        ts = rig.torque_sensors
        self.torque_gain = np.array(ts.gain)
        self.torque_offset = np.array(ts.offset)
        ua, la = rig.upper_arm, rig.lower_arm
        self.force_gain = np.concatenate((ua.force_gain, la.force_gain))
        self.force_offset = np.concatenate((ua.force_offset, la.force_offset))
        # One noise vector per sample: 4 torque channels, then the 6 force channels.
        self.noise_std = np.concatenate((ts.noise_std, ua.noise_std, la.noise_std))

    def encoder_counts(self, q: Vec) -> NDArray[np.int64]:
        """(4,) int64 counts for the D-H angles q (4,) rad."""
        return np.floor((q - self.q_0) * self.counts_per_rad).astype(np.int64)

    def joint_angles(self, counts: NDArray[np.int64]) -> Vec:
        """(4,) rad, the lower edge of each count's quantisation interval (tests' inverse)."""
        return counts / self.counts_per_rad + self.q_0

    def torque_voltage(self, tau_L: Vec, noise: Vec | None = None) -> Vec:
        """(4,) V for the load torques tau_L (4,) Nm; noise (4,) V is added before clipping."""
        v = tau_L / self.torque_gain + self.torque_offset
        if noise is not None:
            v = v + noise
        return np.minimum(np.maximum(v, -ANALOG_RANGE), ANALOG_RANGE)

    def force_voltage(self, f_e: Vec, noise: Vec | None = None) -> Vec:
        """(6,) V for the support forces f_e (6,) N (ua x, y, z, la x, y, z, support frames)."""
        v = f_e / self.force_gain + self.force_offset
        if noise is not None:
            v = v + noise
        return np.minimum(np.maximum(v, -ANALOG_RANGE), ANALOG_RANGE)

    @property
    def n_noise(self) -> int:
        """Number of noisy analog channels per sample (4 torque + 6 force)."""
        return N_JOINTS + 6
