"""Layer 1 physics check: does a joint follow its position reference on the rigid arm?

The position form of the impedance law (Sec. 4.3, q_r = double integral of ddq_r) assumes
that the joint position loop (c(s) of eq. 18 around the load-torque-compensated drive)
makes q follow q_r.  Here the planner is replaced by a fixed reference plus a small sine
on q2 (5 mrad at 10 rad/s, well inside c(s)'s 62.8 rad/s crossover), the arm held at the
KUKA trial's start pose with both supports on the still human, 1 ms, no supervision.

- With the plant's gear loss removed (gear_efficiency = 1 in the plant only; the
  controller's nominal model is unchanged) q2 follows: measured |q/q_r| 0.98 (SLTC) and
  1.09 (DOB-DLTC), 7 and 3 deg of lag.  The loop design is right for a load the torque
  sensor sees.
- With the configured gear (efficiency 0.72, modelled in exo4_sim.drives as a Coulomb
  loss proportional to the transmitted torque) q2 sticks: |q/q_r| 0.03 (strict xfail).
  The loss while the gear carries the arm's weight (about 0.28 x 23 Nm on q2) is inside
  the drive, ahead of the output-side torque sensor, so neither the DLTC nor the SLTC
  compensates it; c(s)'s low-frequency stiffness k_d eta^2 is about 38 Nm/rad at the
  output (its zero cancels the slow mechanical pole tau_A = 0.21 s), so breaking that
  friction away takes ~0.17 rad of error; the DOB, at omega_oc = 0.2 omega_n = 0.94 rad/s
  for q2, is far too slow to act at 10 rad/s.

Not a cure: with the gear loss removed the whole KUKA loop is worse (measured, m_vd
0.5-5 kg, k_s_la 620-1245 N/m: i_r saturated 85-92 % of the time in every mode), so the
friction is not what destabilises it; it is what keeps the joints from following the
planner's reference at small amplitudes.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from exo4_sim.experiments import RunSpec
from exo4_sim.experiments.reference import ReferenceOutput
from exo4_sim.experiments.runs import build_loop, fit_fundamental

from exo4_description.config import load_rig
from exo4_sim import Plant, PlantPerturbation

RIG = load_rig()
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
             f_e_la: np.ndarray) -> ReferenceOutput:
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
    assert 0.85 < abs(g) < 1.15 and 0 <= lag < 20, (abs(g), lag)


@pytest.mark.xfail(strict=True, reason=(
    "physics: the gear's torque-proportional loss (efficiency 0.72) holds q2 while it "
    "carries the arm: |q/q_r| = 0.03 at 10 rad/s (measured, SLTC and DOB-DLTC alike); "
    "the torque sensor is behind it, c(s)'s DC stiffness is ~38 Nm/rad, the DOB too "
    "slow (module docstring)"))
def test_with_the_configured_gear_the_joint_follows_its_reference() -> None:
    g = tracking("dob_dltc", gear_efficiency=None)
    assert abs(g) > 0.5, abs(g)
