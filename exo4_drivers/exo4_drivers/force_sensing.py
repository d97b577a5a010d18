"""The support force sensors: three independent axes per support, f = gain (v - offset).

`tare()` zeroes the offsets on the last `tare_window` readings; an optional low-pass
filters the published force; the ISO/TS 15066 limit on the unfiltered |f| trips after
`limit_samples` samples; `SupportMotion` gives the support's deflection speed.  Why:
docs/design/force_sensing.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from exo4_description.validate import as_vector, frozen_array
from numpy.typing import ArrayLike, NDArray

from exo4_description.config import SupportParams

from . import kernels
from .errors import DriversConfigError, SampleError
from .lowpass import FirstOrderLowPass, smoothing_factor
from .trips import Trip

__all__ = ["ForceCalibration", "ForceSensorParams", "SupportForceSensor", "SupportMotion",
           "force_from_volts", "volts_from_force"]

Vec = NDArray[np.float64]


@dataclass(frozen=True)
class ForceCalibration:
    """gain (3,) N/V and offset (3,) V of one support's x, y, z sensors."""

    gain: Vec
    offset: Vec

    def __post_init__(self) -> None:
        gain = frozen_array(self.gain, (3,), "force gain")
        if np.any(gain <= 0):
            raise DriversConfigError(f"force gain: every value must be > 0 N/V, got "
                                     f"{gain.tolist()}")
        object.__setattr__(self, "gain", gain)
        object.__setattr__(self, "offset", frozen_array(self.offset, (3,), "force offset"))

    @classmethod
    def from_support(cls, support: SupportParams) -> ForceCalibration:
        return cls(gain=support.force_gain, offset=support.force_offset)


@dataclass(frozen=True)
class ForceSensorParams:
    """One support's sensing: calibration, |f| limit, filter, tare window."""

    name: str                       # trip name, e.g. "upper_arm_force"
    calibration: ForceCalibration
    limit: float                    # N on |f|
    limit_samples: int = 1          # consecutive samples above the limit before a trip
    cutoff: float = 0.0             # rad/s low-pass on the output, 0 = off
    tare_window: int = 100          # samples averaged by tare()

    def __post_init__(self) -> None:
        if not (math.isfinite(self.limit) and self.limit > 0):
            raise DriversConfigError(f"{self.name}: force limit must be > 0 N, got {self.limit}")
        if not (isinstance(self.limit_samples, int) and self.limit_samples >= 1):
            raise DriversConfigError(f"{self.name}: limit_samples must be an integer >= 1, "
                                     f"got {self.limit_samples!r}")
        if not (math.isfinite(self.cutoff) and self.cutoff >= 0):
            raise DriversConfigError(f"{self.name}: cutoff must be >= 0 rad/s, got "
                                     f"{self.cutoff}")
        if not (isinstance(self.tare_window, int) and self.tare_window >= 1):
            raise DriversConfigError(f"{self.name}: tare_window must be an integer >= 1, "
                                     f"got {self.tare_window!r}")


def force_from_volts(v: ArrayLike, cal: ForceCalibration) -> Vec:
    """f (3,) N in the support frame = gain (v - offset)."""
    return cal.gain * (as_vector(v, 3, "force sensor volts") - cal.offset)


def volts_from_force(f: ArrayLike, cal: ForceCalibration) -> Vec:
    """The sensor model this inverts: v = f / gain + offset (V)."""
    return as_vector(f, 3, "force") / cal.gain + cal.offset


