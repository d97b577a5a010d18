"""Layer 3: re-enable after stops of any length, in the lockstep graph (issue 16).

One lockstep graph of real node processes (test/fault_harness, the injector between the
plant and the drivers) plays the KUKA trial (the lower-arm contact, infinitely stiff,
moves on its circle and drags the arm; the upper-arm support is not attached) with
rig.yaml's controllers.  Each case stops the drives with the emergency_stop topic at
a known sample (sent by the injector, True before it and False after it) and lets the
plant run on, drives off, for exactly N plant periods (the injector
holds the samples from the N-th after the stop on, and the plant waits), then calls
drive_io/enable; while it is refused (support_sensing's enable interlock holds it back
until the unpowered arm stops bouncing in the support) the plant runs on, drives off,
and the enable is retried once per new sample, as an operator would; then the loop
runs WINDOW periods:

- `range`: stopped at sample 128 for 2 s; the arm comes to rest past q2's range end
  (issue 16), so only a recovery enable can bring it back;
- `0.2 s`, `2 s`, `10 s`: stops of 200, 2000 and 10000 periods during the trial.

The plant waits for the whole loop on every sample, drives off or on, so the controllers
are never behind the plant.  Everything counts in plant samples; the timeouts only end
a hung run.

What each case shows, from the recorded bag: the enable is taken, every refusal before
it says what the operator must do, the drives run again, and the first command is within
DI_R_MAX of the last one before the stop; the range case is a recovery enable.  After
the 0.2 s, 2 s and 10 s stops, for the WINDOW periods after the drives run again: no
stop, no step above DI_R_MAX per period (test_faults_graph's bound), and |f| on either
support never above its value at the re-enable + F_RISE_MAX (test_faults_graph's bound)
nor above its limit.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
from exo4_description.ros.testing import WaitTimeoutError
from fault_harness.graph import (
    LEAD,
    RIG,
    T_S_NS,
    WAIT,
    FaultRig,
    GraphRun,
    Phase,
    Series,
    fault_graph,
    run_graph,
    trial_options,
)

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.timeout(3600)]

WINDOW = 2000             # periods (2 s) the loop must run after each re-enable
DI_R_MAX = 1.0            # V per period, test_faults_graph's bound
F_RISE_MAX = 20.0         # N, test_faults_graph's bound
# (name, the sample the stop latches at, its length in periods): fixed samples, so every
# run is the same trial (the contact at the same point of its circle at each stop).  Each
# fits after the previous case's stop, refusals and WINDOW with GAP to spare (support_sensing's
# enable interlock refuses while the arm still bounces: 1800-4600 periods after the stop in
# bench/reenable_sweep.py, 5500 allowed), and the last window ends before the trial's end.
CASES = (("range", 128, 2000), ("0.2 s", 8000, 200), ("2 s", 16500, 2000),
         ("10 s", 27000, 10000))
DURATION = 48.0           # s of the KUKA trial
GAP = 500                 # periods at least between a case's window and the next stop
# Words of an operator action in every refusal (exo4_drivers.supervisor.OPERATOR_ACTION).
ACTION_WORDS = ("then call ~/enable", "~/enable once")


@dataclass
class Case:
    """One stop and its re-enable."""

    name: str
    k_at: int                    # the sample the stop is to latch at
    periods: int
    k_stop: int = -1             # the sample the stop latched at
    k_enable: int = -1           # newest answered sample when the enable was accepted
    enable_reason: str = ""
    refusals: list[str] = field(default_factory=list)
    trip_after: str = ""         # a stop within WINDOW after the enable ("" = none)
    error: str = ""


def _stop_and_re_enable(rig: FaultRig, case: Case) -> None:
    k_at = case.k_at
    probe = rig.probe
    rig.frozen_plant = False
    rig._command({"kind": "hold", "on": True, "after_stop": case.periods},
                 "the injector to hold after the stop")
    # The e-stop topic, True right before sample k_at + 1 and False right after it: the
    # stop latches at sample k_at, the newest drive_io has then (the injector has drive_io
    # acknowledge it before it forwards k_at + 1).
    rig.inject("estop_on", start=k_at + 1)
    rig.inject("estop_off", start=k_at + 2)
    # This case's stop, not an older trip that /diagnostics (0.1 s) still reports: the
    # first trip stamped at or after k_at (the drives ran until then: _phases).
    rig.wait(lambda: rig.stopped() and rig.trip()[1] >= k_at * T_S_NS, WAIT * 5,
             f"the stop at sample {k_at} on /diagnostics")
    case.k_stop = rig.trip()[1] // T_S_NS
    # The plant runs on, drives off, until the injector holds the sample after k + N.
    rig.wait(lambda: rig.held_after(case.k_stop + case.periods), WAIT * 20,
             f"the plant to run {case.periods} periods with the drives off")
    rig.frozen_plant = True
    rig.freeze(True)
    phase = Phase(case.name, ())
    k_on = rig.ensure_running(phase, timeout=WAIT * 5, step=False)
    case.refusals = list(phase.refusals)
    case.k_enable = k_on
    case.enable_reason = rig.enable_reason
    rig.wait(lambda: probe.k_now() >= k_on + WINDOW or rig.stopped(), WAIT * 5,
             f"{WINDOW} periods after the enable at {k_on}")
    if rig.stopped():
        rig.wait(lambda: rig.trip()[1] > k_on * T_S_NS, WAIT, "the new stop on /diagnostics")
        case.trip_after = rig.trip()[0]


def _run_again(rig: FaultRig) -> None:
    """The drives running before the next case's stop.  A re-enable after a stop in the
    bouncing arm may stop again within periods (the strict xfail below), so retry."""
    for _ in range(10):
        if rig.enabled() and rig.probe.running():
            return
        k_end = rig.ensure_running(timeout=WAIT * 5) + 20
        rig.wait(lambda: rig.probe.k_now() >= k_end or rig.stopped(), WAIT,  # noqa: B023
                 "20 periods after the enable")
    raise AssertionError("the drives stopped again after each of 10 enables")


def _phases(rig: FaultRig, phases: dict[str, Phase], extra: dict[str, Any]) -> None:
    cases: list[Case] = []
    extra["cases"] = cases
    rig._command({"kind": "hold", "on": False}, "the injector not to hold")
    for name, k_at, periods in CASES:
        case = Case(name, k_at, periods)
        cases.append(case)
        try:
            if len(cases) > 1:
                _run_again(rig)
            k_now = rig.probe.k_now()
            if k_at < k_now + (GAP if len(cases) > 1 else LEAD):
                case.error = (f"the stop at sample {k_at} is less than {GAP} periods after "
                              f"the previous case's end at {k_now}: move CASES' stops")
                return
            _stop_and_re_enable(rig, case)
        except (WaitTimeoutError, AssertionError) as exc:
            case.error = str(exc)
            return


@pytest.fixture(scope="module")
def reenable_run(tmp_path_factory: pytest.TempPathFactory) -> GraphRun:
    base = tmp_path_factory.mktemp("reenable")
    opts = trial_options(base, trial="kuka", duration=DURATION,
                         drive_io={"command_timeout": 10.0, "diagnostics_period": 0.1})
    specs = fault_graph(opts, injector=True)
    return run_graph(base, specs, _phases)


def _window(s: Series, case: Case) -> dict[str, Any]:
    """The figures of a case's WINDOW periods after the drives ran again."""
    k_on = s.running_from(case.k_enable)
    assert k_on is not None, f"{case.name}: the drives never ran again"
    end = min(s.n, k_on + WINDOW)
    stops = [j for j in range(k_on, end) if s.zero(j)]
    rows = [j for j in range(k_on, stops[0] if stops else end) if np.all(np.isfinite(s.i_r[j]))]
    pre = max(j for j in range(case.k_stop + 1) if np.all(np.isfinite(s.i_r[j]))
              and not s.zero(j))
    f = np.fmax(s.f_ua, s.f_la)
    f_on = float(np.nanmax(f[k_on:k_on + 3]))
    return {
        "k_stop": case.k_stop, "k_on": k_on, "stopped_periods": k_on - case.k_stop,
        "first_stop_after": stops[0] - k_on if stops else None,
        "first": float(np.max(np.abs(s.i_r[rows[0]]))),
        "i_pre": float(np.max(np.abs(s.i_r[pre]))),
        # 0 when the drives stopped again within a period of the enable (one row only).
        "max_step": float(np.max(np.abs(np.diff(s.i_r[rows], axis=0)), initial=0.0)),
        "f_on": f_on, "f_max": float(np.nanmax(f[k_on:end])),
        "q_at_enable_deg": np.degrees(s.q[k_on]).round(2).tolist(),
        "refusals": len(case.refusals), "trip_after": case.trip_after,
    }


