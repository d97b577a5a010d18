"""The human lower-arm contact position, eq. (22), and the filter that differentiates it::

    x_hat_h_la = x_la - R_la delta(f^e_h_la),  delta = K_hat_s_la^-1 f^e_h_la within the travel
    p'' = w^2 (u - p) - 2 w p'      (HumanMotionFilter, per axis, exact ZOH)

`support_deflection` inverts the spring law with its hard stop.  Why the support frame,
and the filter's discretisation: docs/design/human_estimate.md.
"""

from __future__ import annotations

import math

import numpy as np
from exo4_description.compiled import njit
from exo4_description.support_law import support_deflection
from numpy.typing import ArrayLike, NDArray

from .errors import ParameterError

__all__ = ["human_position_estimate", "support_deflection", "support_deflection_axis",
           "HumanMotionFilter"]

Vec = NDArray[np.float64]


@njit
def support_deflection_axis(f: float, k: float, travel: float, k_stop: float) -> float:
    """m, `support_deflection` on one axis, for the planner's kernel (f N, k N/m)."""
    d = f / k
    if -travel <= d <= travel:
        return d
    return math.copysign(travel + (abs(f) - k * travel) / (k + k_stop), f)


def human_position_estimate(x_la: Vec, R_la: NDArray[np.float64], f_e_la: Vec,
                            k_hat_s_la: Vec, *, travel: float, k_stop: float) -> Vec:
    """Eq. (22): (3,) m in base, x_la - R_la delta(f^e_h_la), delta = K_hat^-1 f^e_h_la
    inside the travel (`support_deflection`).

    R_la (3, 3) base <- lower_arm_support, f_e_la (3,) N in lower_arm_support,
    k_hat_s_la (3,) N/m the diagonal of K_hat_s_la, per support axis; travel m and
    k_stop N/m of the support's hard stop (k_stop = 0: eq. 22 as printed).
    """
    delta = support_deflection(f_e_la, k_hat_s_la, travel=travel, k_stop=k_stop)
    return np.asarray(x_la - R_la @ delta, dtype=np.float64)


class HumanMotionFilter:
    """Critically damped 2nd-order state-variable filter on n axes (exact ZOH)."""

    def __init__(self, cutoff: float, *, t_s: float, n: int = 3):
        if not (math.isfinite(t_s) and t_s > 0):
            raise ParameterError(f"t_s: expected > 0 s, got {t_s}")
        self._t_s = float(t_s)
        # Plain floats: for three axes the scalar recursion is cheaper than numpy calls.
        self._p = [0.0] * n
        self._v = [0.0] * n
        self._F = (1.0, 0.0, 0.0, 1.0)
        self._G = (0.0, 0.0)
        self._w = 0.0
        self.set_cutoff(cutoff)

    @property
    def cutoff(self) -> float:
        """rad/s."""
        return self._w

    @property
    def coefficients(self) -> tuple[float, ...]:
        """(f11, f12, f21, f22, g1, g2, w): the ZOH step p, v <- F (p, v) + G u, and w."""
        return (*self._F, *self._G, self._w)

    def set_cutoff(self, cutoff: float) -> None:
        """Change w (rad/s, below the Nyquist rate); the state is kept."""
        w = float(cutoff)
        if not (math.isfinite(w) and 0 < w < math.pi / self._t_s):
            raise ParameterError(f"human_acc_cutoff: expected 0 < w < pi/t_s = "
                                 f"{math.pi / self._t_s:.1f} rad/s, got {cutoff}")
        T = self._t_s
        e = math.exp(-w * T)
        # exp(A T), A = [[0, 1], [-w^2, -2w]], and its ZOH input column for B = [0, w^2].
        self._F = (e * (1.0 + w * T), e * T, -e * w * w * T, e * (1.0 - w * T))
        self._G = (1.0 - e * (1.0 + w * T), e * w * w * T)
        self._w = w

    def reset(self, p: ArrayLike, v: ArrayLike | None = None) -> None:
        """Start at position p with velocity v (default 0)."""
        self._p = [float(x) for x in np.asarray(p, dtype=np.float64)]
        n = len(self._p)
        self._v = [0.0] * n if v is None else [float(x) for x in np.asarray(v, dtype=float)]

    def step(self, u: Vec) -> tuple[Vec, Vec, Vec]:
        """(p_k, v_k, a_k) for input u_k (n,); advances the state.  Fresh arrays."""
        w = self._w
        w2, w_2 = w * w, 2.0 * w
        f11, f12, f21, f22 = self._F
        g1, g2 = self._G
        uu = u.tolist()
        p, v = self._p, self._v
        a = [w2 * (ui - pi) - w_2 * vi for ui, pi, vi in zip(uu, p, v, strict=True)]
        out = (np.array(p), np.array(v), np.array(a))
        self._p = [f11 * pi + f12 * vi + g1 * ui for ui, pi, vi in zip(uu, p, v, strict=True)]
        self._v = [f21 * pi + f22 * vi + g2 * ui for ui, pi, vi in zip(uu, p, v, strict=True)]
        return out
