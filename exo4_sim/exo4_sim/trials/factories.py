"""The coupling trials of Sections 5 and 7 and Fig. 17, built on the nominal model.

`step_trial` (Section 5: a band-limited 20 deg human joint step), `kuka_trial` (Section 7:
the lower-arm contact on a 10 cm circle in the base X-Z plane at 1 rad/s),
`task_circle_trial` (Fig. 17: an open-loop reference, nothing attached), `idle_trial`.
The choices behind them: docs/design/trials.md.
"""

from __future__ import annotations

import math

import numpy as np
from exo4_description.model import ExoModel
from numpy.typing import ArrayLike, NDArray

from exo4_description.config import N_JOINTS

from ..errors import TrialError
from ..human import HumanArm
from .motions import CircleMotion, HumanJointMotion, SmoothStep, StillContacts, frozen_array
from .trial import Trial

__all__ = ["step_trial", "step_trials", "kuka_trial", "task_circle_trial", "idle_trial",
           "STEP_AMPLITUDE", "STEP_RISE", "KUKA_START_ANGLE", "START_POSES", "start_pose"]

Vec = NDArray[np.float64]

STEP_AMPLITUDE = math.radians(20.0)   # rad [paper Sec. 5]
STEP_RISE = 0.4                       # s, Hann-velocity step: main lobe to 2/T = 5 Hz
KUKA_START_ANGLE = 0.75 * math.pi     # rad on the circle, see kuka_trial


def _model(model: ExoModel | None) -> ExoModel:
    return model if model is not None else ExoModel()


def _start(model: ExoModel, q_start: ArrayLike | None) -> Vec:
    q = model.mid_range() if q_start is None else frozen_array(q_start, (N_JOINTS,), "q_start")
    if not model.within_limits(q):
        raise TrialError(f"q_start {np.degrees(q).round(2).tolist()} deg is outside the "
                         "joint ranges of Table C4")
    return np.array(q)


# Named start poses of the Section 5 step (the paper names none): the joint mid-range, and
# the mid-range with q2 at 245 deg, where q1's inertia M11 is small (docs/design/section5.md,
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

