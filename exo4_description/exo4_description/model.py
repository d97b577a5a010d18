"""The exo4 rig model on pinocchio: both supports' kinematics and the dynamics of eq. (2).

A pure numpy API in SI units.  `ExoModel` builds a pinocchio model from the URDF
generated from config/rig.yaml, so the model and the configuration can never
drift apart.  Each instance owns its pinocchio Data; use one instance per thread.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from .config import N_JOINTS, RigConfig, load_rig
from .errors import InputError
from .urdf import BASE_FRAME, LOWER_ARM_FRAME, UPPER_ARM_FRAME, build_urdf
from .validate import as_vector

__all__ = ["ExoModel", "SupportKinematics"]

Vec = NDArray[np.float64]
Mat = NDArray[np.float64]


@dataclass(frozen=True)
class SupportKinematics:
    """Poses and linear Jacobians of both supports at one (q, dq) (Appendix A).

    Base-frame quantities are in base (Sigma_0); `Je_*` are in the support frames.
    """

    x_ua: Vec       # (3,) m, origin of upper_arm_support in base
    R_ua: Mat       # (3, 3) rotation base <- upper_arm_support
    x_la: Vec       # (3,) m, origin of lower_arm_support in base
    R_la: Mat       # (3, 3) rotation base <- lower_arm_support
    J_v_ua: Mat     # (3, 4) m/rad, dx_ua = J_v_ua dq, in base
    J_v_la: Mat     # (3, 4) m/rad, in base
    Je_v_ua: Mat    # (3, 4) m/rad, in upper_arm_support (= R_ua^T J_v_ua)
    Je_v_la: Mat    # (3, 4) m/rad, in lower_arm_support (= R_la^T J_v_la)
    dJdq_ua: Vec    # (3,) m/s^2, dJ_v_ua/dt dq, in base
    dJdq_la: Vec    # (3,) m/s^2, dJ_v_la/dt dq, in base


class ExoModel:
    """Kinematics and dynamics of the 4-ADOF exoskeleton (eqs. 1-3, A.1-A.3).

    gravity: (3,) m/s^2 in base; defaults to the configuration's.  A worn
    exoskeleton tilts with the torso (Section 4.2), so it is a parameter.
    """

    def __init__(self, rig: RigConfig | None = None, *, gravity: ArrayLike | None = None):
        self.rig = rig if rig is not None else load_rig()
        self.model = pin.buildModelFromXML(build_urdf(self.rig))
        g = self.rig.gravity if gravity is None else as_vector(gravity, 3, "gravity")
        self.model.gravity.linear = np.array(g, dtype=np.float64)
        self.data = self.model.createData()
        if self.model.nq != N_JOINTS:
            raise InputError(f"URDF gives {self.model.nq} joints, expected {N_JOINTS}")
        self._fid_ua = self.model.getFrameId(UPPER_ARM_FRAME)
        self._fid_la = self.model.getFrameId(LOWER_ARM_FRAME)
        self._zero = np.zeros(N_JOINTS)

    # -- configuration ---------------------------------------------------------
    @property
    def gravity(self) -> Vec:
        """(3,) m/s^2 gravity in base."""
        return np.array(self.model.gravity.linear)

    @property
    def q_min(self) -> Vec:
        """(4,) rad lower joint limits (Table C4, D-H convention)."""
        return np.array(self.rig.joints.q_min)

    @property
    def q_max(self) -> Vec:
        """(4,) rad upper joint limits (Table C4, D-H convention)."""
        return np.array(self.rig.joints.q_max)

    def q_from_measured(self, q_m: ArrayLike) -> Vec:
        """Eq. (1): D-H angles q = q_m + q_0 from the measured joint angles."""
        return as_vector(q_m, N_JOINTS, "q_m") + self.rig.q_0

    def measured_from_q(self, q: ArrayLike) -> Vec:
        """Inverse of eq. (1): q_m = q - q_0."""
        return as_vector(q, N_JOINTS, "q") - self.rig.q_0

    def within_limits(self, q: ArrayLike) -> bool:
        """True when every joint angle is inside its Table C4 range."""
        qv = as_vector(q, N_JOINTS, "q")
        return bool(np.all(qv >= self.rig.joints.q_min) and np.all(qv <= self.rig.joints.q_max))

    def mid_range(self) -> Vec:
        """(4,) rad, the middle of every joint range: a safe, well-conditioned pose."""
        return 0.5 * (self.q_min + self.q_max)

    # -- kinematics ------------------------------------------------------------
    def kinematics(self, q: ArrayLike, dq: ArrayLike | None = None) -> SupportKinematics:
        """Both supports' poses, linear Jacobians and dJ/dt dq at (q, dq)."""
        qv = as_vector(q, N_JOINTS, "q")
        dqv = self._zero if dq is None else as_vector(dq, N_JOINTS, "dq")
        model, data = self.model, self.data
        # Zero acceleration: the frame's classical acceleration is then dJ/dt dq.
        pin.forwardKinematics(model, data, qv, dqv, self._zero)
        pin.computeJointJacobians(model, data, qv)
        pin.updateFramePlacements(model, data)
        world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        out = {}
        for tag, fid in (("ua", self._fid_ua), ("la", self._fid_la)):
            placement = data.oMf[fid]
            R = np.array(placement.rotation)
            J = np.array(pin.getFrameJacobian(model, data, fid, world)[:3, :])
            acc = pin.getFrameClassicalAcceleration(model, data, fid, world).linear
            out[f"x_{tag}"] = np.array(placement.translation)
            out[f"R_{tag}"] = R
            out[f"J_v_{tag}"] = J
            out[f"Je_v_{tag}"] = R.T @ J
            out[f"dJdq_{tag}"] = np.array(acc)
        return SupportKinematics(**out)

    def support_positions(self, q: ArrayLike) -> tuple[Vec, Vec]:
        """(x_ua, x_la), (3,) m each in base: forward kinematics only."""
        qv = as_vector(q, N_JOINTS, "q")
        pin.framesForwardKinematics(self.model, self.data, qv)
        return (np.array(self.data.oMf[self._fid_ua].translation),
                np.array(self.data.oMf[self._fid_la].translation))

    def frame_placement(self, q: ArrayLike, frame: str) -> tuple[Vec, Mat]:
        """(position (3,) m, rotation (3, 3)) of any URDF frame in base."""
        qv = as_vector(q, N_JOINTS, "q")
        if not self.model.existFrame(frame):
            raise InputError(f"unknown frame {frame!r}; known: "
                             f"{[f.name for f in self.model.frames]}")
        pin.framesForwardKinematics(self.model, self.data, qv)
        m = self.data.oMf[self.model.getFrameId(frame)]
        return np.array(m.translation), np.array(m.rotation)

    # -- dynamics (eq. 2) --------------------------------------------------------
    def mass_matrix(self, q: ArrayLike) -> Mat:
        """(4, 4) kg m^2, M(q), symmetric positive definite."""
        qv = as_vector(q, N_JOINTS, "q")
        M = pin.crba(self.model, self.data, qv)
        return np.triu(M) + np.triu(M, 1).T

    def coriolis(self, q: ArrayLike, dq: ArrayLike) -> Vec:
        """(4,) Nm, the Coriolis and centrifugal term C(q, dq) dq."""
        qv = as_vector(q, N_JOINTS, "q")
        dqv = as_vector(dq, N_JOINTS, "dq")
        return np.array(pin.rnea(self.model, self.data, qv, dqv, self._zero)
                        - pin.computeGeneralizedGravity(self.model, self.data, qv))

    def gravity_torque(self, q: ArrayLike) -> Vec:
        """(4,) Nm, g(q)."""
        qv = as_vector(q, N_JOINTS, "q")
        return np.array(pin.computeGeneralizedGravity(self.model, self.data, qv))

    def inverse_dynamics(self, q: ArrayLike, dq: ArrayLike, ddq: ArrayLike) -> Vec:
        """(4,) Nm, M ddq + C dq + g (RNEA)."""
        return np.array(pin.rnea(self.model, self.data, as_vector(q, N_JOINTS, "q"),
                                 as_vector(dq, N_JOINTS, "dq"),
                                 as_vector(ddq, N_JOINTS, "ddq")))

    def forward_dynamics(self, q: ArrayLike, dq: ArrayLike, tau: ArrayLike) -> Vec:
        """(4,) rad/s^2, ddq from M ddq + C dq + g = tau (ABA)."""
        return np.array(pin.aba(self.model, self.data, as_vector(q, N_JOINTS, "q"),
                                as_vector(dq, N_JOINTS, "dq"),
                                as_vector(tau, N_JOINTS, "tau")))

    def potential_energy(self, q: ArrayLike) -> float:
        """J, gravitational potential energy at q (zero at the base origin)."""
        return float(pin.computePotentialEnergy(self.model, self.data,
                                                as_vector(q, N_JOINTS, "q")))

    def kinetic_energy(self, q: ArrayLike, dq: ArrayLike) -> float:
        """J, 0.5 dq^T M(q) dq."""
        return float(pin.computeKineticEnergy(self.model, self.data,
                                              as_vector(q, N_JOINTS, "q"),
                                              as_vector(dq, N_JOINTS, "dq")))

    @property
    def base_frame(self) -> str:
        """Name of the base frame (Sigma_0)."""
        return BASE_FRAME
