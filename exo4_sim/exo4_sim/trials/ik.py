"""Damped least-squares IK along a path of lower-arm support positions."""

from __future__ import annotations

import numpy as np
from exo4_description.model import ExoModel
from numpy.typing import ArrayLike, NDArray

from exo4_description.config import N_JOINTS

from ..errors import TrialError

__all__ = ["track_ik"]

Vec = NDArray[np.float64]


def track_ik(model: ExoModel, q_start: ArrayLike, points: ArrayLike, *,
             damping: float = 1e-3, iterations: int = 20,
             tol: float = 1e-7) -> tuple[Vec, Vec]:
    """Follow lower-arm support positions by damped least squares: (q path (N, 4), error (N,)).

    Each point starts from the previous solution, so the redundant DOF moves
    continuously (a minimum-norm path, as the planner's J_v_la^+ would choose).
    The errors are |x_la(q) - point| in m.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise TrialError(f"track_ik: points must be (N, 3), got {pts.shape}")
    q = np.array(q_start, dtype=np.float64)
    path = np.empty((len(pts), N_JOINTS))
    err = np.empty(len(pts))
    lam2 = damping**2
    for k, target in enumerate(pts):
        for _ in range(iterations):
            kin = model.kinematics(q)
            e = target - kin.x_la
            if float(e @ e) < tol**2:
                break
            J = kin.J_v_la
            q = q + J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(3), e)
        path[k] = q
        err[k] = float(np.linalg.norm(target - model.support_positions(q)[1]))
    return path, err
