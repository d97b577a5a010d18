"""The coupling trials: how the human (or the KUKA robot) moves the contacts (Sections 5, 7).

A `Trial` is a frozen description: the exoskeleton's start pose, which supports are
attached, and the prescribed motion of the human contact points x_h_ua(t), x_h_la(t)
(base frame, m) with their velocities.  Contacts are registered at the supports at the
start pose, so every trial starts with zero force.

- `step_trial(joint)`: a 20 deg step in one human joint (or all four together,
  joint=None), Section 5.  Band limit: the step follows a `SmoothStep`, whose velocity
  is a Hann window of length T = 0.4 s; the main lobe of its spectrum ends at
  2/T = 5 Hz and less than 0.1 % of the velocity's energy lies above it, so the
  motion's frequency content is limited to 5 Hz as the paper asks.
- `kuka_trial()`: Section 7.  The lower-arm contact, infinitely stiff, moves on a
  10 cm radius circle in the base X-Z plane at 1 rad/s; the upper-arm support is not
  attached.  The circle starts at the lower-arm support's start position (zero force);
  the angular rate rises from 0 to 1 rad/s over `ramp` = 1 s as a raised cosine, so the
  contact starts with no velocity or acceleration jump.  The start pose is the joint
  mid-range and the circle's start point is at the angle `KUKA_START_ANGLE` on it,
  chosen for joint margin (tests check the whole circle by damped least-squares IK).
- `task_circle_trial()`: Fig. 17, nothing attached; `reference` gives x_la(t), dx, ddx
  of a 10 cm circle at 0.32 Hz in the X-Z plane for an open-loop tracking run.
- `idle_trial()`: nothing moves (attached contacts stay at their start positions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from exo4_description.model import ExoModel
from numpy.typing import ArrayLike, NDArray

from exo4_description.config import N_JOINTS

from .errors import TrialError
from .human import HumanArm

__all__ = [
    "ContactMotion", "SmoothStep", "HumanJointMotion", "CircleMotion", "StillContacts",
    "Trial", "step_trial", "step_trials", "kuka_trial", "task_circle_trial", "idle_trial",
    "track_ik", "STEP_AMPLITUDE", "STEP_RISE", "KUKA_START_ANGLE", "START_POSES", "start_pose",
]

Vec = NDArray[np.float64]

STEP_AMPLITUDE = math.radians(20.0)   # rad [paper Sec. 5]
STEP_RISE = 0.4                       # s, Hann-velocity step: main lobe to 2/T = 5 Hz
KUKA_START_ANGLE = 0.75 * math.pi     # rad on the circle, see kuka_trial
_NAN3 = np.full(3, np.nan)
_NAN3.setflags(write=False)


def _frozen(value: ArrayLike, shape: tuple[int, ...], name: str) -> Vec:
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
        object.__setattr__(self, "q_h0", _frozen(self.q_h0, (N_JOINTS,), "q_h0"))
        object.__setattr__(self, "delta", _frozen(self.delta, (N_JOINTS,), "delta"))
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
            object.__setattr__(self, name, _frozen(getattr(self, name), (3,), name))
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
        return _NAN3, self.centre + (r * math.cos(phi)) * self.e1 + (r * math.sin(phi)) * self.e2

    def velocities(self, t: float) -> tuple[Vec, Vec]:
        """(NaN, dx_h_la)."""
        return _NAN3, self.state(t)[1]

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
        start = _frozen(x0, (3,), "x0")
        centre = start - radius * (math.cos(phi0) * e1 + math.sin(phi0) * e2)
        return cls(centre=centre, e1=e1, e2=e2, radius=radius, phi0=phi0, omega=omega,
                   t0=t0, ramp=ramp)


@dataclass(frozen=True)
class StillContacts:
    """Contacts that stay where they are (x_h_ua, x_h_la fixed)."""

    x_ua: Vec
    x_la: Vec

    def __post_init__(self) -> None:
        object.__setattr__(self, "x_ua", _frozen(self.x_ua, (3,), "x_ua"))
        object.__setattr__(self, "x_la", _frozen(self.x_la, (3,), "x_la"))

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


@dataclass(frozen=True)
class Trial:
    """One coupling trial: start pose, attached supports and the contacts' motion.

    q_start: (4,) rad, the exoskeleton's start pose (the contacts are registered
    there).  duration: s, how long the runner should run it.  motion: the prescribed
    contact motion (None when nothing is attached).  reference: a task-space
    reference for the lower-arm support (the open-loop circle of Fig. 17), or None.
    """

    name: str
    q_start: Vec
    duration: float
    attach_ua: bool
    attach_la: bool
    motion: ContactMotion | None = None
    reference: CircleMotion | None = None
    description: str = ""
    parameters: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "q_start", _frozen(self.q_start, (N_JOINTS,), "q_start"))
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise TrialError(f"Trial {self.name}: duration must be > 0 s, got {self.duration}")
        if (self.attach_ua or self.attach_la) and self.motion is None:
            raise TrialError(f"Trial {self.name}: an attached support needs a contact motion")
        object.__setattr__(self, "parameters", dict(self.parameters))

    def human_positions(self, t: float) -> tuple[Vec, Vec]:
        """(x_h_ua, x_h_la) at t, (3,) m in base; NaN for a support that is not attached."""
        if self.motion is None:
            return _NAN3, _NAN3
        ua, la = self.motion.positions(t)
        return (ua if self.attach_ua else _NAN3), (la if self.attach_la else _NAN3)

    def human_positions_many(self, t: Vec) -> Vec:
        """(n, 2, 3) m: `human_positions` at the times t (n,), rows ua, la; vectorised
        where the motion has `positions_many`, else one call per time."""
        times = np.asarray(t, dtype=np.float64)
        out = np.full((len(times), 2, 3), np.nan)
        many = getattr(self.motion, "positions_many", None)
        if self.motion is None:
            return out
        if many is not None:
            ua, la = many(times)
            out[:, 0], out[:, 1] = ua, la
        else:
            for k, tk in enumerate(times.tolist()):
                out[k, 0], out[k, 1] = self.motion.positions(tk)
        if not self.attach_ua:
            out[:, 0] = np.nan
        if not self.attach_la:
            out[:, 1] = np.nan
        return out

    def human_velocities(self, t: float) -> tuple[Vec, Vec]:
        """(dx_h_ua, dx_h_la) at t, (3,) m/s in base; NaN for a detached support."""
        if self.motion is None:
            return _NAN3, _NAN3
        ua, la = self.motion.velocities(t)
        return (ua if self.attach_ua else _NAN3), (la if self.attach_la else _NAN3)


# -- builders ------------------------------------------------------------------------
def _model(model: ExoModel | None) -> ExoModel:
    return model if model is not None else ExoModel()


def _start(model: ExoModel, q_start: ArrayLike | None) -> Vec:
    q = model.mid_range() if q_start is None else _frozen(q_start, (N_JOINTS,), "q_start")
    if not model.within_limits(q):
        raise TrialError(f"q_start {np.degrees(q).round(2).tolist()} deg is outside the "
                         "joint ranges of Table C4")
    return np.array(q)


# Named start poses of the Section 5 step (the paper names none): the joint mid-range, and
# the mid-range with q2 at 245 deg, where q1's inertia M11 is small (docs/section5.md,
# "The assumptions that decide the claims").
START_POSES = ("mid", "q2_245")


def start_pose(model: ExoModel, name: str) -> Vec:
    """(4,) rad, the named start pose (START_POSES)."""
    q = model.mid_range()
    if name == "mid":
        return q
    if name == "q2_245":
        q[1] = math.radians(245.0)
        return q
    raise TrialError(f"start pose: expected one of {START_POSES}, got {name!r}")


def step_trial(joint: int | None, *, model: ExoModel | None = None,
               q_start: ArrayLike | None = None, amplitude: float = STEP_AMPLITUDE,
               t_step: float = 0.5, rise: float = STEP_RISE, duration: float = 3.0,
               arm: HumanArm | None = None) -> Trial:
    """A band-limited step of `amplitude` rad in human joint `joint` (0..3), or all four.

    model: the nominal ExoModel the contacts are registered with (a new one by default);
    q_start: the start pose (default: the joint mid-range); arm: the human arm
    (default: aligned, `HumanArm.registered`).  Both supports are attached.
    """
    m = _model(model)
    q0 = _start(m, q_start)
    delta = np.zeros(N_JOINTS)
    if joint is None:
        delta[:] = amplitude
        name = "step_all"
    else:
        if joint not in range(N_JOINTS):
            raise TrialError(f"step_trial: joint must be 0..3 or None (all), got {joint}")
        delta[joint] = amplitude
        name = f"step_q{joint + 1}"
    q_end = q0 + delta
    if not m.within_limits(q_end):
        raise TrialError(f"{name}: the step ends at {np.degrees(q_end).round(1).tolist()} deg, "
                         "outside the joint ranges")
    if not t_step + rise < duration:
        raise TrialError(f"{name}: the step (until {t_step + rise} s) must end before "
                         f"duration = {duration} s")
    human = arm if arm is not None else HumanArm.registered(m, q0)
    motion = HumanJointMotion(arm=human, q_h0=q0, delta=delta,
                              profile=SmoothStep(t0=t_step, T=rise))
    return Trial(name=name, q_start=q0, duration=duration, attach_ua=True, attach_la=True,
                 motion=motion,
                 description=f"{math.degrees(amplitude):.0f} deg human joint step "
                             f"({'all joints' if joint is None else f'q_h{joint + 1}'}), "
                             f"Hann-velocity rise {rise} s from t = {t_step} s",
                 parameters={"amplitude": amplitude, "t_step": t_step, "rise": rise})


def step_trials(**kwargs: object) -> tuple[Trial, ...]:
    """The five step trials of Section 5: q_h1 .. q_h4 alone, then all four together."""
    return tuple(step_trial(j, **kwargs) for j in (0, 1, 2, 3, None))  # type: ignore[arg-type]


def kuka_trial(*, model: ExoModel | None = None, q_start: ArrayLike | None = None,
               radius: float = 0.1, omega: float = 1.0, ramp: float = 1.0,
               t_start: float = 0.5, turns: float = 2.0,
               start_angle: float = KUKA_START_ANGLE) -> Trial:
    """The KUKA coupling trial of Section 7 (lower-arm support only, infinitely stiff).

    The circle lies in the base X-Z plane; its point at `start_angle` (measured from +X
    towards +Z about the centre) is the lower-arm support's start position.  The
    default 3 pi / 4 puts the centre 7 cm inwards (+X) and 7 cm up (+Z) from the start
    at mid-range; damped least-squares IK then keeps every joint at least 35 deg inside
    its range along the whole circle (start angles 0, pi/4 and 7 pi/4 leave the arm's
    reach; pi/2 .. 3 pi/2 keep 22 to 35 deg).  The contact first moves with dphi > 0,
    from +X towards +Z.  duration = t_start + ramp + turns * 2 pi / omega.
    """
    m = _model(model)
    q0 = _start(m, q_start)
    _, x_la = m.support_positions(q0)
    circle = CircleMotion.through(x_la, radius=radius, omega=omega, phi0=start_angle,
                                  plane="xz", t0=t_start, ramp=ramp)
    duration = t_start + ramp + turns * 2.0 * math.pi / abs(omega)
    return Trial(name="kuka_circle", q_start=q0, duration=duration, attach_ua=False,
                 attach_la=True, motion=circle,
                 description=f"KUKA: lower-arm contact on a {radius * 100:.0f} cm circle in "
                             f"the base X-Z plane at {omega} rad/s (ramp {ramp} s)",
                 parameters={"radius": radius, "omega": omega, "ramp": ramp,
                             "t_start": t_start, "start_angle": start_angle})


def task_circle_trial(*, model: ExoModel | None = None, q_start: ArrayLike | None = None,
                      radius: float = 0.1, frequency: float = 0.32, ramp: float = 1.0,
                      t_start: float = 0.5, turns: float = 2.0,
                      start_angle: float = KUKA_START_ANGLE) -> Trial:
    """Fig. 17: open-loop tracking of a 10 cm circle at 0.32 Hz, no human attached.

    `Trial.reference.state(t)` gives (x_la, dx_la, ddx_la); the circle lies in the base
    X-Z plane through the lower-arm support's start position (ASSUMPTION: the paper's
    3-D plot does not name the plane; X-Z is the KUKA trial's).
    """
    m = _model(model)
    q0 = _start(m, q_start)
    _, x_la = m.support_positions(q0)
    omega = 2.0 * math.pi * frequency
    circle = CircleMotion.through(x_la, radius=radius, omega=omega, phi0=start_angle,
                                  plane="xz", t0=t_start, ramp=ramp)
    return Trial(name="task_circle", q_start=q0,
                 duration=t_start + ramp + turns / frequency, attach_ua=False,
                 attach_la=False, motion=None, reference=circle,
                 description=f"open-loop circle r = {radius} m at {frequency} Hz (Fig. 17)",
                 parameters={"radius": radius, "frequency": frequency, "ramp": ramp,
                             "t_start": t_start, "start_angle": start_angle})


def idle_trial(*, model: ExoModel | None = None, q_start: ArrayLike | None = None,
               attach_ua: bool = False, attach_la: bool = False,
               duration: float = 1.0) -> Trial:
    """Nothing moves; attached contacts stay at the supports' start positions."""
    m = _model(model)
    q0 = _start(m, q_start)
    x_ua, x_la = m.support_positions(q0)
    return Trial(name="idle", q_start=q0, duration=duration, attach_ua=attach_ua,
                 attach_la=attach_la, motion=StillContacts(x_ua=x_ua, x_la=x_la),
                 description="contacts held still")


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
