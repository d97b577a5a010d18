"""Raw-signal checks of a group of analog channels: non-finite, out-of-range, frozen.

A channel is frozen when bit-identical for `frozen_samples` samples, having changed
before, while another channel of its group changed.  Encoder counts are never checked
so.  The false-alarm bound p^N: docs/design/supervisor.channels.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import kernels
from ..errors import DriversConfigError
from ..trips import NON_FINITE_SENSOR, SENSOR_FROZEN, SENSOR_OUT_OF_RANGE, Trip
from .checks import Vec, first

__all__ = ["ChannelCheckParams", "ChannelMonitor"]


@dataclass(frozen=True)
class ChannelCheckParams:
    """Raw-signal checks of one group of analog channels (e.g. the 4 torque sensors)."""

    names: tuple[str, ...]       # channel names, for the trip details
    frozen_samples: int          # N identical readings make a frozen channel; 0 = off
    analog_range: float          # V, |v| >= this is at/beyond the input range; inf = off
    unit: str = "V"

    def __post_init__(self) -> None:
        names = tuple(self.names)
        if not names or len(set(names)) != len(names):
            raise DriversConfigError(f"ChannelCheckParams: distinct channel names expected, "
                                     f"got {list(names)}")
        object.__setattr__(self, "names", names)
        if not (isinstance(self.frozen_samples, int) and self.frozen_samples >= 0):
            raise DriversConfigError(f"frozen_samples: expected an integer >= 0 (0 = off), got "
                                     f"{self.frozen_samples!r}")
        if not (self.analog_range > 0):   # inf is allowed: the check is off
            raise DriversConfigError(f"analog_range: expected > 0 V (inf = off), got "
                                     f"{self.analog_range}")


class ChannelMonitor:
    """Non-finite, out-of-range and frozen analog channels (docs/design/supervisor.channels.md).

    `update(v)` once per raw sample; the first failing channel as a Trip, or None.
    Order: non_finite_sensor, sensor_out_of_range, sensor_frozen.  A non-finite sample
    does not change the frozen-run state (it is not a reading).
    """

    def __init__(self, params: ChannelCheckParams, *, compiled: bool | None = None) -> None:
        """compiled: run `update` as one compiled call (default: when numba is
        installed); False = the numpy reference path."""
        n = len(params.names)
        self._compiled = kernels.COMPILED if compiled is None else bool(
            compiled and kernels.COMPILED)
        if self._compiled:
            kernels.warm_up()
        self._params = params
        self._n = n
        self._last = np.zeros(n)
        self._same = np.zeros(n, dtype=np.int64)      # readings equal to the previous one
        self._armed = np.zeros(n, dtype=bool)          # has changed at least once
        self._changed_k = np.full(n, -(2 ** 62), dtype=np.int64)  # sample of the last change
        self._k = -1

    @property
    def params(self) -> ChannelCheckParams:
        return self._params

    @params.setter
    def params(self, value: ChannelCheckParams) -> None:
        if len(value.names) != self._n:
            raise DriversConfigError(f"ChannelMonitor: {self._n} channels, got params for "
                                     f"{len(value.names)}")
        self._params = value

    def reset(self) -> None:
        """Forget the history (the next reading starts a new run on every channel)."""
        self._same[:] = 0
        self._armed[:] = False
        self._changed_k[:] = -(2 ** 62)
        self._k = -1

    def update(self, v: Vec) -> Trip | None:
        p = self._params
        if self._compiled:
            self._k, code, j = kernels.channel_update(
                v, self._last, self._same, self._armed, self._changed_k, self._k,
                p.analog_range, p.frozen_samples)
            if code == kernels.OK:
                return None
            if code == kernels.NON_FINITE:
                return Trip(NON_FINITE_SENSOR, float(v[j]), p.unit, j, detail=p.names[j])
            if code == kernels.RAILED:
                return self._railed(v, j)
            return self._frozen(v, j)
        finite = np.isfinite(v)
        if not finite.all():
            j = first(~finite)
            return Trip(NON_FINITE_SENSOR, float(v[j]), p.unit, j, detail=p.names[j])
        self._k += 1
        k = self._k
        if k > 0:
            changed = v != self._last
            self._same = np.where(changed, 0, self._same + 1)
            self._armed |= changed
            self._changed_k[changed] = k
        np.copyto(self._last, v)
        railed = np.abs(v) >= p.analog_range
        if railed.any():
            return self._railed(v, first(railed))
        N = p.frozen_samples
        if N > 0 and k >= N:
            recent = (k - self._changed_k) < N
            others = int(recent.sum()) - recent
            frozen = self._armed & (self._same >= N) & (others > 0)
            if frozen.any():
                return self._frozen(v, first(frozen))
        return None

    def _railed(self, v: Vec, j: int) -> Trip:
        p = self._params
        return Trip(SENSOR_OUT_OF_RANGE, float(v[j]), p.unit, j,
                    detail=f"{p.names[j]}: at or beyond the +/-{p.analog_range:g} "
                           f"{p.unit} input range")

    def _frozen(self, v: Vec, j: int) -> Trip:
        p = self._params
        return Trip(SENSOR_FROZEN, float(v[j]), p.unit, j,
                    detail=f"{p.names[j]}: bit-identical for {int(self._same[j])} "
                           f"samples while other channels change")
