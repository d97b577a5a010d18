"""A `Trial`: the exoskeleton's start pose, the attached supports and the contacts' motion.

Frozen; contacts are registered at the supports at the start pose, so every trial
starts with zero force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from exo4_description.config import N_JOINTS

from ..errors import TrialError
from .motions import NAN3, CircleMotion, ContactMotion, frozen_array

__all__ = ["Trial"]

Vec = NDArray[np.float64]


@dataclass(frozen=True)
class Trial:
    """One coupling trial: start pose, attached supports and the contacts' motion.

    q_start: (4,) rad, the exoskeleton's start pose (the contacts are registered
    there).  duration: s, how long the runner should run it.  motion: the prescribed
    contact motion (None when nothing is attached).  reference: a task-space
    reference for the lower-arm support (the open-loop circle of Fig. 17), or None.
    """

    name: str
    q_start: Vec
    duration: float
    attach_ua: bool
    attach_la: bool
    motion: ContactMotion | None = None
    reference: CircleMotion | None = None
    description: str = ""
    parameters: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "q_start", frozen_array(self.q_start, (N_JOINTS,), "q_start"))
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise TrialError(f"Trial {self.name}: duration must be > 0 s, got {self.duration}")
        if (self.attach_ua or self.attach_la) and self.motion is None:
            raise TrialError(f"Trial {self.name}: an attached support needs a contact motion")
        object.__setattr__(self, "parameters", dict(self.parameters))

    def human_positions(self, t: float) -> tuple[Vec, Vec]:
        """(x_h_ua, x_h_la) at t, (3,) m in base; NaN for a support that is not attached."""
        if self.motion is None:
            return NAN3, NAN3
        ua, la = self.motion.positions(t)
        return (ua if self.attach_ua else NAN3), (la if self.attach_la else NAN3)

    def human_positions_many(self, t: Vec) -> Vec:
        """(n, 2, 3) m: `human_positions` at the times t (n,), rows ua, la; vectorised
        where the motion has `positions_many`, else one call per time."""
        times = np.asarray(t, dtype=np.float64)
        out = np.full((len(times), 2, 3), np.nan)
        many = getattr(self.motion, "positions_many", None)
        if self.motion is None:
            return out
        if many is not None:
            ua, la = many(times)
            out[:, 0], out[:, 1] = ua, la
        else:
            for k, tk in enumerate(times.tolist()):
                out[k, 0], out[k, 1] = self.motion.positions(tk)
        if not self.attach_ua:
            out[:, 0] = np.nan
        if not self.attach_la:
            out[:, 1] = np.nan
        return out

    def human_velocities(self, t: float) -> tuple[Vec, Vec]:
        """(dx_h_ua, dx_h_la) at t, (3,) m/s in base; NaN for a detached support."""
        if self.motion is None:
            return NAN3, NAN3
        ua, la = self.motion.velocities(t)
        return (ua if self.attach_ua else NAN3), (la if self.attach_la else NAN3)