class SupportForceSensor:
    """One support's three force sensors, with tare, filter and the |f| limit."""

    def __init__(self, params: ForceSensorParams, *, compiled: bool | None = None) -> None:
        """compiled: one compiled call per update (default: when numba is installed);
        False = the numpy reference path."""
        self._compiled = kernels.COMPILED if compiled is None else bool(
            compiled and kernels.COMPILED)
        if self._compiled:
            kernels.warm_up()
        self._params = params
        self._filter = FirstOrderLowPass(params.cutoff, 3)
        self._y = np.zeros(3)            # the compiled path's filter state
        self._primed = False
        self._window = np.zeros((params.tare_window, 3))
        self._filled = 0
        self._next = 0
        self._over = 0
        self.f_raw = np.zeros(3)        # (3,) N, unfiltered, latest sample
        self.peak = 0.0                 # N, largest |f| since start

    @property
    def params(self) -> ForceSensorParams:
        return self._params

    @params.setter
    def params(self, value: ForceSensorParams) -> None:
        if value.tare_window != self._params.tare_window:
            self._window = np.zeros((value.tare_window, 3))
            self._filled = 0
            self._next = 0
        self._filter.omega = value.cutoff
        self._params = value

    @property
    def over_limit_samples(self) -> int:
        """Consecutive samples with |f| above the limit, up to now."""
        return self._over

    def update(self, v: ArrayLike, dt: float | None) -> Vec:
        """One raw sample v (3,) V taken `dt` s after the previous one; f (3,) N (filtered).

        Raises SampleError on non-finite volts or a dt that is not > 0 (the state is
        unchanged then).
        """
        volts = np.asarray(v, dtype=np.float64)
        if volts.shape != (3,):
            raise SampleError(f"{self._params.name}: expected 3 finite volts, got "
                              f"{volts.tolist()}")
        if dt is not None and not (math.isfinite(dt) and dt > 0):
            raise SampleError(f"{self._params.name}: the sample interval must be > 0 s, "
                              f"got {dt}")
        if self._compiled:
            f, out = np.empty(3), np.empty(3)
            primed = self._primed and dt is not None
            alpha = 1.0 if dt is None else smoothing_factor(self._params.cutoff, dt)
            cal = self._params.calibration
            magnitude = kernels.force_update(volts, cal.gain, cal.offset, self._window,
                                             self._next, self._y, primed, alpha, f, out)
            if magnitude < 0:
                raise SampleError(f"{self._params.name}: expected 3 finite volts, got "
                                  f"{volts.tolist()}")
            self._primed = True
        else:
            if not np.all(np.isfinite(volts)):
                raise SampleError(f"{self._params.name}: expected 3 finite volts, got "
                                  f"{volts.tolist()}")
            self._window[self._next] = volts
            f = force_from_volts(volts, self._params.calibration)
            x, y, z = f.tolist()
            magnitude = math.sqrt(x * x + y * y + z * z)     # as the kernel sums
            if dt is None:
                self._filter.reset()
            out = self._filter.update(f, 1.0 if dt is None else dt)
        self._next = (self._next + 1) % self._window.shape[0]
        self._filled = min(self._filled + 1, self._window.shape[0])
        self.f_raw = f
        self.peak = max(self.peak, magnitude)
        self._over = self._over + 1 if magnitude > self._params.limit else 0
        return out

    def limit_trip(self, sample: int = -1) -> Trip | None:
        """The protective-stop trip while |f| has been above the limit long enough."""
        p = self._params
        if self._over < p.limit_samples:
            return None
        return Trip(p.name, float(np.linalg.norm(self.f_raw)), "N", sample=sample,
                    detail=f"limit {p.limit:g} N for {self._over} samples")

    def tare(self) -> ForceCalibration:
        """The calibration with offsets = mean of the last tare_window volts (not applied).

        Raises SampleError before the first sample.
        """
        if self._filled == 0:
            raise SampleError(f"{self._params.name}: cannot tare before the first sample")
        offset = self._window[: self._filled].mean(axis=0)
        return ForceCalibration(gain=self._params.calibration.gain, offset=offset)


class SupportMotion:
    """The speed of a support's deflection: the largest per-axis change of delta over the
    last `window` samples, divided by window t_s (m/s).  delta is the support's spring
    law inverted (`exo4_description.support_law`), so a bounce in the hard stop, where
    the force changes 80x faster per mm, reads as the speed it is."""

    def __init__(self, support: SupportParams, *, window: int, t_s: float) -> None:
        if not (isinstance(window, int) and window >= 1):
            raise DriversConfigError(f"settle_window: expected an integer >= 1, got {window!r}")
        if not (math.isfinite(t_s) and t_s > 0):
            raise DriversConfigError(f"t_s: expected > 0 s, got {t_s}")
        self._k = [float(k) for k in support.k_s]
        self._travel = float(support.travel)
        self._k_stop = float(support.k_stop)
        self.window = window
        self._span = window * t_s
        self._delta = [[0.0, 0.0, 0.0] for _ in range(window + 1)]
        self._n = 0
        self.speed = math.inf            # m/s; inf until the window is full

    def update(self, f: Vec) -> float:
        """One sample's force f (3,) N (unfiltered); the speed in m/s (inf until full).
        Scalar arithmetic into a ring of lists: no array per sample (the 1 kHz chain)."""
        row = self._delta[self._n % (self.window + 1)]
        travel, k_stop = self._travel, self._k_stop
        for a, (fa, k) in enumerate(zip(f.tolist(), self._k, strict=True)):
            d = fa / k
            if not -travel <= d <= travel:     # the inverse law of support_deflection
                d = math.copysign(travel + (abs(fa) - k * travel) / (k + k_stop), fa)
            row[a] = d
        self._n += 1
        if self._n <= self.window:
            return self.speed
        old = self._delta[self._n % (self.window + 1)]
        self.speed = max(abs(row[0] - old[0]), abs(row[1] - old[1]),
                         abs(row[2] - old[2])) / self._span
        return self.speed
