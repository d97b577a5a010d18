"""Prescribed motions of the human contacts x_h_ua(t), x_h_la(t) (base frame, m).

A band-limited step (`SmoothStep`) moved through a human arm, a circle of the lower-arm
contact, and still contacts; each gives positions and velocities, (3,) each.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from exo4_description.config import N_JOINTS

from ..errors import TrialError
from ..human import HumanArm

__all__ = ["ContactMotion", "SmoothStep", "HumanJointMotion", "CircleMotion",
           "StillContacts", "NAN3", "frozen_array"]

Vec = NDArray[np.float64]

NAN3 = np.full(3, np.nan)     # (3,) the position of a contact that is not attached
NAN3.setflags(write=False)


def frozen_array(value: ArrayLike, shape: tuple[int, ...], name: str) -> Vec:
    arr = np.array(value, dtype=np.float64)
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        raise TrialError(f"{name}: expected finite values of shape {shape}, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


class ContactMotion(Protocol):
    """Prescribed contact motion: (x_h_ua, x_h_la) and their rates, (3,) each in base."""

    def positions(self, t: float) -> tuple[Vec, Vec]: ...

    def velocities(self, t: float) -> tuple[Vec, Vec]: ...


@dataclass(frozen=True)
class SmoothStep:
    """0 -> 1 over [t0, t0 + T]: s = u - sin(2 pi u) / (2 pi), u = (t - t0) / T.

    Its velocity (1 - cos(2 pi u)) / T is a Hann window (C2 position, no jerk jump
    in the acceleration's continuity), whose spectrum's main lobe ends at 2/T.
    """

    t0: float
    T: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.t0) and self.t0 >= 0 and math.isfinite(self.T) and self.T > 0):
            raise TrialError(f"SmoothStep: need t0 >= 0 and T > 0 s, got {self.t0}, {self.T}")

    def __call__(self, t: float) -> tuple[float, float, float]:
        """(s, ds/dt, d2s/dt2) at t."""
        u = (t - self.t0) / self.T
        if u <= 0.0:
            return 0.0, 0.0, 0.0
        if u >= 1.0:
            return 1.0, 0.0, 0.0
        w = 2.0 * math.pi * u
        return (u - math.sin(w) / (2.0 * math.pi), (1.0 - math.cos(w)) / self.T,
                2.0 * math.pi * math.sin(w) / self.T**2)


@dataclass(frozen=True)
class HumanJointMotion:
    """Human joint angles q_h(t) = q_h0 + delta s(t) moved through a `HumanArm`."""

    arm: HumanArm
    q_h0: Vec       # (4,) rad, D-H convention (= the exoskeleton's start pose)
    delta: Vec      # (4,) rad
    profile: SmoothStep

    def __post_init__(self) -> None:
        object.__setattr__(self, "q_h0", frozen_array(self.q_h0, (N_JOINTS,), "q_h0"))
        object.__setattr__(self, "delta", frozen_array(self.delta, (N_JOINTS,), "delta"))
        # The contacts are still before and after the step: compute those once.
        for name, q_h in (("_before", self.q_h0), ("_after", self.q_h0 + self.delta)):
            ends = self.arm.contact_positions(q_h)
            for arr in ends:
                arr.setflags(write=False)
            object.__setattr__(self, name, ends)

    def joints(self, t: float) -> tuple[Vec, Vec, Vec]:
        """(q_h, dq_h, ddq_h) at t, (4,) each."""
        s, ds, dds = self.profile(t)
        return self.q_h0 + self.delta * s, self.delta * ds, self.delta * dds

    def positions(self, t: float) -> tuple[Vec, Vec]:
        """(x_h_ua, x_h_la), (3,) m each in base."""
        p = self.profile
        if t <= p.t0:
            return self._before                      # type: ignore[attr-defined,no-any-return]
        if t >= p.t0 + p.T:
            return self._after                       # type: ignore[attr-defined,no-any-return]
        return self.arm.contact_positions(self.joints(t)[0])

    def velocities(self, t: float) -> tuple[Vec, Vec]:
        """(dx_h_ua, dx_h_la), (3,) m/s each in base."""
        q_h, dq_h, _ = self.joints(t)
        return self.arm.contact_velocities(q_h, dq_h)


@dataclass(frozen=True)
class CircleMotion:
    """The lower-arm contact on a circle x = c + r (cos phi e1 + sin phi e2).

    phi(t) = phi0 + psi(t): psi is 0 until t0, then its rate rises from 0 to omega over
    `ramp` s as a raised cosine (1 - cos(pi tau / ramp)) / 2 and stays at omega.
    e1, e2: orthonormal (3,) in-plane axes in base (the X-Z plane: e1 = X, e2 = Z).
    The upper-arm contact is not moved (NaN: not attached).
    """

    centre: Vec
    e1: Vec
    e2: Vec
    radius: float
    phi0: float
    omega: float
    t0: float = 0.5
    ramp: float = 1.0

    def __post_init__(self) -> None:
        for name in ("centre", "e1", "e2"):
            object.__setattr__(self, name, frozen_array(getattr(self, name), (3,), name))
        if abs(float(self.e1 @ self.e2)) > 1e-9 or abs(np.linalg.norm(self.e1) - 1) > 1e-9 \
                or abs(np.linalg.norm(self.e2) - 1) > 1e-9:
            raise TrialError("CircleMotion: e1 and e2 must be orthonormal")
        if not (self.radius > 0 and math.isfinite(self.omega) and self.t0 >= 0
                and self.ramp >= 0):
            raise TrialError(f"CircleMotion: need radius > 0, t0 >= 0, ramp >= 0, got "
                             f"{self.radius}, {self.t0}, {self.ramp}")

    def phase(self, t: float) -> tuple[float, float, float]:
        """(phi, dphi/dt, d2phi/dt2) at t."""
        tau = t - self.t0
        w, T = self.omega, self.ramp
        if tau <= 0.0:
            return self.phi0, 0.0, 0.0
        if tau < T:
            a = math.pi * tau / T
            return (self.phi0 + w * (0.5 * tau - T / (2.0 * math.pi) * math.sin(a)),
                    w * 0.5 * (1.0 - math.cos(a)), w * math.pi / (2.0 * T) * math.sin(a))
        return self.phi0 + w * (tau - 0.5 * T), w, 0.0

    def state(self, t: float) -> tuple[Vec, Vec, Vec]:
        """(x, dx, ddx) of the point at t, (3,) each in base (m, m/s, m/s^2)."""
        phi, dphi, ddphi = self.phase(t)
        c, s = math.cos(phi), math.sin(phi)
        radial = c * self.e1 + s * self.e2
        tangent = -s * self.e1 + c * self.e2
        r = self.radius
        return (self.centre + r * radial, r * dphi * tangent,
                r * ddphi * tangent - r * dphi * dphi * radial)

    def positions(self, t: float) -> tuple[Vec, Vec]:
        """(NaN, x_h_la): only the lower-arm contact moves."""
        phi = self.phase(t)[0]
        r = self.radius
        return NAN3, self.centre + (r * math.cos(phi)) * self.e1 + (r * math.sin(phi)) * self.e2

    def velocities(self, t: float) -> tuple[Vec, Vec]:
        """(NaN, dx_h_la)."""
        return NAN3, self.state(t)[1]

    def positions_many(self, t: Vec) -> tuple[Vec, Vec]:
        """`positions` at the times t (n,): (NaN (n, 3), x_h_la (n, 3)), numpy-vectorised
        (equal to the scalar form up to the last bit of cos and sin)."""
        tau = np.asarray(t, dtype=np.float64) - self.t0
        w, T = self.omega, self.ramp
        ramp = self.phi0 + w * (0.5 * tau - T / (2.0 * math.pi)
                                * np.sin(math.pi * tau / T)) if T > 0 else tau
        phi = np.where(tau <= 0.0, self.phi0,
                       np.where(tau < T, ramp, self.phi0 + w * (tau - 0.5 * T)))
        r = self.radius
        la = (self.centre + (r * np.cos(phi))[:, None] * self.e1
              + (r * np.sin(phi))[:, None] * self.e2)
        return np.full_like(la, np.nan), la

    @classmethod
    def through(cls, x0: ArrayLike, *, radius: float, omega: float, phi0: float,
                plane: str = "xz", t0: float = 0.5, ramp: float = 1.0) -> CircleMotion:
        """The circle in a base plane ("xz", "xy", "yz") whose point at phi0 is x0."""
        axes = {"xz": (0, 2), "xy": (0, 1), "yz": (1, 2)}
        if plane not in axes:
            raise TrialError(f"CircleMotion: plane must be one of {sorted(axes)}, got {plane!r}")
        e1, e2 = np.zeros(3), np.zeros(3)
        e1[axes[plane][0]] = 1.0
        e2[axes[plane][1]] = 1.0
        start = frozen_array(x0, (3,), "x0")
        centre = start - radius * (math.cos(phi0) * e1 + math.sin(phi0) * e2)
        return cls(centre=centre, e1=e1, e2=e2, radius=radius, phi0=phi0, omega=omega,
                   t0=t0, ramp=ramp)


@dataclass(frozen=True)
class StillContacts:
    """Contacts that stay where they are (x_h_ua, x_h_la fixed)."""

    x_ua: Vec
    x_la: Vec

    def __post_init__(self) -> None:
        object.__setattr__(self, "x_ua", frozen_array(self.x_ua, (3,), "x_ua"))
        object.__setattr__(self, "x_la", frozen_array(self.x_la, (3,), "x_la"))

    def positions(self, t: float) -> tuple[Vec, Vec]:
        """(x_h_ua, x_h_la), constant."""
        return self.x_ua, self.x_la

    def velocities(self, t: float) -> tuple[Vec, Vec]:
        """Zero."""
        return np.zeros(3), np.zeros(3)

    def positions_many(self, t: Vec) -> tuple[Vec, Vec]:
        """`positions` at the times t (n,): (n, 3) each."""
        n = len(t)
        return np.tile(self.x_ua, (n, 1)), np.tile(self.x_la, (n, 1))

