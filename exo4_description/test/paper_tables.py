"""The paper's Tables A1, A2 and C4 typed in by hand, and a plain numpy D-H chain.

This module deliberately does NOT read config/rig.yaml: the tests compare the
pinocchio model (built from rig.yaml through the URDF) with these numbers, so a
typo in either place shows up as a disagreement.  The interpretation of Table A1
is the one written down in exo4_description/README.md:

  rows 1, 2, 4, 5 chain Sigma_0 -> Sigma_1 -> Sigma_2 -> Sigma_3 -> Sigma_la,
  row 3 (primed) hangs Sigma'_2 off Sigma_2 and turns with q3 (like row 4),
  Sigma_ua = Sigma'_2 Rot_y(beta),
  and each row's D-H angle theta is the D-H joint angle q_i of eq. (1).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "TABLE_A1", "BETA", "Q_0", "TABLE_A2", "TABLE_C4_DEG", "dh_transform", "rot_y",
    "chain", "com_positions_and_rotations", "inertia_tensor",
]

# Table A1: (parent, frame, joint index, a [m], d [m], alpha [rad]), in the order printed.
TABLE_A1 = (
    ("sigma_0", "sigma_1", 0, 0.0, -0.414, math.pi / 2),      # a1, d1, alpha1
    ("sigma_1", "sigma_2", 1, 0.0, 0.0, 3 * math.pi / 2),     # a2, d2, alpha2
    ("sigma_2", "sigma_2p", 2, 0.192, 0.049, 0.0),           # a'2, d'2, alpha'2
    ("sigma_2", "sigma_3", 2, 0.277, 0.359, 0.0),            # a3, d3, alpha3
    ("sigma_3", "sigma_la", 3, 0.245, -0.296, 0.0),          # a'3, d'3, alpha'3
)
BETA = 0.174  # rad, Sigma_ua = Sigma'_2 rotated about Y'_2
# The q_0 column of Table A1 = the offsets of eq. (1): q01, q02, q03 (= q'02), q'03.
Q_0 = np.array([math.pi / 2, 3 * math.pi / 2, 0.16, 1.743])

# Table A2: frame -> (mass [kg], CoG [m], (Ixx, Ixy, Ixz, Iyy, Iyz, Izz) [kg m^2]).
TABLE_A2 = {
    "sigma_1": (4.161, (0.0004, 0.1241, 0.2031),
                (0.1470, 0.00083, -0.0007, 0.06973, 0.05939, 0.08204)),
    "sigma_2": (3.983, (-0.0013, -0.0793, 0.2299),
                (0.11879, 0.00053, 0.00082, 0.09319, -0.0426, 0.02987)),
    "sigma_3": (4.571, (-0.096, -0.0149, -0.1435),
                (0.04058, -0.00137, -0.00913, 0.08417, -0.01107, 0.06167)),
    "sigma_la": (1.715, (-0.1249, -0.0346, 0.0630),
                 (0.01055, 0.00683, 0.00793, 0.02937, -0.00343, 0.02901)),
}

# Table C4: range of q_i (D-H convention), degrees.
TABLE_C4_DEG = ((10.0, 120.0), (240.0, 350.0), (-45.0, 140.0), (10.0, 150.0))


def dh_transform(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """(4, 4) A = Rot_z(theta) Trans_z(d) Trans_x(a) Rot_x(alpha), written out."""
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array([
        [ct, -st * ca, st * sa, a * ct],
        [st, ct * ca, -ct * sa, a * st],
        [0.0, sa, ca, d],
        [0.0, 0.0, 0.0, 1.0],
    ])


def rot_y(angle: float) -> np.ndarray:
    """(4, 4) homogeneous rotation about y."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s, 0.0], [0.0, 1.0, 0.0, 0.0], [-s, 0.0, c, 0.0],
                     [0.0, 0.0, 0.0, 1.0]])


def chain(q: np.ndarray) -> dict[str, np.ndarray]:
    """Every frame's (4, 4) pose in Sigma_0 at D-H angles q, from Table A1 only."""
    poses = {"sigma_0": np.eye(4)}
    for parent, frame, joint, a, d, alpha in TABLE_A1:
        poses[frame] = poses[parent] @ dh_transform(float(q[joint]), d, a, alpha)
    poses["sigma_ua"] = poses["sigma_2p"] @ rot_y(BETA)
    return poses


def com_positions_and_rotations(q: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each Table A2 link's CoG position in Sigma_0 and its frame's rotation, at q."""
    poses = chain(q)
    out = {}
    for frame, (_, com, _) in TABLE_A2.items():
        T = poses[frame]
        out[frame] = (T[:3, :3] @ np.array(com) + T[:3, 3], T[:3, :3])
    return out


def inertia_tensor(frame: str) -> np.ndarray:
    """(3, 3) Table A2 tensor about the CoG, the printed entries taken as tensor entries."""
    xx, xy, xz, yy, yz, zz = TABLE_A2[frame][2]
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])