def _case(run: GraphRun, name: str) -> Case:
    assert run.series is not None, f"no bag: {run.error}"
    cases = {c.name: c for c in run.extra.get("cases", [])}
    assert name in cases, f"case {name} did not run: {run.error}"
    case = cases[name]
    assert not case.error, f"{name}: {case.error}"
    return case


@pytest.mark.parametrize("name", [c[0] for c in CASES])
def test_re_enable_after_a_stop_is_taken_and_the_drives_run(reenable_run: GraphRun,
                                                            name: str) -> None:
    """After each stop the enable is taken (a refusal before it says what the operator
    must do), the drives pass commands again, and the first command is no larger than
    the last one before the stop + DI_R_MAX (module docstring)."""
    case = _case(reenable_run, name)
    for reason in case.refusals:
        assert any(w in reason for w in ACTION_WORDS), f"{name}: refusal without an " \
            f"operator action: {reason}"
    assert case.enable_reason, f"{name}: no accepted enable"
    assert case.k_stop == case.k_at, f"{name}: the stop latched at {case.k_stop}, not at " \
        f"its sample {case.k_at}"
    assert reenable_run.series is not None
    fig = _window(reenable_run.series, case)
    print(f"\nre-enable {name}: {json.dumps(fig)}")
    assert fig["first"] <= fig["i_pre"] + DI_R_MAX, (name, fig)


