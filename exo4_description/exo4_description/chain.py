"""Compiled kinematics of the rig's serial chain: both supports' `SupportKinematics` (eqs. A.1-A.3).

With o_i, z_i joint i's origin and axis in base, w_i its angular velocity and p a support
frame's origin on joint j::

    J_v[:, i] = z_i x (p - o_i)   (i <= j, else 0),   v_p = J_v dq
    dJ/dt dq  = sum_{i<=j} dq_i ((w_i x z_i) x (p - o_i) + z_i x (v_p - v_{o_i}))

The chain's constants come from `ExoModel`'s pinocchio model (docs/design/chain.md).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .compiled import njit
from .config import N_JOINTS
from .errors import InputError
from .model import ExoModel, SupportKinematics
from .urdf import LOWER_ARM_FRAME, UPPER_ARM_FRAME
from .validate import as_vector

__all__ = ["SupportChain", "chain_kinematics", "chain_update", "chain_views"]

Vec = NDArray[np.float64]


@njit
def chain_kinematics(q, dq, joint_R, joint_p, frame_joint, frame_R, frame_p,
                     oR, o, w, vo, x, R, J, Je, dJdq):
    """Both frames' x, R, J_v, Je_v = R^T J_v and dJ/dt dq at (q, dq), in place.

    joint_R, joint_p (n, 3, 3), (n, 3): joint i's placement in joint i-1's frame (base
    for i = 0); frame_joint, frame_R, frame_p: each frame's joint and placement on it.
    oR, o, w, vo: scratch (n, 3, 3), (n, 3) x 3.  x, R, J, Je, dJdq: the outputs, one
    row per frame: (m, 3), (m, 3, 3), (m, 3, 4), (m, 3, 4), (m, 3).
    """
    n = q.shape[0]
    for i in range(n):
        for r in range(3):
            for c in range(3):
                if i == 0:
                    b = joint_R[0, r, c]
                else:
                    b = (oR[i - 1, r, 0] * joint_R[i, 0, c] + oR[i - 1, r, 1] * joint_R[i, 1, c]
                         + oR[i - 1, r, 2] * joint_R[i, 2, c])
                oR[i, r, c] = b                      # before the joint's own rotation
            if i == 0:
                o[0, r] = joint_p[0, r]
            else:
                o[i, r] = (o[i - 1, r] + oR[i - 1, r, 0] * joint_p[i, 0]
                           + oR[i - 1, r, 1] * joint_p[i, 1] + oR[i - 1, r, 2] * joint_p[i, 2])
        cq = math.cos(q[i])
        sq = math.sin(q[i])
        for r in range(3):                           # oR_i = oR_i,before Rot_z(q_i)
            b0 = oR[i, r, 0]
            b1 = oR[i, r, 1]
            oR[i, r, 0] = cq * b0 + sq * b1
            oR[i, r, 1] = cq * b1 - sq * b0
            w[i, r] = (0.0 if i == 0 else w[i - 1, r]) + oR[i, r, 2] * dq[i]
    for i in range(n):                               # v_{o_i} = sum_{k<i} z_k x (o_i - o_k) dq_k
        for r in range(3):
            vo[i, r] = 0.0
        for k in range(i):
            _cross_add(oR[k, 0, 2], oR[k, 1, 2], oR[k, 2, 2], o[i, 0] - o[k, 0],
                       o[i, 1] - o[k, 1], o[i, 2] - o[k, 2], dq[k], vo[i])
    for f in range(frame_joint.shape[0]):
        j = frame_joint[f]
        for r in range(3):
            x[f, r] = (o[j, r] + oR[j, r, 0] * frame_p[f, 0] + oR[j, r, 1] * frame_p[f, 1]
                       + oR[j, r, 2] * frame_p[f, 2])
            for c in range(3):
                R[f, r, c] = (oR[j, r, 0] * frame_R[f, 0, c] + oR[j, r, 1] * frame_R[f, 1, c]
                              + oR[j, r, 2] * frame_R[f, 2, c])
        v0 = v1 = v2 = 0.0                           # v_p = J_v dq
        for i in range(n):
            for r in range(3):
                J[f, r, i] = 0.0
            if i <= j:
                _cross_add(oR[i, 0, 2], oR[i, 1, 2], oR[i, 2, 2], x[f, 0] - o[i, 0],
                           x[f, 1] - o[i, 1], x[f, 2] - o[i, 2], 1.0, J[f, :, i])
            v0 += J[f, 0, i] * dq[i]
            v1 += J[f, 1, i] * dq[i]
            v2 += J[f, 2, i] * dq[i]
        for r in range(3):
            dJdq[f, r] = 0.0
        for i in range(j + 1):
            z0, z1, z2 = oR[i, 0, 2], oR[i, 1, 2], oR[i, 2, 2]
            w0, w1, w2 = w[i, 0], w[i, 1], w[i, 2]
            _cross_add(w1 * z2 - w2 * z1, w2 * z0 - w0 * z2, w0 * z1 - w1 * z0,
                       x[f, 0] - o[i, 0], x[f, 1] - o[i, 1], x[f, 2] - o[i, 2], dq[i],
                       dJdq[f])
            _cross_add(z0, z1, z2, v0 - vo[i, 0], v1 - vo[i, 1], v2 - vo[i, 2], dq[i],
                       dJdq[f])
        for r in range(3):
            for c in range(n):
                Je[f, r, c] = (R[f, 0, r] * J[f, 0, c] + R[f, 1, r] * J[f, 1, c]
                               + R[f, 2, r] * J[f, 2, c])


@njit
def _cross_add(a0, a1, a2, b0, b1, b2, s, out):
    """out (3,) += s (a x b)."""
    out[0] += s * (a1 * b2 - a2 * b1)
    out[1] += s * (a2 * b0 - a0 * b2)
    out[2] += s * (a0 * b1 - a1 * b0)


@njit
def chain_views(const, work, n, m):
    """The arrays of `chain_kinematics` packed in `const` (the chain's constants) and
    `work` (its scratch and outputs): joint_R, joint_p, frame_R, frame_p, oR, o, w, vo,
    x, R, J, Je, dJdq, as views (SupportChain's layout, one place for it)."""
    joint_R = const[:9 * n].reshape((n, 3, 3))
    joint_p = const[9 * n:12 * n].reshape((n, 3))
    frame_R = const[12 * n:12 * n + 9 * m].reshape((m, 3, 3))
    frame_p = const[12 * n + 9 * m:12 * n + 12 * m].reshape((m, 3))
    oR = work[:9 * n].reshape((n, 3, 3))
    o = work[9 * n:12 * n].reshape((n, 3))
    w = work[12 * n:15 * n].reshape((n, 3))
    vo = work[15 * n:18 * n].reshape((n, 3))
    k = 18 * n
    x = work[k:k + 3 * m].reshape((m, 3))
    R = work[k + 3 * m:k + 12 * m].reshape((m, 3, 3))
    J = work[k + 12 * m:k + 12 * m + 3 * m * n].reshape((m, 3, n))
    Je = work[k + 12 * m + 3 * m * n:k + 12 * m + 6 * m * n].reshape((m, 3, n))
    dJdq = work[k + 12 * m + 6 * m * n:k + 15 * m + 6 * m * n].reshape((m, 3))
    return joint_R, joint_p, frame_R, frame_p, oR, o, w, vo, x, R, J, Je, dJdq


@njit
def chain_update(q, dq, const, frame_joint, work):
    """`chain_kinematics` on the packed arrays (`chain_views`), in place."""
    jR, jp, fR, fp, oR, o, w, vo, x, R, J, Je, dJdq = chain_views(
        const, work, q.shape[0], frame_joint.shape[0])
    chain_kinematics(q, dq, jR, jp, frame_joint, fR, fp, oR, o, w, vo, x, R, J, Je, dJdq)


class SupportChain:
    """Kinematics of `model`'s supports by `chain_kinematics`, into buffers it owns.

    `update(q, dq)` fills the read-only buffers x, R, J_v, Je_v, dJdq (row 0 the
    upper-arm support, row 1 the lower-arm support) and allocates nothing; use one
    instance per thread.  `kinematics(q, dq)` returns a `SupportKinematics` of copies.
    """

    FRAMES = (UPPER_ARM_FRAME, LOWER_ARM_FRAME)

    x: Vec          # (2, 3) m, support origins in base
    R: Vec          # (2, 3, 3) rotations base <- support
    J_v: Vec        # (2, 3, 4) m/rad, in base
    Je_v: Vec       # (2, 3, 4) m/rad, in the support frames (R^T J_v)
    dJdq: Vec       # (2, 3) m/s^2, dJ_v/dt dq in base

    def __init__(self, model: ExoModel):
        pm = model.model
        n = pm.njoints - 1                               # joint 0 is pinocchio's universe
        if n != N_JOINTS or list(pm.parents) != [0, *range(n)]:
            raise InputError(f"SupportChain: expected a serial chain of {N_JOINTS} joints, "
                             f"got parents {list(pm.parents)}")
        for i in range(1, n + 1):
            if pm.joints[i].shortname() != "JointModelRZ":
                raise InputError(f"SupportChain: joint {pm.names[i]} is "
                                 f"{pm.joints[i].shortname()}, expected a revolute about z")
        frames = [pm.frames[pm.getFrameId(name)] for name in self.FRAMES]
        m = len(frames)
        self.frame_joint = np.array([f.parentJoint - 1 for f in frames], dtype=np.int64)
        self.const = np.concatenate(
            [np.ravel([pm.jointPlacements[i].rotation for i in range(1, n + 1)]),
             np.ravel([pm.jointPlacements[i].translation for i in range(1, n + 1)]),
             np.ravel([f.placement.rotation for f in frames]),
             np.ravel([f.placement.translation for f in frames])])
        self.work = np.zeros(18 * n + 15 * m + 6 * m * n)
        views = chain_views(self.const, self.work, n, m)
        if not all(np.shares_memory(v, self.work) for v in views[4:]):  # pragma: no cover
            raise InputError("SupportChain: the packed views do not share the buffer")
        # Read-only views for the readers; the kernel writes `work` itself.
        self.x, self.R, self.J_v, self.Je_v, self.dJdq = (_read_only(a) for a in views[8:])
        self.const.setflags(write=False)
        self.update(np.zeros(n), np.zeros(n))       # compiles (or loads) the kernel now

    def update(self, q: Vec, dq: Vec) -> None:
        """Fill the buffers at q (4,) rad, dq (4,) rad/s: float64 arrays, unchecked
        (a non-finite input gives non-finite outputs)."""
        chain_update(q, dq, self.const, self.frame_joint, self.work)

    def kinematics(self, q: ArrayLike, dq: ArrayLike | None = None) -> SupportKinematics:
        """What `ExoModel.kinematics` returns, from the compiled chain (checked inputs)."""
        qv = as_vector(q, N_JOINTS, "q")
        dqv = np.zeros(N_JOINTS) if dq is None else as_vector(dq, N_JOINTS, "dq")
        self.update(qv, dqv)
        out = {}
        for row, tag in enumerate(("ua", "la")):
            out[f"x_{tag}"] = self.x[row].copy()
            out[f"R_{tag}"] = self.R[row].copy()
            out[f"J_v_{tag}"] = self.J_v[row].copy()
            out[f"Je_v_{tag}"] = self.Je_v[row].copy()
            out[f"dJdq_{tag}"] = self.dJdq[row].copy()
        return SupportKinematics(**out)


def _read_only(arr: Vec) -> Vec:
    view = arr.view()
    view.setflags(write=False)
    return view
