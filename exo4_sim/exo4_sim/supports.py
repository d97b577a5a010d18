"""The two mechanically decoupled 3-D compliant arm supports (eqs. 19-20, A.3, Fig. 14)::

    delta = R^T (x - x_h),   f^e_h = K_s delta (per axis, + k_stop beyond the travel)  (20)
    tau_h = J_v^T f + J_w^T (r x f),   f = R f^e_h,  r = x_h - x                       (A.3)

f^e_h is the force ON THE HUMAN, in the support frame.  The stop and the moment term:
docs/design/supports.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from exo4_description.config import SupportParams

from .errors import SimError

__all__ = ["SupportSpring", "reaction", "cross"]

Vec = NDArray[np.float64]
Mat = NDArray[np.float64]


def cross(a: Vec, b: Vec) -> Vec:
    """a x b for (3,) vectors (np.cross costs ~15 us per call on short vectors)."""
    return np.array((a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]))


@dataclass(frozen=True)
class SupportSpring:
    """Three decoupled springs with hard stops, in one support frame (eq. 19).

    k_s: (3,) N/m per axis (diag K_s); travel: m each way before the stop;
    k_stop: N/m added per axis beyond the travel.
    """

    k_s: Vec
    travel: float
    k_stop: float

    def __post_init__(self) -> None:
        k = np.array(self.k_s, dtype=np.float64).reshape(-1)
        if k.shape != (3,) or not np.all(np.isfinite(k)) or np.any(k <= 0):
            raise SimError(f"SupportSpring.k_s: expected (3,) finite values > 0 N/m, "
                           f"got {np.asarray(self.k_s).tolist()}")
        if not (np.isfinite(self.travel) and self.travel > 0):
            raise SimError(f"SupportSpring.travel: expected > 0 m, got {self.travel}")
        if not (np.isfinite(self.k_stop) and self.k_stop >= 0):
            raise SimError(f"SupportSpring.k_stop: expected >= 0 N/m, got {self.k_stop}")
        k.setflags(write=False)
        object.__setattr__(self, "k_s", k)
        # Equal stiffness on the three axes: inside the travel f is parallel to the
        # deflection, so the moment term of `reaction` is zero and can be skipped.
        object.__setattr__(self, "_isotropic", bool(np.all(k == k[0])))
        object.__setattr__(self, "travel", float(self.travel))
        object.__setattr__(self, "k_stop", float(self.k_stop))

    @classmethod
    def from_params(cls, params: SupportParams, *, k_s: ArrayLike | None = None) -> SupportSpring:
        """From rig.yaml's support entry; `k_s` (scalar or (3,)) overrides the stiffness."""
        if k_s is None:
            stiffness = np.array(params.k_s)
        else:
            stiffness = np.broadcast_to(np.asarray(k_s, dtype=np.float64), (3,)).copy()
        return cls(k_s=stiffness, travel=params.travel, k_stop=params.k_stop)

    def force(self, delta: Vec) -> Vec:
        """(3,) N, f^e_h on the human in the support frame for the displacement delta (3,) m."""
        return self.force_and_parallel(delta)[0]

    def force_and_parallel(self, delta: Vec) -> tuple[Vec, bool]:
        """(f^e_h, whether f^e_h is parallel to delta): isotropic springs inside the travel."""
        f = self.k_s * delta
        travel = self.travel
        d0, d1, d2 = delta.tolist()   # scalar tests: far cheaper than numpy reductions
        if -travel <= d0 <= travel and -travel <= d1 <= travel and -travel <= d2 <= travel:
            return f, self._isotropic                 # type: ignore[attr-defined]
        over = np.abs(delta) - travel
        return f + self.k_stop * np.maximum(over, 0.0) * np.sign(delta), False

    def energy(self, delta: Vec) -> float:
        """J stored in the springs and stops at the displacement delta (3,) m."""
        over = np.maximum(np.abs(delta) - self.travel, 0.0)
        return float(0.5 * np.sum(self.k_s * delta**2) + 0.5 * self.k_stop * np.sum(over**2))


def reaction(J6: Mat, R: Mat, x: Vec, x_h: Vec, f_e: Vec, *,
             parallel: bool = False) -> tuple[Vec, Vec]:
    """(f, tau_h): f (3,) N on the human in base and tau_h (4,) Nm, the load torque.

    J6: (6, 4) the support frame's Jacobian [J_v; J_w] in base axes (pinocchio's
    LOCAL_WORLD_ALIGNED), R: (3, 3) base <- support, x: (3,) m support origin,
    x_h: (3,) m the human contact, f_e: (3,) N the force on the human in the support
    frame.  tau_h = J_v^T f + J_w^T ((x_h - x) x f), docs/design/supports.md.
    parallel: the caller knows f is parallel to x_h - x (the moment is zero).
    """
    f = R @ f_e
    if parallel:
        return f, f @ J6[:3]
    return f, f @ J6[:3] + cross(x_h - x, f) @ J6[3:]
