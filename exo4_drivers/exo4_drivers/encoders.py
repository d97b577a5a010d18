"""Joint encoders: counts -> measured angle q_m -> D-H angle q (eq. 1) and velocity dq.

The encoders sit on the motor shafts (rig.yaml, ASSUMPTION: x4 quadrature), so one
count is 1 / counts_per_rad of the OUTPUT shaft, counts_per_rad = lines * 4 * eta / 2 pi
(28 033 counts/rad on q1/q4, 82 506 on q2/q3).  The plant (and the rig's counter card)
encodes q_m as counts = floor(q_m * counts_per_rad); decoding counts / counts_per_rad
inverts it to within one count, always from below (a bias of <= 3.6e-5 rad, kept because
it is the decoding the rig data and the other nodes assume, and far under anything the
controller resolves).

Velocity: the backward difference of q over the actual sample interval, low-passed by a
first-order filter with cut-off `velocity_cutoff` (exo4_drivers.lowpass).  The raw
difference is quantised at 1 count / t_s = 0.036 rad/s on q1 at t_s = 1 ms, which the
filter smooths; its lag is 1 / velocity_cutoff.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from exo4_description.validate import as_vector, frozen_array
from numpy.typing import ArrayLike, NDArray

from exo4_description.config import N_JOINTS, RigConfig

from .errors import DriversConfigError, SampleError
from .lowpass import FirstOrderLowPass

__all__ = ["EncoderParams", "JointEstimate", "JointEncoders", "q_m_from_counts",
           "counts_from_q_m", "q_from_counts"]

Vec = NDArray[np.float64]


@dataclass(frozen=True)
class EncoderParams:
    """Encoder scaling, the eq. (1) offsets and the velocity filter."""

    counts_per_rad: Vec      # (4,) counts per rad of the output shaft
    q_0: Vec                 # (4,) rad, eq. (1): q = q_m + q_0
    velocity_cutoff: float   # rad/s, first-order low-pass on dq; 0 = unfiltered

    def __post_init__(self) -> None:
        cpr = frozen_array(self.counts_per_rad, (N_JOINTS,), "counts_per_rad")
        if np.any(cpr <= 0):
            raise DriversConfigError(f"counts_per_rad: every value must be > 0, got "
                                     f"{cpr.tolist()}")
        object.__setattr__(self, "counts_per_rad", cpr)
        object.__setattr__(self, "q_0", frozen_array(self.q_0, (N_JOINTS,), "q_0"))
        if not (math.isfinite(self.velocity_cutoff) and self.velocity_cutoff >= 0):
            raise DriversConfigError(f"velocity_cutoff: expected a finite value >= 0 rad/s, "
                                     f"got {self.velocity_cutoff}")

    @classmethod
    def from_rig(cls, rig: RigConfig, *, velocity_cutoff: float) -> EncoderParams:
        return cls(counts_per_rad=rig.joints.counts_per_rad, q_0=rig.q_0,
                   velocity_cutoff=velocity_cutoff)


class JointEstimate(NamedTuple):
    """q (4,) rad D-H angles (eq. 1) and dq (4,) rad/s."""

    q: Vec
    dq: Vec


def q_m_from_counts(counts: ArrayLike, counts_per_rad: ArrayLike) -> Vec:
    """Measured output angles q_m (rad) = counts / counts_per_rad."""
    c = as_vector(counts, N_JOINTS, "encoder counts")
    return c / np.asarray(counts_per_rad, dtype=np.float64)


def counts_from_q_m(q_m: ArrayLike, counts_per_rad: ArrayLike) -> Vec:
    """The encoding this decoder inverts: counts = floor(q_m * counts_per_rad) (float64)."""
    q = as_vector(q_m, N_JOINTS, "q_m")
    return np.floor(q * np.asarray(counts_per_rad, dtype=np.float64))


def q_from_counts(counts: ArrayLike, params: EncoderParams) -> Vec:
    """Eq. (1): q = q_m + q_0 with q_m = counts / counts_per_rad."""
    return q_m_from_counts(counts, params.counts_per_rad) + params.q_0


class JointEncoders:
    """The four joint encoders with their velocity estimator (state: last q, filter)."""

    def __init__(self, params: EncoderParams) -> None:
        self._params = params
        self._filter = FirstOrderLowPass(params.velocity_cutoff, N_JOINTS)
        self._q_prev: Vec | None = None

    @property
    def params(self) -> EncoderParams:
        return self._params

    @params.setter
    def params(self, value: EncoderParams) -> None:
        # The filter state is kept: a new cut-off blends in, it does not step dq.
        if not np.array_equal(value.q_0, self._params.q_0) or \
                not np.array_equal(value.counts_per_rad, self._params.counts_per_rad):
            self.reset()
        self._params = value
        self._filter.omega = value.velocity_cutoff

    def reset(self) -> None:
        """Forget the history: the next sample gives dq = 0."""
        self._q_prev = None
        self._filter.reset()

    def update(self, counts: ArrayLike, dt: float | None) -> JointEstimate:
        """One sample: counts (4,) taken `dt` s after the previous one (None: first one).

        Raises SampleError when dt is not > 0 (a repeated or out-of-order stamp); the
        state is then unchanged.
        """
        q = q_from_counts(counts, self._params)
        if self._q_prev is None or dt is None:
            self._filter.reset()
            dq = self._filter.update(np.zeros(N_JOINTS), 1.0)
        else:
            if not (math.isfinite(dt) and dt > 0):
                raise SampleError(f"encoders: the sample interval must be > 0 s, got {dt}")
            dq = self._filter.update((q - self._q_prev) / dt, dt)
        self._q_prev = q
        return JointEstimate(q, dq)
