"""Command-side limits of i_r: saturation at v_c_max and the soft walls.

Positive i_r drives q up.  The soft walls: within `soft_wall` rad of either end of a
joint's Table C4 range the part of i_r that drives the joint further towards that end is
scaled down linearly, to zero at the end; i_r away from the end passes.  The wall only
takes the drive's own push away: gravity or the human can still move the joint to the
end, where the joint_range check makes a protective stop.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .checks import Vec

__all__ = ["saturate", "soft_wall_limit"]


def saturate(i_r: Vec, v_c_max: Vec) -> tuple[Vec, NDArray[np.bool_]]:
    """(clip(i_r, -v_c_max, v_c_max), which joints were clipped)."""
    return np.clip(i_r, -v_c_max, v_c_max), np.abs(i_r) > v_c_max


def soft_wall_limit(i_r: Vec, q: Vec, q_min: Vec, q_max: Vec, width: float
                    ) -> tuple[Vec, NDArray[np.bool_]]:
    """Command-side soft walls: (limited i_r (4,) V, which joints were limited).

    Positive i_r drives q up (i_r = (h_c/k_t) tau_r, tau_r = c eta (q_r - q), eq. 18/25).
    The part pushing towards the nearer range end is scaled by the distance to that end
    over `width` (1 at `width` rad from the end, 0 at and beyond it); the part pushing
    away is not touched.  width = 0 returns i_r unchanged.
    """
    if width <= 0:
        return i_r, np.zeros(i_r.shape, dtype=bool)
    up = np.clip((q_max - q) / width, 0.0, 1.0)
    down = np.clip((q - q_min) / width, 0.0, 1.0)
    out = np.where(i_r > 0, i_r * up, i_r * down)
    return out, out != i_r
