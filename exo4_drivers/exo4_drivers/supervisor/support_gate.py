"""The supports' enable gate: no ~/enable while a support bounces in its hard stop.

While the drives are off the wearer (or an obstacle) can push the arm into a support's
hard stop (rig.yaml supports: k_stop added beyond the spring's travel), which has no
damping of its own: the arm bounces there, and an enable taken between two impacts
meets the next one while the soft start is still taking over.  `SupportGate` keeps |f|
of each support over the last `periods` samples and refuses while, in that window, a
support was in its stop (|f| above f_travel = min(k_s) travel, the least |f| at which an
axis can be in its stop) and |f| varied by more than f_travel, which the spring alone
cannot do without its stop.  A support resting steadily in its stop does not refuse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from exo4_description.config import RigConfig

from ..errors import DriversConfigError
from .checks import Vec

__all__ = ["SupportGateParams", "SupportGate"]


@dataclass(frozen=True)
class SupportGateParams:
    """names: the supports; f_travel (n,) N, each one's min(k_s) travel; periods: the
    window in control periods (0 = off)."""

    names: tuple[str, ...]
    f_travel: tuple[float, ...]
    periods: int

    def __post_init__(self) -> None:
        if len(self.f_travel) != len(self.names) or not all(
                math.isfinite(f) and f > 0 for f in self.f_travel):
            raise DriversConfigError(f"support gate: expected one f_travel > 0 N per support "
                                     f"{self.names}, got {self.f_travel}")
        if not (isinstance(self.periods, int) and self.periods >= 0):
            raise DriversConfigError(f"support_steady_periods: expected an integer >= 0, got "
                                     f"{self.periods!r}")

    @classmethod
    def from_rig(cls, rig: RigConfig, *, periods: int) -> SupportGateParams:
        """Both supports of rig.yaml, f_travel = min(k_s) travel."""
        supports = (rig.upper_arm, rig.lower_arm)
        return cls(names=tuple(s.frame for s in supports),
                   f_travel=tuple(float(np.min(s.k_s)) * float(s.travel) for s in supports),
                   periods=periods)


class SupportGate:
    """|f| of each support by sample index; `refusal` after the module docstring's rule."""

    def __init__(self, params: SupportGateParams) -> None:
        self._params = params
        n, w = len(params.names), max(params.periods, 1)
        self._f = np.full((n, w), math.nan)          # |f| N of sample k at k % w
        self._k = np.full((n, w), -1, dtype=np.int64)

    @property
    def params(self) -> SupportGateParams:
        return self._params

    def update(self, support: int, k: int, f: ArrayLike) -> None:
        """The force f (3,) N of support index `support` at sample k."""
        w = self._f.shape[1]
        self._f[support, k % w] = float(np.linalg.norm(np.asarray(f, dtype=np.float64)))
        self._k[support, k % w] = k

    def refusal(self, k_last: int) -> str | None:
        """Why an enable is refused, judged on the samples k_last - periods < k <= k_last,
        or None."""
        p = self._params
        if p.periods == 0:
            return None
        for i, (name, f_travel) in enumerate(zip(p.names, p.f_travel, strict=True)):
            ks = self._k[i]
            inside = (ks > k_last - p.periods) & (ks <= k_last)
            f: Vec = self._f[i][inside]
            f = f[np.isfinite(f)]
            if f.size == 0:
                continue
            hi, lo = float(f.max()), float(f.min())
            if hi > f_travel and hi - lo > f_travel:
                return (f"{name} is bouncing in its hard stop: |f| {lo:.1f} to {hi:.1f} N "
                        f"over the last {p.periods} periods (stop from {f_travel:.2f} N): "
                        f"hold the arm still against the support, or take it out of the "
                        f"stop, until its force is steady, then call ~/enable")
        return None
