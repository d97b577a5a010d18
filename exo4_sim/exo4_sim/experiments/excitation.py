"""Sinusoidal human motion at the lower-arm contact, for the apparent impedance (Sec. 8).

`SineMotion` implements the plant's `ContactMotion` protocol: the lower-arm contact
(infinitely stiff human) oscillates along one base axis,

    x_h_la(t) = x0 + e_axis a w(t) sin(2 pi f (t - t0)),   t >= t0,

with a raised-cosine fade-in w(t) over `fade` s so that the motion starts without a
velocity or acceleration jump.  The upper-arm support is not attached (the analysis of
Sec. 8 and Fig. 18 concerns the lower-arm support alone).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import ExperimentError

__all__ = ["SineMotion"]

Vec = NDArray[np.float64]
_NAN3 = np.full(3, np.nan)
_NAN3.setflags(write=False)


@dataclass(frozen=True)
class SineMotion:
    """x0 (3,) m start of the contact in base; axis 0/1/2 (base X/Y/Z); amplitude m;
    frequency Hz; t0 s start; fade s fade-in."""

    x0: Vec
    axis: int
    amplitude: float
    frequency: float
    t0: float = 0.2
    fade: float = 0.5

    def __post_init__(self) -> None:
        x0 = np.array(self.x0, dtype=np.float64)
        if x0.shape != (3,) or not np.all(np.isfinite(x0)):
            raise ExperimentError(f"SineMotion.x0: expected a finite (3,) point, got {x0}")
        x0.setflags(write=False)
        object.__setattr__(self, "x0", x0)
        if self.axis not in (0, 1, 2):
            raise ExperimentError(f"SineMotion.axis: expected 0, 1 or 2, got {self.axis}")
        for name in ("amplitude", "frequency"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ExperimentError(f"SineMotion.{name}: expected > 0, got "
                                      f"{getattr(self, name)}")
        if not (self.t0 >= 0 and self.fade >= 0):
            raise ExperimentError("SineMotion: t0 and fade must be >= 0 s")

    def _state(self, t: float) -> tuple[float, float]:
        """(s, ds/dt) of the scalar displacement along the axis."""
        tau = t - self.t0
        if tau <= 0.0:
            return 0.0, 0.0
        w = 2.0 * math.pi * self.frequency
        sn, cs = math.sin(w * tau), math.cos(w * tau)
        if tau < self.fade:
            u = math.pi * tau / self.fade
            g = 0.5 * (1.0 - math.cos(u))
            dg = 0.5 * math.pi / self.fade * math.sin(u)
        else:
            g, dg = 1.0, 0.0
        a = self.amplitude
        return a * g * sn, a * (dg * sn + g * w * cs)

    def positions(self, t: float) -> tuple[Vec, Vec]:
        """(NaN, x_h_la): only the lower-arm contact moves."""
        s, _ = self._state(t)
        x = self.x0.copy()
        x[self.axis] += s
        return _NAN3, x

    def velocities(self, t: float) -> tuple[Vec, Vec]:
        """(NaN, dx_h_la)."""
        _, ds = self._state(t)
        v = np.zeros(3)
        v[self.axis] = ds
        return _NAN3, v
