"""The simulated human arm (Section 5): a 4-DOF kinematic chain and an optional impedance.

A 3-DOF shoulder and elbow flexion aligned with the exoskeleton (q_h = q at the start
pose), contacts registered at the supports.  A compliant human is, per attached contact,
m x'' = k (x_p - x) + b (x_p' - x') + f_h; without one the human is infinitely stiff.
The alignment and the default values (assumptions): docs/design/human.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from exo4_description.model import ExoModel
from numpy.typing import ArrayLike, NDArray

from exo4_description.config import N_JOINTS

from .errors import SimError
from .supports import cross

__all__ = ["Anthropometry", "MAN_75KG", "HumanArm", "HumanImpedance"]

Vec = NDArray[np.float64]
Mat = NDArray[np.float64]


@dataclass(frozen=True)
class Anthropometry:
    """Arm segments of a man (rig-data.md: Winter / Dempster fractions, Drillis-Contini)."""

    body_mass: float = 75.0          # kg
    height: float = 1.75             # m
    upper_arm_length: float = 0.326  # m, 0.186 H
    forearm_length: float = 0.256    # m, 0.146 H
    hand_length: float = 0.189       # m, 0.108 H
    upper_arm_mass: float = 2.10     # kg, 0.028 M
    forearm_mass: float = 1.20       # kg, 0.016 M
    hand_mass: float = 0.45          # kg, 0.006 M
    upper_arm_com: float = 0.436     # fraction of the length from the proximal joint
    forearm_com: float = 0.430
    hand_com: float = 0.506

    def __post_init__(self) -> None:
        for key, value in self.__dict__.items():
            if not (math.isfinite(value) and value > 0):
                raise SimError(f"Anthropometry.{key}: expected a finite value > 0, got {value}")


MAN_75KG = Anthropometry()


def _rz(angle: float) -> Mat:
    c, s = math.cos(angle), math.sin(angle)
    return np.array(((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0)))


def _rx(angle: float) -> Mat:
    c, s = math.cos(angle), math.sin(angle)
    return np.array(((1.0, 0.0, 0.0), (0.0, c, -s), (0.0, s, c)))


def _vec3(value: ArrayLike, name: str) -> Vec:
    arr = np.array(value, dtype=np.float64)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise SimError(f"HumanArm.{name}: expected a finite (3,) vector, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class HumanArm:
    """A 4-DOF human arm chain registered to the exoskeleton (docs/design/human.md).

    shoulder: (3,) m, S in base.  alpha: (2,) rad, the fixed twists after q_h1 and q_h2.
    elbow: (3,) m, E - S in the upper-arm frame.  c_ua: (3,) m, the upper-arm contact
    minus S in the upper-arm frame.  c_la: (3,) m, the forearm contact minus E in the
    forearm frame.
    """

    shoulder: Vec
    alpha: Vec
    elbow: Vec
    c_ua: Vec
    c_la: Vec
    anthropometry: Anthropometry = field(default=MAN_75KG)

    def __post_init__(self) -> None:
        for name in ("shoulder", "elbow", "c_ua", "c_la"):
            object.__setattr__(self, name, _vec3(getattr(self, name), name))
        alpha = np.array(self.alpha, dtype=np.float64)
        if alpha.shape != (2,) or not np.all(np.isfinite(alpha)):
            raise SimError(f"HumanArm.alpha: expected (2,) finite twists, got {alpha.tolist()}")
        alpha.setflags(write=False)
        object.__setattr__(self, "alpha", alpha)
        object.__setattr__(self, "_rx1", _rx(float(alpha[0])))
        object.__setattr__(self, "_rx2", _rx(float(alpha[1])))
        # The same chain as a small pinocchio model: the plant asks for the contact
        # positions every sub-step, and one FK call is ~7x cheaper than the numpy chain
        # (`frames`, `contact_velocities` and the tests use the numpy chain).
        model = pin.Model()
        rz = pin.JointModelRZ()
        j1 = model.addJoint(0, rz, pin.SE3(np.eye(3), np.array(self.shoulder)), "q_h1")
        j2 = model.addJoint(j1, rz, pin.SE3(_rx(float(alpha[0])), np.zeros(3)), "q_h2")
        j3 = model.addJoint(j2, rz, pin.SE3(_rx(float(alpha[1])), np.zeros(3)), "q_h3")
        j4 = model.addJoint(j3, rz, pin.SE3(np.eye(3), np.array(self.elbow)), "q_h4")
        f_ua = model.addFrame(pin.Frame("contact_ua", j3, pin.SE3(np.eye(3), np.array(self.c_ua)),
                                        pin.FrameType.OP_FRAME))
        f_la = model.addFrame(pin.Frame("contact_la", j4, pin.SE3(np.eye(3), np.array(self.c_la)),
                                        pin.FrameType.OP_FRAME))
        object.__setattr__(self, "_pin", (model, model.createData(), f_ua, f_la))

    @classmethod
    def registered(cls, model: ExoModel, q_start: ArrayLike, *,
                   shoulder_offset: ArrayLike = (0.0, 0.0, 0.0),
                   elbow_offset: ArrayLike = (0.0, 0.0, 0.0),
                   anthropometric_elbow: bool = False,
                   anthropometry: Anthropometry = MAN_75KG) -> HumanArm:
        """The arm aligned with the exoskeleton at q_start, contacts at the supports.

        shoulder_offset: (3,) m in base, elbow_offset: (3,) m in the upper-arm frame,
        shift the human joint centres away from the exoskeleton's axes (misalignment).
        anthropometric_elbow: put E at the man's upper-arm length along S -> E.
        """
        q0 = np.asarray(q_start, dtype=np.float64)
        rig = model.rig
        rows = {row.frame: row for row in rig.dh}
        try:
            alpha = (rows["sigma_1"].alpha, rows["sigma_2"].alpha)
            d_la = rows["lower_arm_support"].d
        except KeyError as exc:
            raise SimError(f"HumanArm.registered: rig.dh lacks the frame {exc}") from exc
        S, _ = model.frame_placement(q0, "sigma_1")
        p3, R3 = model.frame_placement(q0, "sigma_3")   # R3 = R_u at q_start (alpha_3 = 0)
        x_ua, x_la = model.support_positions(q0)
        elbow = R3.T @ (p3 + R3[:, 2] * d_la - S)
        if anthropometric_elbow:
            elbow = elbow * (anthropometry.upper_arm_length / float(np.linalg.norm(elbow)))
        elbow = elbow + _vec3(elbow_offset, "elbow_offset")
        S_h = S + _vec3(shoulder_offset, "shoulder_offset")
        arm = cls(shoulder=S_h, alpha=np.array(alpha), elbow=elbow, c_ua=np.zeros(3),
                  c_la=np.zeros(3), anthropometry=anthropometry)
        R_u, R_f, E = arm.frames(q0)
        return cls(shoulder=S_h, alpha=np.array(alpha), elbow=elbow,
                   c_ua=R_u.T @ (x_ua - S_h), c_la=R_f.T @ (x_la - E),
                   anthropometry=anthropometry)

    # -- kinematics --------------------------------------------------------------
    def _chain(self, q_h: Vec) -> tuple[Mat, Mat, Mat, Mat]:
        """(R after q_h1 and alpha_1, R after q_h2 and alpha_2, R_u, R_f)."""
        R1 = _rz(float(q_h[0])) @ self._rx1            # type: ignore[attr-defined]
        R2 = R1 @ _rz(float(q_h[1])) @ self._rx2       # type: ignore[attr-defined]
        R_u = R2 @ _rz(float(q_h[2]))
        return R1, R2, R_u, R_u @ _rz(float(q_h[3]))

    def frames(self, q_h: ArrayLike) -> tuple[Mat, Mat, Vec]:
        """(R_u, R_f, E): upper-arm and forearm rotations (base <- segment), elbow centre."""
        qh = _joints(q_h)
        _, _, R_u, R_f = self._chain(qh)
        return R_u, R_f, self.shoulder + R_u @ self.elbow

    def contact_positions(self, q_h: ArrayLike) -> tuple[Vec, Vec]:
        """(x_h_ua, x_h_la), (3,) m each in base: where the human touches the supports."""
        qh = _joints(q_h)
        model, data, f_ua, f_la = self._pin                # type: ignore[attr-defined]
        pin.framesForwardKinematics(model, data, qh)
        return data.oMf[f_ua].translation.copy(), data.oMf[f_la].translation.copy()

    def contact_positions_reference(self, q_h: ArrayLike) -> tuple[Vec, Vec]:
        """`contact_positions` by the plain numpy rotation chain (an independent check)."""
        qh = _joints(q_h)
        _, _, R_u, R_f = self._chain(qh)
        return (self.shoulder + R_u @ self.c_ua,
                self.shoulder + R_u @ self.elbow + R_f @ self.c_la)

    def contact_velocities(self, q_h: ArrayLike, dq_h: ArrayLike) -> tuple[Vec, Vec]:
        """(dx_h_ua, dx_h_la), (3,) m/s each in base, for joint rates dq_h (4,) rad/s."""
        qh, dqh = _joints(q_h), _joints(dq_h, "dq_h")
        R1, R2, R_u, R_f = self._chain(qh)
        w_u = (dqh[0] * np.array((0.0, 0.0, 1.0)) + dqh[1] * R1[:, 2] + dqh[2] * R2[:, 2])
        w_f = w_u + dqh[3] * R_u[:, 2]
        r_e = R_u @ self.elbow
        return (cross(w_u, R_u @ self.c_ua),
                cross(w_u, r_e) + cross(w_f, R_f @ self.c_la))

    def landmarks(self, q_h: ArrayLike) -> tuple[Vec, Vec, Vec]:
        """(shoulder, elbow, wrist) centres in base, m, for plots and checks."""
        R_u, R_f, E = self.frames(q_h)
        a = self.anthropometry
        wrist_dir = R_f @ (self.c_la / max(float(np.linalg.norm(self.c_la)), 1e-9))
        return self.shoulder.copy(), E, E + a.forearm_length * wrist_dir


def _joints(value: ArrayLike, name: str = "q_h") -> Vec:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (N_JOINTS,):
        raise SimError(f"HumanArm: {name} must have shape ({N_JOINTS},), got {arr.shape}")
    return arr


@dataclass(frozen=True)
class HumanImpedance:
    """A compliant human: Cartesian mass-spring-damper at each contact (docs/design/human.md).

    Masses in kg, stiffnesses in N/m, dampings in N s/m, the same on the three axes.
    """

    m_ua: float = 3.0      # kg, ISO/TS 15066 effective mass, upper arm
    k_ua: float = 400.0    # N/m. ASSUMPTION
    b_ua: float = 133.0    # N s/m = 400 N/m * 8.3/25 s. ASSUMPTION
    m_la: float = 2.0      # kg, ISO/TS 15066 effective mass, lower arm and wrist
    k_la: float = 400.0    # N/m. ASSUMPTION
    b_la: float = 133.0    # N s/m. ASSUMPTION

    def __post_init__(self) -> None:
        for key, value in self.__dict__.items():
            if not (math.isfinite(value) and value >= 0) or (key.startswith("m") and value <= 0):
                raise SimError(f"HumanImpedance.{key}: expected a finite value "
                               f"{'> 0' if key.startswith('m') else '>= 0'}, got {value}")

    def step(self, which: str, x: Vec, v: Vec, x_p: Vec, v_p: Vec, f_h: Vec,
             h: float) -> tuple[Vec, Vec]:
        """One linearly implicit Euler step of one contact: (x', v').

        which: "ua" or "la"; x, v: contact position and velocity; x_p, v_p: the
        prescribed motion; f_h: (3,) N, the support's force on the human, held over h.
        The spring and damper are implicit (unconditionally stable), f_h explicit.
        """
        m, k, b = ((self.m_ua, self.k_ua, self.b_ua) if which == "ua"
                   else (self.m_la, self.k_la, self.b_la))
        v_new = (v + (h / m) * (k * (x_p - x) + b * v_p + f_h)) / (1.0 + h * b / m
                                                                   + h * h * k / m)
        return x + h * v_new, v_new
