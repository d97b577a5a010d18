"""Recovery enable: a joint just outside its range does not lock the rig out.

A joint resting at most `recovery_margin` rad outside its range (the arm sagged there
while the drives were off) may be re-enabled in recovery: while it is outside its range
its i_r may only push it back in, at most `recovery_fraction` v_c_max, its
joint_velocity limit is `recovery_dq`, and it trips joint_range if it goes further than
`recovery_margin` out; once every joint is back in range the normal checks hold again
(as an industrial controller lets an operator jog out of a soft limit).  The state
machine (`Supervisor`) decides when; these functions give the limits.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from .checks import Vec
from .params import SupervisorParams

__all__ = ["near_end", "outside", "recovery_limits", "recovery_command"]


def near_end(p: SupervisorParams, q: Vec) -> NDArray[np.bool_]:
    """Joints outside their range or less than recovery_margin inside it."""
    m = p.recovery_margin
    return (q < p.q_min + m) | (q > p.q_max - m)


def outside(p: SupervisorParams, q: Vec) -> NDArray[np.bool_]:
    """Joints outside their Table C4 range."""
    return (q < p.q_min) | (q > p.q_max)


def recovery_limits(p: SupervisorParams, mask: NDArray[np.bool_], out: NDArray[np.bool_]
                    ) -> SupervisorParams:
    """The sample-check limits of a recovery enable: the range widened by
    recovery_margin for the joints in `mask`, |dq| <= recovery_dq for those `out`."""
    m = p.recovery_margin
    return dataclasses.replace(
        p, q_min=np.where(mask, p.q_min - m, p.q_min),
        q_max=np.where(mask, p.q_max + m, p.q_max),
        dq_trip=np.where(out, np.minimum(p.dq_trip, p.recovery_dq), p.dq_trip))


def recovery_command(p: SupervisorParams, i_r: Vec, q: Vec, out: NDArray[np.bool_]) -> Vec:
    """i_r (4,) V of a recovery: the joints in `out` that are still outside their range
    only back into it, at most recovery_fraction v_c_max."""
    lim = p.recovery_fraction * p.v_c_max
    below, above = q < p.q_min, q > p.q_max
    out_ = out & (below | above)
    i_r = np.where(out_, np.clip(i_r, -lim, lim), i_r)
    i_r = np.where(out_ & below, np.maximum(i_r, 0.0), i_r)
    return np.where(out_ & above, np.minimum(i_r, 0.0), i_r)
