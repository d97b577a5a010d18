"""The compliant supports' force law, eqs. (19)-(20), inverted: force -> deflection.

Per support axis the springs give f = k delta inside the travel and add
k_stop (|delta| - travel) sign(delta) beyond it (rig.yaml supports; the hard stop).
The planner's eq. (22) and support_sensing's settle check both need delta from the
measured force, so the inverse lives here, with the rig's data.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["support_deflection"]

Vec = NDArray[np.float64]


def support_deflection(f_e: Vec, k: Vec, *, travel: float, k_stop: float) -> Vec:
    """(3,) m, the deflection delta of a support whose springs give f_e (3,) N.

    Per axis the inverse of f = k delta + k_stop max(|delta| - travel, 0) sign(delta):
    f / k for |f| <= k travel, else sign(f) (travel + (|f| - k travel) / (k + k_stop)).
    k (3,) N/m, travel m, k_stop N/m added beyond the travel (0: f / k everywhere).
    """
    d = f_e / k
    d0, d1, d2 = d.tolist()       # scalar tests: far cheaper than numpy reductions
    if -travel <= d0 <= travel and -travel <= d1 <= travel and -travel <= d2 <= travel:
        return d
    over = np.maximum(np.abs(f_e) - k * travel, 0.0) * (1.0 / (k + k_stop) - 1.0 / k)
    return np.asarray(d + over * np.sign(f_e), dtype=np.float64)
