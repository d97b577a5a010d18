"""Test 5: load-torque rejection of DOB-DLTC vs SLTC vs none on an independent drive model.

Plant: control_testplant.TruePlant, the Fig. 6 block diagram (integral current
controller, PWM lag, armature, back EMF, mechanics) integrated exactly at 1e-5 s with
the 1 kHz i_r sampled and held, closed with the real discrete CurrentLoop at t_s.

Mismatch: the nominal model alone makes SLTC almost exact (the current loop, about
1 ms, is much faster than anything in 0.1-1.6 Hz), so the plant has the rig's gear
efficiency on the transmitted torque (0.72 / 0.75: the motor must supply
tau_L/(eta * efficiency)) and 20 % more inertia than the nominal model.

Disturbance: a load torque on the output shaft, measured exactly by the torque sensor:
a 2 Nm step, and 2 Nm sines at 0.1, 0.2, 0.4, 0.8 and 1.6 Hz; the reference q_r is
held at 0.  Response: the output-angle deviation q (rad), as the RMS over 10 s after the
step, and as the amplitude of the fundamental (lock-in over whole periods) for the
sines.  Attenuations are in dB relative to no compensation.

What the numbers say (see the report table, `python control_rejection_table.py`):
SLTC beats none everywhere; DOB-DLTC beats SLTC for the step and at 0.1 Hz, but with
the paper's omega_oc = 0.2 omega_n (3.1 rad/s on q1/q4, 0.94 rad/s on q2/q3) the DOB's
|1 - Q_o| exceeds 1 above about 0.7 omega_oc (q_Dc's ~9 deg lag at 1.6 Hz is now on
the SLTC's input too, docs/design/section5.md), so above ~0.2-0.4 Hz DOB-DLTC is worse than
SLTC.  That part of the issue's requirement is recorded as a strict xfail; with
omega_oc = 5 omega_n (inside the range verified stable) the full requirement holds, which
is tested too.
"""

from __future__ import annotations

import pytest
from control_rejection import FREQS, JOINTS, channels, db, simulate


@pytest.mark.slow
@pytest.mark.parametrize("channel", channels())
def test_sltc_beats_no_compensation(channel: tuple[int, float]) -> None:
    """SLTC attenuates the load-torque response by more than 6 dB against none."""
    assert db(simulate("sltc")[channel], simulate("none")[channel]) < -6.0


@pytest.mark.slow
@pytest.mark.parametrize("joint", JOINTS)
def test_dob_dltc_beats_sltc_for_a_step(joint: int) -> None:
    """DOB-DLTC beats SLTC on a load-torque step: lower RMS, and the DOB removes the
    steady-state error that SLTC leaves (efficiency mismatch) to below 10 %."""
    dob, sltc = simulate("dob_dltc"), simulate("sltc")
    assert dob[(joint, 0.0)] < sltc[(joint, 0.0)]
    assert dob[(joint, -1.0)] < 0.1 * sltc[(joint, -1.0)]


@pytest.mark.slow
@pytest.mark.parametrize("joint", JOINTS)
def test_dob_dltc_beats_sltc_at_the_lowest_frequency(joint: int) -> None:
    """At 0.1 Hz (below the 48 V drive's omega_oc, 0.15 Hz) DOB-DLTC is better."""
    assert simulate("dob_dltc")[(joint, 0.1)] < simulate("sltc")[(joint, 0.1)]


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "With omega_oc = 0.2 omega_n (paper) the DOB amplifies above ~0.7 omega_oc "
    "(|1 - Q_o| up to 1.14), so DOB-DLTC is worse than SLTC from "
    "~0.2-0.4 Hz up; see the module docstring"))
def test_dob_dltc_beats_sltc_at_every_frequency() -> None:
    """The issue's full requirement: DOB-DLTC better than SLTC at every sine frequency."""
    dob, sltc = simulate("dob_dltc"), simulate("sltc")
    assert all(dob[(j, f)] < sltc[(j, f)] for j in JOINTS for f in FREQS)


@pytest.mark.slow
def test_dob_bandwidth_is_what_limits_the_rejection() -> None:
    """With omega_oc = omega_n (inside the verified-stable range) DOB-DLTC beats SLTC by
    more than 6 dB on q1/q4 up to 0.4 Hz: the shortfall above is the 0.2 ratio's."""
    dob, sltc = simulate("dob_dltc", 1.0), simulate("sltc")
    for f in (0.1, 0.2, 0.4):
        assert db(dob[(0, f)], sltc[(0, f)]) < -6.0


@pytest.mark.slow
def test_a_faster_dob_meets_the_full_requirement() -> None:
    """With omega_oc = 5 omega_n (verified stable, test_ctl_stability) DOB-DLTC beats SLTC
    at every frequency and for the step, on both drives."""
    dob, sltc = simulate("dob_dltc", 5.0), simulate("sltc")
    for j in JOINTS:
        for f in (0.0, *FREQS):
            assert dob[(j, f)] < sltc[(j, f)], (j, f)


@pytest.mark.slow
@pytest.mark.parametrize("joint", JOINTS)
def test_on_the_nominal_plant_sltc_is_already_nearly_exact(joint: int) -> None:
    """Why the test plant has a mismatch: on the nominal model SLTC removes the load
    torque's effect by more than 35 dB for the step and at 0.1 Hz, so the nominal model
    cannot show what the observer is for.  Above that the SLTC's input filter q_Dc (the
    DLTC's, docs/design/section5.md) costs it 6 dB per octave: measured -37/-42 dB (step),
    -39.5, -33.5, -27.4, -21.4, -15.4 dB at 0.1-1.6 Hz on both drives."""
    sltc, none = simulate("sltc", nominal=True), simulate("none", nominal=True)
    for f in (0.0, 0.1):
        assert db(sltc[(joint, f)], none[(joint, f)]) < -35.0
    for f in FREQS:
        assert db(sltc[(joint, f)], none[(joint, f)]) < -15.0
