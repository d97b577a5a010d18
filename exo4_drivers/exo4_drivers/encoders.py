"""Joint encoders: counts -> measured angle q_m -> D-H angle q (eq. 1) and velocity dq::

    q_m = counts / counts_per_rad,   counts_per_rad = lines * 4 * eta / (2 pi)
    dq  = lowpass(velocity_cutoff) of (q_k - q_{k-1}) / (t_k - t_{k-1})

`compiled=True` runs an update as one numba call (exo4_drivers.kernels.encoder_update).
The decoding bias and the velocity quantisation: docs/design/encoders.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from exo4_description.validate import as_vector, frozen_array
from numpy.typing import ArrayLike, NDArray

from exo4_description.config import N_JOINTS, RigConfig

from . import kernels
from .errors import DriversConfigError, SampleError
from .lowpass import FirstOrderLowPass, smoothing_factor
from .trips import ENCODER_INVALID, NON_FINITE_SENSOR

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

    def __init__(self, params: EncoderParams, *, compiled: bool | None = None) -> None:
        """compiled: one compiled call per update (default: when numba is installed);
        False = the numpy reference path."""
        self._compiled = kernels.COMPILED if compiled is None else bool(
            compiled and kernels.COMPILED)
        if self._compiled:
            kernels.warm_up()
        self._params = params
        self._filter = FirstOrderLowPass(params.velocity_cutoff, N_JOINTS)
        self._q_prev: Vec | None = None
        # The compiled path's state: the last q and the filter output, in place.
        self._qp = np.zeros(N_JOINTS)
        self._y = np.zeros(N_JOINTS)
        self._have_prev = False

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
        self._have_prev = False

    def check_counts(self, counts: Vec, *, integers: bool) -> tuple[str, int] | None:
        """drive_io's raw count checks: (NON_FINITE_SENSOR, joint) of the first non-finite
        count, else, with `integers`, (ENCODER_INVALID, joint) of the first non-integer
        one, else None."""
        if self._compiled and type(counts) is np.ndarray and counts.dtype == np.float64 \
                and counts.ndim == 1:
            code, j = kernels.count_check(counts, integers)
            if code == kernels.OK:
                return None
            return (NON_FINITE_SENSOR if code == kernels.NON_FINITE else ENCODER_INVALID), j
        finite = np.isfinite(counts)
        if not finite.all():
            return NON_FINITE_SENSOR, int(np.argmax(~finite))
        if integers:
            bad = counts != np.floor(counts)
            if bad.any():
                return ENCODER_INVALID, int(np.argmax(bad))
        return None

    def update(self, counts: ArrayLike, dt: float | None, *,
               out: tuple[Vec, Vec] | None = None) -> JointEstimate:
        """One sample: counts (4,) taken `dt` s after the previous one (None: first one).

        out: (q, dq) float64 (4,) arrays to write the estimate into (and return); else
        new arrays.  Raises SampleError when dt is not > 0 (a repeated or out-of-order
        stamp), InputError for counts that are not 4 finite numbers; the state is then
        unchanged.
        """
        if self._compiled:
            return self._update_compiled(counts, dt, out)
        est = self._update_numpy(counts, dt)
        if out is None:
            return est
        np.copyto(out[0], est.q)
        np.copyto(out[1], est.dq)
        return JointEstimate(*out)

    def _update_compiled(self, counts: ArrayLike, dt: float | None,
                         out: tuple[Vec, Vec] | None) -> JointEstimate:
        c = counts
        if not (type(c) is np.ndarray and c.dtype == np.float64 and c.shape == (N_JOINTS,)):
            c = as_vector(counts, N_JOINTS, "encoder counts")
        first = not self._have_prev or dt is None
        step = 1.0 if dt is None or first else dt
        if not (math.isfinite(step) and step > 0):
            raise SampleError(f"encoders: the sample interval must be > 0 s, got {dt}")
        q, dq = (np.empty(N_JOINTS), np.empty(N_JOINTS)) if out is None else out
        p = self._params
        if not kernels.encoder_update(c, p.counts_per_rad, p.q_0, self._qp, self._y, first,
                                      step, smoothing_factor(self._filter.omega, step), q, dq):
            as_vector(c, N_JOINTS, "encoder counts")   # raises the numpy path's InputError
        self._have_prev = True
        return JointEstimate(q, dq)

    def _update_numpy(self, counts: ArrayLike, dt: float | None) -> JointEstimate:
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
