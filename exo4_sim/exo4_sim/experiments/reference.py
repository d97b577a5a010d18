"""Open-loop joint references: the planner bypassed (Fig. 17).

"Open-loop position control in task space" (Sec. 7): the lower-arm support is made to
follow a 10 cm circle at 0.32 Hz with nothing attached, the current loop fed a joint
reference computed beforehand.  `circle_joint_reference` solves the inverse kinematics
of the circle at every tick by damped least squares on the NOMINAL ExoModel
(`exo4_sim.trials.track_ik`: each point starts from the previous solution, so the
redundant DOF moves continuously, as J_v_la^+ would move it).
`JointReferencePlayer` stands in the planner's slot of `ClosedLoop` and plays the table.

Timing: like the planner, the player's output at tick k is used by the current loop
at tick k+1, so it returns the reference for t_{k+1} (no extra tick of lag).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from exo4_description.model import ExoModel
from numpy.typing import ArrayLike, NDArray

from exo4_description.config import N_JOINTS

from ..trials import Trial, track_ik
from .errors import ExperimentError

__all__ = ["JointReference", "JointReferencePlayer", "ReferenceOutput",
           "circle_joint_reference"]

Vec = NDArray[np.float64]
_NAN3 = np.full(3, np.nan)
_NAN3.setflags(write=False)


@dataclass(frozen=True)
class JointReference:
    """A joint reference sampled at the ticks: q_r (N, 4) rad, and the task points it
    was solved for, x_ref (N, 3) m in base, with the IK residual err (N,) m."""

    t: Vec
    q_r: Vec
    x_ref: Vec
    err: Vec

    def __post_init__(self) -> None:
        n = len(self.t)
        for name, shape in (("q_r", (n, N_JOINTS)), ("x_ref", (n, 3)), ("err", (n,))):
            arr = np.array(getattr(self, name), dtype=np.float64)
            if arr.shape != shape or not np.all(np.isfinite(arr)):
                raise ExperimentError(f"JointReference.{name}: expected finite {shape}, "
                                      f"got {arr.shape}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)


def circle_joint_reference(model: ExoModel, trial: Trial, n: int, t_s: float, *,
                           damping: float = 1e-3, tol: float = 1e-6) -> JointReference:
    """IK of `trial.reference` (a task-space circle) at t_k = k t_s, k = 0 .. n.

    Row k is the reference for t_k; n + 1 rows so the player can always look one tick
    ahead.  Raises ExperimentError when the IK misses a point by more than `tol` m.
    """
    if trial.reference is None:
        raise ExperimentError(f"trial {trial.name!r} has no task-space reference")
    t = np.arange(n + 1, dtype=np.float64) * t_s
    pts = np.array([trial.reference.state(float(tk))[0] for tk in t])
    q, err = track_ik(model, trial.q_start, pts, damping=damping)
    worst = float(err.max())
    if worst > tol:
        raise ExperimentError(f"circle_joint_reference: the IK misses the circle by "
                              f"{worst * 1e3:.3f} mm (tolerance {tol * 1e3:.3f} mm)")
    return JointReference(t=t, q_r=q, x_ref=pts, err=err)


@dataclass(frozen=True)
class ReferenceOutput:
    """What the player gives the loop in the planner's place."""

    q_r: Vec          # (4,) rad
    x_hat_h_la: Vec   # (3,) NaN: there is no human estimate in open loop
    valid: bool = True


class JointReferencePlayer:
    """Plays a `JointReference` in the planner's slot (module docstring)."""

    def __init__(self, reference: JointReference) -> None:
        self.reference = reference
        self._k = 0

    def reset(self, q: ArrayLike, dq: ArrayLike) -> None:
        """Back to the first tick (the measured state is not used: open loop)."""
        self._k = 0

    def step(self, q: ArrayLike, dq: ArrayLike, f_e_ua: ArrayLike, f_e_la: ArrayLike, *,
             limited: ArrayLike | None = None) -> ReferenceOutput:
        """The reference for the next tick, t_{k+1} (held at the table's end); an open-loop
        table does not react to `limited`."""
        table = self.reference.q_r
        k = min(self._k + 1, len(table) - 1)
        self._k += 1
        return ReferenceOutput(q_r=table[k], x_hat_h_la=_NAN3)
