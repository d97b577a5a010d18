"""The exoskeleton's rigid-body dynamics, eq. (2), with the drives' reflected inertia.

    (M(q) + diag(J_refl)) ddq = tau_m - tau_f - C(q, dq) dq - g(q) - tau_h - tau_stop

solved with pinocchio's ABA on the plant's own copy of the `ExoModel` pinocchio model,
whose `armature` holds diag(J_refl) (plus h * d tau_f / d dq for the linearly implicit
friction step).  The support frames' poses and 6 x 4 Jacobians come from one
`computeJointJacobians` per call.  Mechanical end stops (ASSUMPTION: at the Table C4
range ends, a stiff spring-damper on the link) keep an unsupervised plant in range.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from exo4_description.model import ExoModel
from numpy.typing import NDArray

from exo4_description.config import N_JOINTS, RigConfig
from exo4_description.urdf import LOWER_ARM_FRAME, UPPER_ARM_FRAME

from .errors import SimError

__all__ = ["ArmDynamics", "JointStops", "SupportFrames"]

Vec = NDArray[np.float64]
Mat = NDArray[np.float64]

_WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class JointStops:
    """Mechanical end stops: tau = k pen + b dq while penetrating, never pulling.

    ASSUMPTION: at the Table C4 range ends (the supervision's soft walls act 5 deg
    before them); k = 2000 Nm/rad, b = 5 Nm s/rad: stiff, still resolved by the 0.25 ms
    sub-step with the reflected inertias (~0.03 to 0.1 kg m^2).
    """

    q_min: Vec
    q_max: Vec
    k: float = 2000.0   # Nm/rad
    b: float = 5.0      # Nm s/rad

    def __post_init__(self) -> None:
        object.__setattr__(self, "_bounds", tuple(zip(np.asarray(self.q_min).tolist(),
                                                      np.asarray(self.q_max).tolist(),
                                                      strict=True)))

    def torque(self, q: Vec, dq: Vec) -> Vec | None:
        """(4,) Nm the stops apply (as a load, like tau_h), or None when none is touched."""
        bounds = self._bounds                            # type: ignore[attr-defined]
        if all(lo <= v <= hi for v, (lo, hi) in zip(q.tolist(), bounds, strict=True)):
            return None
        below = q < self.q_min
        above = q > self.q_max
        pen = np.where(below, q - self.q_min, 0.0) + np.where(above, q - self.q_max, 0.0)
        tau = self.k * pen + self.b * dq * (pen != 0)
        # A stop pushes, it does not pull the link back in as it leaves.
        return np.where(pen > 0, np.maximum(tau, 0.0), np.minimum(tau, 0.0))


class SupportFrames(NamedTuple):
    """Both supports at one q: origins (3,) m, rotations base <- support, Jacobians (6, 4)."""

    x_ua: Vec
    R_ua: Mat
    J_ua: Mat
    x_la: Vec
    R_la: Mat
    J_la: Mat


class ArmDynamics:
    """Forward dynamics and support kinematics of the (true) rig for the plant's sub-steps.

    rig: the true rig (link masses/inertias perhaps perturbed); J_refl: (4,) kg m^2,
    the drives' reflected inertia at the output.  One instance per plant (it owns
    pinocchio Data and changes its model's armature).
    """

    def __init__(self, rig: RigConfig, J_refl: Vec) -> None:
        self.exo = ExoModel(rig)
        self.model = self.exo.model
        self.data = self.model.createData()
        J = np.asarray(J_refl, dtype=np.float64)
        if J.shape != (N_JOINTS,) or np.any(J < 0):
            raise SimError(f"ArmDynamics: J_refl must be (4,) >= 0, got {J_refl!r}")
        self.J_refl = J.copy()
        self.model.armature = self.J_refl.copy()
        self._fid_ua = self.model.getFrameId(UPPER_ARM_FRAME)
        self._fid_la = self.model.getFrameId(LOWER_ARM_FRAME)
        self.stops = JointStops(q_min=np.array(rig.joints.q_min),
                                q_max=np.array(rig.joints.q_max))

    def supports(self, q: Vec) -> SupportFrames:
        """Poses and (6, 4) LOCAL_WORLD_ALIGNED Jacobians of both support frames at q."""
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        m_ua, m_la = data.oMf[self._fid_ua], data.oMf[self._fid_la]
        return SupportFrames(
            x_ua=m_ua.translation.copy(), R_ua=m_ua.rotation.copy(),
            J_ua=pin.getFrameJacobian(model, data, self._fid_ua, _WORLD),
            x_la=m_la.translation.copy(), R_la=m_la.rotation.copy(),
            J_la=pin.getFrameJacobian(model, data, self._fid_la, _WORLD))

    def forward(self, q: Vec, dq: Vec, tau: Vec, armature: Vec) -> Vec:
        """ddq (4,) rad/s^2 from (M(q) + diag(armature)) ddq + C dq + g = tau (ABA)."""
        self.model.armature = armature
        return pin.aba(self.model, self.data, q, dq, tau)

    def energy(self, q: Vec, dq: Vec) -> tuple[float, float]:
        """(kinetic, potential) J: 0.5 dq^T (M + diag(J_refl)) dq and the gravity energy."""
        self.model.armature = self.J_refl
        M = pin.crba(self.model, self.data, q)
        M = np.triu(M) + np.triu(M, 1).T
        return (float(0.5 * dq @ M @ dq),
                float(pin.computePotentialEnergy(self.model, self.data, q)))

    def mass_matrix(self, q: Vec) -> Mat:
        """(4, 4) kg m^2, M(q) + diag(J_refl): the inertia the drives and links share."""
        self.model.armature = self.J_refl
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T

    def gravity(self, q: Vec) -> Vec:
        """(4,) Nm, g(q) of the true rig."""
        return np.array(pin.computeGeneralizedGravity(self.model, self.data, q))
