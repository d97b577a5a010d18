"""Layer 1 physics check: does a joint follow its position reference on the rigid arm?

The position form of the impedance law (Sec. 4.3, q_r = double integral of ddq_r) assumes
that the joint position loop (c(s) of eq. 18 around the load-torque-compensated drive)
makes q follow q_r.  Here the planner is replaced by a fixed reference plus a small sine
on q2 (5 mrad at 10 rad/s, well inside c(s)'s 130 rad/s crossover), the arm held at the
KUKA trial's start pose with both supports on the still human, 1 ms, no supervision.

Measured with rig.yaml's current-loop design (c(s) for drive + link with its roll-off,
DLTC at 30 rad/s), |q/q_r| and lag at 10 rad/s:

  mode       no gear loss      configured gear (efficiency 0.72-0.75)
  sltc       0.98, -6 deg      0.86,  1 deg
  dob_dltc   1.04,  4 deg      0.43,  5 deg   (strict xfail below: asks > 0.5)
  none       0.98, -5 deg      0.88, -3 deg

The gear's loss (a Coulomb loss proportional to the transmitted torque, exo4_sim.drives)
is ahead of the output-side torque sensor, so no compensator sees it; while q2 carries
the arm's weight (~23 Nm) it brakes the joint, and the DOB (omega_oc = 0.2 omega_n =
0.94 rad/s on q2) is far too slow to act at 10 rad/s.  With c(s) designed for the drive
alone (the paper's g_f, rig.yaml's paper_design) q2 sticks completely (0.03, both compensated
modes); designed for the link it carries,
c(s) is ~30 times stiffer and q2 half follows.  Compensating the gear loss would need a
model of it (not in the paper).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from exo4_sim.experiments import RunSpec
from exo4_sim.experiments.reference import ReferenceOutput
from exo4_sim.experiments.runs import build_loop, fit_fundamental
from testkit.rig import RIG

from exo4_sim import Plant, PlantPerturbation

JOINT = 1                # q2
AMPLITUDE = 0.005        # rad
OMEGA = 10.0             # rad/s
FADE = 0.3               # s, the sine fades in
SETTLE = 0.6             # s, fit from here
PERIODS = 3


class SineOnOneJoint:
    """The planner's slot: the first measured q, plus a faded-in sine on one joint."""

    def __init__(self, t_s: float) -> None:
        self.t_s = t_s
        self.k = 0
        self.q0 = np.zeros(4)

    def reset(self, q: np.ndarray, dq: np.ndarray) -> None:
        self.q0 = np.array(q)
        self.k = 0

    def step(self, q: np.ndarray, dq: np.ndarray, f_e_ua: np.ndarray,
             f_e_la: np.ndarray, *, limited: np.ndarray | None = None) -> ReferenceOutput:
        self.k += 1                       # the reference for the next tick
        t = self.k * self.t_s
        q_r = self.q0.copy()
        q_r[JOINT] += AMPLITUDE * math.sin(OMEGA * t) * min(1.0, t / FADE)
        return ReferenceOutput(q_r=q_r, x_hat_h_la=np.full(3, np.nan))


def tracking(mode: str, gear_efficiency: float | None) -> complex:
    """q/q_r of JOINT at OMEGA (least-squares fundamental with offset and drift)."""
    spec = RunSpec(kind="kuka", mode=mode, m_vd=1.0, k_s_la=620.0, k_s_ua=312.0,
                   duration=SETTLE + PERIODS * 2 * math.pi / OMEGA, t_start=100.0,
                   supervise=False)
    loop, trial, duration = build_loop(spec)
    if gear_efficiency is not None:
        rig = dataclasses.replace(RIG, drives=tuple(
            dataclasses.replace(d, gear_efficiency=gear_efficiency) for d in RIG.drives))
        loop.plant = Plant(rig, trial=trial, k_s_la=spec.k_s_la, k_s_ua=spec.k_s_ua,
                           perturbation=PlantPerturbation.default(), seed=spec.seed,
                           noise=spec.noise)
    loop.planner = SineOnOneJoint(RIG.t_s)
    rec = loop.run(duration, hold=True)
    on = rec.t >= SETTLE
    f = OMEGA / (2 * math.pi)
    y_q, y_r = (complex(fit_fundamental(rec.t[on], x[on, JOINT], f, drift=True))
                for x in (rec.q, rec.q_r))
    assert abs(y_r) == pytest.approx(AMPLITUDE, rel=1e-3)
    return y_q / y_r


@pytest.mark.parametrize("mode", ["sltc", "dob_dltc"])
def test_without_the_gear_loss_the_joint_follows_its_reference(mode: str) -> None:
    g = tracking(mode, gear_efficiency=1.0)
    lag = -math.degrees(math.atan2(g.imag, g.real))
    assert 0.85 < abs(g) < 1.15 and -10 < lag < 20, (abs(g), lag)


@pytest.mark.xfail(strict=True, reason=(
    "physics: the gear's torque-proportional loss (efficiency 0.75 on q2) brakes q2 while "
    "it carries the arm: |q/q_r| = 0.43 at 10 rad/s in DOB-DLTC (measured; SLTC 0.86, "
    "none 0.88); the torque sensor is behind it and the DOB is too slow (module docstring)"))
def test_with_the_configured_gear_the_joint_follows_its_reference() -> None:
    g = tracking("dob_dltc", gear_efficiency=None)
    assert abs(g) > 0.5, abs(g)