# Met since support_sensing's enable interlock (docs/design/safety.md "Soft start"): before it,
# the enable after the 0.2 s and 2 s stops often came while the unpowered arm still
# bounced in the lower-arm support's undamped hard stop, and the force rose far more than
# F_RISE_MAX (e.g. 8.1 -> 71.9 N), or the drives stopped again.  Now the enable waits
# until the support is at rest.  Measured (2026-12-22, one graph run): enables 2759, 3192
# and 10004 periods after the stops, the force rose at most 0.12 N, largest step 0.49 V.
def test_re_enable_after_stops_of_any_length_brings_the_arm_back(reenable_run: GraphRun
                                                                 ) -> None:
    """For every stop length (0.2 s, 2 s, 10 s), for WINDOW periods after the enable: no
    stop, no step above DI_R_MAX, the force within F_RISE_MAX of its value at the
    re-enable and below the support's limit (module docstring)."""
    s = reenable_run.series
    failed = {}
    for name in ("0.2 s", "2 s", "10 s"):
        case = _case(reenable_run, name)
        assert s is not None
        fig = _window(s, case)
        bad = [what for what, ok in (
            ("stopped again", fig["first_stop_after"] is None and not case.trip_after),
            ("i_r step", fig["max_step"] <= DI_R_MAX),
            ("force rise", fig["f_max"] <= fig["f_on"] + F_RISE_MAX),
            ("force limit", fig["f_max"] < min(RIG.upper_arm.force_limit,
                                               RIG.lower_arm.force_limit))) if not ok]
        if bad:
            failed[name] = {"failed": bad, **fig}
    print(f"\nnot brought back: {json.dumps(failed)}")
    assert not failed, failed


def test_a_joint_outside_its_range_gets_a_recovery_enable(reenable_run: GraphRun) -> None:
    """The early stop leaves q2 past its range end: the enable that brings it back is a
    recovery enable (drive_io's answer says so), not a refusal."""
    cases = {c.name: c for c in reenable_run.extra.get("cases", [])}
    assert "range" in cases, reenable_run.error
    case = cases["range"]
    assert not case.error, case.error
    s = reenable_run.series
    assert s is not None
    k_on = s.running_from(case.k_enable)
    assert k_on is not None
    q = s.q[k_on - 1] if np.all(np.isfinite(s.q[k_on - 1])) else s.q[k_on]
    out = (q < RIG.joints.q_min) | (q > RIG.joints.q_max)
    print(f"\nrange case: q at the enable {np.degrees(q).round(3).tolist()} deg, outside "
          f"{np.flatnonzero(out).tolist()}, refusals {case.refusals[-2:]}")
    assert out.any(), "the stop did not leave a joint outside its range"
    assert case.enable_reason.startswith("recovery enable"), case.enable_reason
