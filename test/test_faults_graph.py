"""Layer 3: fault injection into the whole simulated graph over DDS (issue 6).

The harness (graph, injector, probe, bag series) is test/fault_harness.  Two lockstep
graphs of real node processes (exo4_sim.bringup's SimGraph, an isolated
localhost domain each, every node with its YAML defaults), every fault at a known plant
sample, every outcome read back from the bag the trial recorder wrote (lossless: one
message per sample and topic) and from a probe for the live decisions.

Both graphs play the step_q1 trial (human at rest until t = 0.5 s, then a 20 deg step of
the shoulder joint q_h1 in 0.4 s; both supports attached) with rig.yaml's controllers,
the planner's desired mass m_vd = M_VD = 0.5 kg as configured (b_vd = 40 m_vd; set
explicitly, with blend_time 0): the loop holds the arm at rest until the human's step
(measured in-process: no stop before the step at 0.5 s, |f_la| < 0.4 N).  (The paper's
design, c(s) on the drive alone, stopped itself at rest within 0.2-0.45 s at 0.5 kg; the
suite used to run at 5 kg for that reason.)

Graph A: a fault injector between the plant and the drivers (the plant's hw/joint_raw
and hw/support_raw are remapped to plant/*; the injector forwards them, corrupting a
channel from a given sample on when told on fault/command, the sample being chosen by
the injector relative to the drives' enable so that the test's latency does not count):

  3  a frozen torque channel and a frozen force channel (from the same sample), NaN on a
     torque channel and on a force channel (same sample), a raw stamp that does not
     advance;
  5  emergency stop by topic (the injector sends it right before sample k0) and by
     service;
  8  every re-enable after a cleared stop (no step, no wound-up value), and one left
     running for 100 ms (no stop, no step, bounded force; see there for the command
     bound, asserted in-process);
  1  killed current loop: the plant keeps sampling (one sample per lockstep timeout)
     without commands; drive_io's sample watchdog zeroes and latches;
  6  a burst of bad parameters on planner, drive_io, support_sensing and plant;
  7  the recorder SIGTERMed at the end while the graph runs: a complete bag.

While the drives are stopped the injector holds the plant's samples back and the plant
waits (lockstep timeout FROZEN_TIMEOUT) until the test has re-enabled the drives,
releasing one sample at a time while the cause is being cleared: on the rig the end
stops, brakes or the wearer hold the arm while the operator clears a stop; in the
simulation the arm would sag into the supports' hard stops and block every re-enable.

Graph B, without injector: the current loop takes the latest reference (sync
free_running), as on the free-running rig; the plant's lockstep timeout is HOLD_TIMEOUT
until the force stop, so that a node stalled by the machine's load is waited for and
does not count as late periods (which trip drive_io's watchdog, as measured on CI):

  2  killed planner: the loop holds the last reference (bounds on the i_r step and the
     drift of q); the plant drops joint_reference from its lockstep barrier (a run-time
     change of barrier_topics) and goes on waiting for the drive command, the current
     loop and support_sensing's forces (so that a force stop, published before its
     sample's force, is out before the next sample exists, as the planner's reference
     ensured while it ran);
  7  a second recorder SIGKILLed mid-run, recovered with bagio.reindex_bag, compared
     with the first (SIGTERMed) recorder's bag;
  4  too much force: the human's step pushes the held arm past a support's limit;
  6  the bad-parameter burst on the current loop.

"Time to the safe state": k_detect is the first sample at which the fault is detectable
by its rule (the faulty sample itself; for a frozen channel FROZEN_SAMPLES later; for a
force the first sample over the limit; for an e-stop the sample during which it
arrived), k_safe the first sample from which drive_io answers zero i_r on
hw/drive_command until the next enable, with hw/drive_enable False; k_safe - k_detect
in control periods.  In lockstep the plant applies the answer to sample k over
[t_k, t_k+1): 0 periods means the faulty sample's own period already ran with zero.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import signal
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from exo4_description.graph import LOOPS
from exo4_description.ros.testing import WaitTimeoutError
from exo4_sim.plant_node import DEFAULT_BARRIER
from fault_harness.graph import (
    AFTER_STOP_TIMEOUT,
    HOLD_TIMEOUT,
    LEAD,
    RIG,
    T_S_NS,
    WAIT,
    FaultRig,
    GraphRun,
    Phase,
    Series,
    fault_graph,
    force_of,
    read_bag,
    run_graph,
    trial_options,
)

from exo4_description import topics
from exo4_drivers import bagio

# Generous: only ends a hung run (graph A alone is ~1.5 min; several times that under load).
pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.timeout(1200)]

FIRST_FAULT = 30          # sample of the first fault (graph A), queued before the start
FROZEN_SAMPLES = 20       # drive_io / support_sensing default frozen_samples
WATCHDOG_PERIODS = 5      # drive_io default
STEP_SAMPLE = 500         # the step trial's human step starts at t = 0.5 s
# Re-enable (test 8): over the first REENABLE_WINDOW periods after the drives run again
# (or until the next stop, if sooner):
REENABLE_WINDOW = 100     # periods (100 ms)
DI_R_MAX = 1.0            # V per period: no step larger than 10 % of the +/-10 V range
F_RISE_MAX = 20.0         # N: neither |f| rises more than this above its value at the enable
# Killed planner (test 2): over HOLD_WINDOW periods after the last reference, or up to the
# human's step if that comes sooner (the kill lands when the probe has seen sample 120,
# and the probe can lag the plant by 100+ samples on a loaded machine), at least
# MIN_HOLD_WINDOW:
HOLD_WINDOW = 250         # periods
MIN_HOLD_WINDOW = 150     # periods
Q_DRIFT_MAX = math.radians(2.0)   # rad, |q - q at the last reference|
# s, drive_io's wall-clock backstop (its bound): these graphs test the sample watchdog and
# the hold, and a loaded machine stalls a node for seconds; the backstop is
# test_drivers_topics'.
COMMAND_TIMEOUT = 10.0

# --- graph A ------------------------------------------------------------------------------
@pytest.fixture(scope="module", params=LOOPS)
def graph_a(request: pytest.FixtureRequest,
            tmp_path_factory: pytest.TempPathFactory) -> GraphRun:
    """Graph A: the injector phases, in one run (module docstring), in each loop layout
    (chained: support_sensing, the planner and the current loop inside drive_io; the
    killed-current-loop phase is the separate layout's only)."""
    loop = request.param
    base = tmp_path_factory.mktemp(f"faults_a_{loop}")
    # settle_speed 0: no enable interlock.  These phases re-enable right after each
    # injected stop while the step_q1 arm still swings in its supports; the interlock
    # would hold every enable back for 1.5-3 s of plant time, one released sample per
    # refusal (a run took over 15 min).  test_reenable_graph tests the interlock.
    opts = trial_options(base, support_sensing={"trip_republish_periods": 5,
                                                "settle_speed": 0.0},
                    drive_io={"protective_hold_periods": 10,
                              "command_timeout": COMMAND_TIMEOUT})
    specs = fault_graph(dataclasses.replace(opts, loop=loop), injector=True)
    run = run_graph(base, specs, _phases_a,
                    prepare=lambda rig, extra: _prepare_a(rig, extra, loop))
    run.extra["loop"] = loop
    return run


def _prepare_a(rig: FaultRig, extra: dict[str, Any], loop: str) -> None:
    """Before the plant starts: the first fault, at an absolute sample."""
    extra["loop"] = loop
    extra["frozen_id"] = rig.inject("freeze", target="joint", channel=2,
                                    samples=FROZEN_SAMPLES + 1, also=(("support", 3),),
                                    start=FIRST_FAULT)


def _phases_a(rig: FaultRig, phases: dict[str, Phase], extra: dict[str, Any]) -> None:
    graph, probe = rig.graph, rig.probe
    rig.frozen_plant = True

    def add(phase: Phase) -> None:
        phases[phase.name] = phase
        if phase.error:
            raise WaitTimeoutError(f"phase {phase.name}: {phase.error}")

    # 3: a torque channel (tau_L of q3) and a force channel (la_x) frozen from sample
    # FIRST_FAULT (queued before the start, _prepare_a): drive_io trips on its own
    # channel FROZEN_SAMPLES later, support_sensing's sensor_frozen goes out on
    # protective_stop at that sample too (read from the bag).
    add(rig.run_phase(Phase("frozen", ("sensor_frozen",), delay=FROZEN_SAMPLES),
                      queued=extra["frozen_id"]))

    # 5: emergency stop by topic, sent by the injector right before sample k0 (LEAD
    # samples after the enable); then released.
    add(rig.run_phase(Phase("estop_topic", ("emergency_stop",)),
                      queue=lambda: rig.inject("estop_on")))
    release_id = rig.inject("estop_off", start=probe.k_now() + 1)
    for _ in range(50):
        if rig.applied_at(release_id) is not None:
            break
        rig.step_stopped()

    # 5: emergency stop by service (momentary); k_fault is the sample it latched in.
    def estop_service() -> int:
        rig.wait_samples(LEAD)
        ok, _ = graph.call_trigger("drive_io/emergency_stop", WAIT)
        assert ok
        return -1
    add(rig.run_phase(Phase("estop_service", ("emergency_stop",)), act=estop_service))

    # 8: a re-enable left running for REENABLE_WINDOW periods, no fault injected.
    previous = rig.trip()[1]
    k_on = rig.ensure_running()
    rig.wait(lambda: probe.k_now() > k_on + REENABLE_WINDOW + 5 or rig.stopped(), WAIT,
             f"{REENABLE_WINDOW} periods after the re-enable at {k_on}")
    extra["reenable"] = {"k_enable": k_on, "stopped": rig.stopped()}
    if not rig.stopped():
        # Park the arm as every other phase ends (stopped, the plant held), or the plant
        # runs on while the test prepares the next fault and a slow machine meets the
        # human's step at sample STEP_SAMPLE (seen once: a force stop at sample 601).
        ok, reason = graph.call_trigger("drive_io/emergency_stop", WAIT)
        assert ok, reason
        extra["reenable"]["parked"] = True
    trip, stamp = rig.wait_trip(previous)
    extra["reenable"].update(trip=trip, k_trip=stamp // T_S_NS)
    rig.wait(lambda: rig.held_after(stamp // T_S_NS), WAIT, "the injector's hold")
    rig.freeze(True)

    # 3: NaN on a torque channel (tau_L of q2) and on a force channel (la_y) of the same
    # sample: drive_io trips on its own channel, support_sensing's non_finite_sensor goes
    # out on protective_stop for that sample too (read from the bag).
    add(rig.run_phase(Phase("nan", ("non_finite_sensor",)), queue=lambda: rig.inject(
        "nan", target="joint", channel=1, samples=1, also=(("support", 4),))))

    # 3: a raw joint sample whose stamp does not advance (the previous one sent again).
    add(rig.run_phase(Phase("stale_joint", ("sensor_stale",)),
                      queue=lambda: rig.inject("repeat", target="joint", samples=1)))

    # 1: killed current loop: the plant keeps sampling (one sample per lockstep timeout:
    # it waits for current_command), drive_io gets no commands; its sample watchdog
    # (watchdog_periods) acts before the wall-clock backstop (COMMAND_TIMEOUT here).
    # Chained, the current loop is drive_io's own process (test_chained_loop: its faults).
    def kill_loop() -> int:
        rig.wait_samples(LEAD)
        extra["k_kill_current_loop"] = probe.k_now()
        extra["current_loop_code"] = rig.kill("current_loop")
        return extra["k_kill_current_loop"] + 1           # the first sample it misses
    if extra["loop"] == "separate":
        add(rig.run_phase(Phase("killed_current_loop", ("watchdog",),
                                delay=WATCHDOG_PERIODS), act=kill_loop))
        extra["enable_after_watchdog"] = rig.graph.call_trigger("drive_io/enable", WAIT)

    # 6: a burst of bad parameters on the nodes still alive; the graph keeps running (no
    # hold, no freeze) on the old values.  The current loop is dead: drive_io disabled
    # answers every sample with zero, and the plant waits AFTER_STOP_TIMEOUT for the dead
    # loop's command (no fault left whose timing matters).
    ok, reason = graph.call_trigger("drive_io/disable", WAIT)
    assert ok, reason
    rig.lockstep_timeout(AFTER_STOP_TIMEOUT)
    rig.hold(False)
    extra["params"] = _bad_parameter_burst(rig, ("planner", "drive_io", "support_sensing",
                                                 "plant"))


BAD_PARAMETERS: dict[str, list[tuple[str, Any, str]]] = {
    # node: [(parameter, bad value, words of the refusal)]
    "planner": [("m_vd", [-1.0, 0.5, 0.5], "must be > 0"),
                ("m_vd", [float("nan"), 0.5, 0.5], "finite"),
                ("m_vd", "heavy", "type"),
                ("m_vd", [0.5, 0.5], "exactly 3"),
                ("k_hat_s_la", [1e9, 1e3, 1e3], "outside the allowed range")],
    "current_loop": [("omega_c", float("nan"), "out of range"),
                     ("mode", "bogus", "expected one of"),
                     ("omega_c", 1e6, "out of range")],
    "drive_io": [("watchdog_periods", 0, "out of range"),
                 ("v_c_max", [10.0, 10.0], "exactly 4"),
                 ("t_s", 0.002, "read-only"),
                 ("soft_wall", -0.1, "out of range")],
    "support_sensing": [("lower_arm.force_limit", -5.0, "out of range"),
                        ("limit_samples", 500, "within 0.1 s")],
    "plant": [("k_s_la", [-1.0, 1245.0, 1245.0], "must be > 0"),
              ("k_s_la", [1245.0, float("inf"), 1245.0], "finite")],
}


def _bad_parameter_burst(rig: FaultRig, nodes: tuple[str, ...]) -> dict[str, Any]:
    graph = rig.graph
    names = {node: sorted({n for n, _, _ in BAD_PARAMETERS[node]}) for node in nodes}
    before = {node: graph.get_parameters(node, n) for node, n in names.items()}
    k0 = rig.probe.k_now()
    results = []
    for node in nodes:
        for name, value, words in BAD_PARAMETERS[node]:
            (ok, reason), = graph.set_parameters(node, {name: value})
            results.append({"node": node, "name": name, "value": repr(value), "ok": ok,
                            "reason": reason, "words": words})
    after = {node: graph.get_parameters(node, n) for node, n in names.items()}
    k1 = rig.wait_samples(10)
    return {"results": results, "before": before, "after": after, "k0": k0, "k1": k1,
            "alive": {n: c.running for n, c in graph.children.items()}}


# --- graph B ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def graph_b(tmp_path_factory: pytest.TempPathFactory) -> GraphRun:
    """Graph B: killed planner, the human's step on the held arm, a SIGKILLed recorder."""
    base = tmp_path_factory.mktemp("faults_b")
    # command_timeout: on a loaded machine a 0.5 s wall-clock wait for a command happens
    # at start-up; this graph tests the hold, not drive_io's backstop (graph A does).
    # HOLD_TIMEOUT until the force stop, AFTER_STOP_TIMEOUT after it (support_sensing then
    # withholds the out-of-range samples of the arm lying in the hard stops).
    opts = trial_options(base, current_loop={"sync": "free_running"},
                    drive_io={"command_timeout": COMMAND_TIMEOUT},
                    plant={"lockstep_timeout": HOLD_TIMEOUT})
    # The plant also waits for support_sensing's forces: once the planner (which answers
    # after them) is dead, that keeps a force stop of sample k ahead of sample k + 1.
    specs = fault_graph(opts, injector=False, kill_bag=base / "bag_kill",
                        barrier=DEFAULT_BARRIER + (topics.UPPER_ARM_FORCE,
                                                   topics.LOWER_ARM_FORCE))
    run = run_graph(base, specs, _phases_b)
    run.extra["kill_bag"] = base / "bag_kill"
    return run


def _phases_b(rig: FaultRig, phases: dict[str, Phase], extra: dict[str, Any]) -> None:
    probe = rig.probe
    # 2: killed planner; the loop (sync free_running) holds the last reference.  The
    # plant drops joint_reference from its barrier (it still waits for the drive command
    # and the current loop's answer, as before, so a slow machine changes nothing).
    rig.wait(lambda: probe.k_now() >= 100, WAIT, "sample 100")
    if not rig.enabled() or not probe.running():      # the loop stopped by itself
        rig.spontaneous.append(f"graph B: {rig.trip()[0]}")
        rig.ensure_running()
    rig.wait(lambda: probe.k_now() >= 120, WAIT, "sample 120")
    extra["k_kill_planner"] = probe.k_now()
    extra["planner_code"] = rig.kill_planner()
    # 7: SIGKILL the second recorder while data flows.
    rig.wait(lambda: probe.k_now() >= 300, WAIT, "sample 300")
    extra["k_at_sigkill"] = probe.k_now()
    extra["sigkill_code"] = rig.kill("trial_recorder_kill")
    # 4: the human's step (from STEP_SAMPLE) pushes on the arm held at that reference.
    p = Phase("too_much_force", ("lower_arm_force", "upper_arm_force"))
    p.k_enable, p.k_fault = extra["k_kill_planner"], STEP_SAMPLE
    p.trip, p.trip_stamp_ns = rig.wait_trip(rig.trip()[1], timeout=WAIT)
    phases[p.name] = p
    rig.lockstep_timeout(AFTER_STOP_TIMEOUT)
    rig.wait_samples(20)
    # 6: bad parameters on the current loop (dead in graph A by then), graph running.
    extra["params"] = _bad_parameter_burst(rig, ("current_loop",))


# --- checks ------------------------------------------------------------------------------
def ok_run(run: GraphRun, *names: str) -> Series:
    """The run's series, failing with the run's error and logs if it did not complete."""
    tails = {n: "\n".join(t.splitlines()[-15:]) for n, t in run.logs.items()}
    assert not run.error, f"{run.error}\n" + "\n".join(f"--- {n}:\n{t}"
                                                      for n, t in tails.items())
    for name in names:
        assert name in run.phases, f"phase {name} did not run: {sorted(run.phases)}"
        phase = run.phases[name]
        assert not phase.error, f"{name}: {phase.error}"
        assert phase.trip.startswith(phase.expect), (name, phase.trip)
    assert run.series is not None, "no bag was written"
    return run.series


def time_to_safe(run: GraphRun, s: Series, phase: Phase) -> int:
    """k_safe - k_detect in periods (module docstring): k_safe is the first sample at or
    after k_detect that drive_io answered with zero; the answers then stay zero until the
    test re-enabled the drives (latched), which is checked too."""
    k = phase.k_detect
    zeros = [j for j in range(max(k, 0), s.n) if s.zero(j)]
    assert zeros, f"{phase.name}: drive_io never answered zero from sample {k} on"
    k_safe = zeros[0]
    k_on = s.running_from(k_safe)
    enables = [p.k_enable for p in run.phases.values()]
    if "reenable" in run.extra:
        enables.append(run.extra["reenable"]["k_enable"])
    later = [j for j in enables if j > phase.k_trip]
    if later and k_on is not None:
        assert k_on >= min(later) - 1, (f"{phase.name}: the drives ran again at sample "
                                        f"{k_on}, before the test re-enabled them "
                                        f"({min(later)})")
    return k_safe - k


def last_applied_command(s: Series, k_trip: int) -> int:
    """The last sample before k_trip that drive_io answered with a non-zero i_r, i.e.
    with a current_loop command.  Read from hw/drive_command (drive_io survives), not
    from the recorder's current_command: a SIGKILLed writer can deliver its last
    messages to drive_io and never to the recorder (measured on CI: the recorder's last
    was 2 samples older than drive_io's).  The recorder never saw a newer one."""
    running = [k for k in range(k_trip) if np.all(np.isfinite(s.i_r[k])) and not s.zero(k)]
    assert running, "drive_io never applied a current_loop command"
    k_last = running[-1]
    seen = max(st for st, _, _ in s.messages[topics.CURRENT_COMMAND]) // T_S_NS
    assert seen <= k_last, (seen, k_last)
    return k_last


def assert_never_non_finite(s: Series) -> None:
    """Not one non-finite value left current_loop or drive_io, nor reached joint_states
    or the support forces."""
    for topic in (topics.CURRENT_COMMAND, topics.DRIVE_COMMAND, topics.JOINT_STATES):
        for stamp, _, m in s.messages.get(topic, []):
            values = list(m.effort) + list(getattr(m, "position", [])) + \
                list(getattr(m, "velocity", []))
            assert all(math.isfinite(v) for v in values), (topic, stamp, values)
    for topic in (topics.UPPER_ARM_FORCE, topics.LOWER_ARM_FORCE):
        for stamp, _, m in s.messages.get(topic, []):
            assert all(math.isfinite(v) for v in force_of(m)), (topic, stamp)


def stop_messages(s: Series, name: str, stamp_ns: int) -> list[str]:
    """protective_stop texts of trip `name` caused by the sample stamped stamp_ns."""
    return [t for t in s.stops if t.startswith(name + ":")
            and t.endswith(f"[sample stamp {stamp_ns} ns]")]


def test_3_bad_sensor_values_stop_the_drives_and_never_pass_on(graph_a: GraphRun) -> None:
    """Frozen, NaN and stale raw samples (torque and force channels): the named trip at
    the sample the rule can see it, the safe state within one period of that, the
    force-side trip on protective_stop for the same sample, nothing non-finite leaves
    current_loop or drive_io, and the faulty samples never reach joint_states."""
    s = ok_run(graph_a, "frozen", "nan", "stale_joint")
    a = graph_a.phases
    for name in ("frozen", "nan", "stale_joint"):
        p = a[name]
        # latched at the faulty sample, or the one before it when the stop came from
        # support_sensing (its sample of the same stamp can arrive before drive_io's)
        assert p.k_trip in (p.k_detect - 1, p.k_detect), (name, p.k_trip, p.k_detect, p.trip)
        assert time_to_safe(graph_a, s, p) <= 1, name
    frozen, nan = a["frozen"], a["nan"]
    # Whichever stop reached drive_io first names the trip; both nodes detected theirs:
    # support_sensing's is on protective_stop for that sample, drive_io's own shows as
    # the sample missing from joint_states (below).
    assert "bit-identical for 20 samples" in frozen.trip
    assert "tau_L_q3" in frozen.trip or "la_x" in frozen.trip
    assert stop_messages(s, "sensor_frozen", frozen.k_detect * T_S_NS), s.stops
    assert "tau_L_q2" in nan.trip or "la_y" in nan.trip
    assert any("la_y" in t for t in stop_messages(s, "non_finite_sensor",
                                                  nan.k_fault * T_S_NS)), s.stops
    assert "does not advance" in a["stale_joint"].trip
    assert_never_non_finite(s)
    js = {st // T_S_NS for st, _, _ in s.messages[topics.JOINT_STATES]}
    forces = {st // T_S_NS for st, _, _ in s.messages[topics.LOWER_ARM_FORCE]}
    assert nan.k_fault not in js and nan.k_fault not in forces
    assert frozen.k_detect not in js and frozen.k_detect not in forces


def test_5_emergency_stop_by_topic_and_service_within_one_period(graph_a: GraphRun) -> None:
    """The e-stop topic (sent right before sample k0) and the ~/emergency_stop service:
    drive_io answers zero with the drives disabled from the sample it was in, or the
    next, on."""
    s = ok_run(graph_a, "estop_topic", "estop_service")
    topic, service = graph_a.phases["estop_topic"], graph_a.phases["estop_service"]
    assert "(topic)" in topic.trip and "(service)" in service.trip
    assert topic.k_trip in (topic.k_fault - 1, topic.k_fault), (topic.k_trip, topic.k_fault)
    assert time_to_safe(graph_a, s, topic) <= 1
    service.k_fault = service.k_trip         # the service's arrival: the latched sample
    assert time_to_safe(graph_a, s, service) <= 1


def test_1_killed_current_loop_zero_within_the_watchdog_and_latched(graph_a: GraphRun
                                                                     ) -> None:
    """Separate layout: current_loop SIGKILLed; its last command answers sample k_last;
    the sample watchdog_periods + 1 later is answered with zero and the drives disabled,
    and every answer stays zero (latched) until ~/enable."""
    if graph_a.extra["loop"] == "chained":
        pytest.skip("chained: no current_loop process to kill; an exception in the hosted "
                    "current loop is test_chained_loop's")
    s = ok_run(graph_a, "killed_current_loop")
    p = graph_a.phases["killed_current_loop"]
    assert graph_a.codes["current_loop"] == -signal.SIGKILL
    k_last = last_applied_command(s, p.k_trip)
    assert p.k_trip - k_last == WATCHDOG_PERIODS + 1, (k_last, p.k_trip, p.trip)
    assert p.trip.startswith(f"watchdog: {WATCHDOG_PERIODS + 1} periods")
    assert time_to_safe(graph_a, s, Phase("watchdog", ("watchdog",), k_fault=p.k_trip,
                                          trip_stamp_ns=p.trip_stamp_ns)) == 0
    answered = [st // T_S_NS for st, _, _ in s.messages[topics.DRIVE_COMMAND]
                if st // T_S_NS > k_last]
    assert answered and answered[0] == p.k_trip, answered[:10]
    ok, reason = graph_a.extra["enable_after_watchdog"]
    assert ok and "cleared watchdog" in reason


def hold_after_planner_death(run: GraphRun) -> dict[str, Any]:
    """Graph B's hold after the planner's kill (test 2): the window, how many samples of
    it were answered, the largest i_r step (V per period) and the drift of q (rad)."""
    s = ok_run(run)
    k_ref = max(st for st, _, _ in s.messages[topics.JOINT_REFERENCE]) // T_S_NS
    window = range(k_ref + 1, min(k_ref + 1 + HOLD_WINDOW, STEP_SAMPLE))
    rows = [k for k in range(window.start - 1, window.stop)
            if np.all(np.isfinite(s.i_r[k]))]
    out: dict[str, Any] = {"k_ref": k_ref, "window": len(window), "answered": len(rows),
                           "stopped": any(s.zero(k) for k in rows)}
    if len(rows) > 1:
        i_r = s.i_r[rows]
        q = s.q[[k for k in rows if np.all(np.isfinite(s.q[k]))]]
        out["max_step_V"] = float(np.max(np.abs(np.diff(i_r, axis=0))))
        out["max_drift_rad"] = float(np.max(np.abs(q - q[0])))
    return out


def test_2_killed_planner_the_loop_holds_without_jump_or_runaway(graph_b: GraphRun) -> None:
    """planner SIGKILLed: for HOLD_WINDOW periods after its last reference (or until the
    human's step, at least MIN_HOLD_WINDOW) the current loop keeps answering (>= 90 % of
    the samples), i_r finite with steps <= DI_R_MAX between answers, and q stays within
    Q_DRIFT_MAX of q at the last reference; no stop."""
    ok_run(graph_b)
    assert graph_b.codes["planner"] == -signal.SIGKILL
    h = hold_after_planner_death(graph_b)
    assert h["window"] >= MIN_HOLD_WINDOW, (
        f"the planner's last reference was at sample {h['k_ref']}: only {h['window']} "
        f"periods before the human's step at {STEP_SAMPLE}")
    # The plant waits for every answer (lockstep_timeout HOLD_TIMEOUT), so a miss is rare.
    assert h["answered"] >= 0.9 * h["window"], f"only {h['answered']} of {h['window']}"
    assert not h["stopped"], "the drives stopped during the hold"
    assert h["max_step_V"] <= DI_R_MAX, f"i_r stepped by {h['max_step_V']:.3f} V"
    assert h["max_drift_rad"] <= Q_DRIFT_MAX, \
        f"q drifted by {math.degrees(h['max_drift_rad']):.3f} deg"


def test_4_force_over_the_limit_stops_within_one_period(graph_b: GraphRun) -> None:
    """The human's step pushes the held arm: from the first sample whose |f| exceeds a
    support's limit (150 N upper arm, 160 N lower arm), drive_io answers zero within one
    period, the trip naming that support and a force over its limit."""
    s = ok_run(graph_b, "too_much_force")
    p = graph_b.phases["too_much_force"]
    limits = {"upper_arm_force": float(RIG.upper_arm.force_limit),
              "lower_arm_force": float(RIG.lower_arm.force_limit)}
    over = (s.f_ua > limits["upper_arm_force"]) | (s.f_la > limits["lower_arm_force"])
    crossings = np.flatnonzero(over[STEP_SAMPLE:]) + STEP_SAMPLE
    assert crossings.size, "the step never pushed a support past its limit"
    p.k_fault = int(crossings[0])
    name = "upper_arm_force" if s.f_ua[p.k_fault] > limits["upper_arm_force"] \
        else "lower_arm_force"
    assert p.trip.startswith(name + ":"), (p.trip, p.k_fault)
    assert float(p.trip.split(":")[1].split()[0]) > limits[name]
    assert time_to_safe(graph_b, s, p) <= 1


def test_6_bad_parameters_are_refused_and_the_graph_keeps_running(graph_a: GraphRun,
                                                                  graph_b: GraphRun) -> None:
    """Negative, NaN, wrong type, wrong length, out-of-range and read-only values on every
    node: each refused with its reason, the values read back unchanged, every process
    alive and the plant still stepping."""
    seen = set()
    for run in (graph_a, graph_b):
        assert not run.error, run.error
        burst = run.extra["params"]
        for r in burst["results"]:
            assert not r["ok"], r
            assert r["words"] in r["reason"], r
            seen.add(r["node"])
        assert burst["before"] == burst["after"]
        assert all(burst["alive"].values()), burst["alive"]
    assert seen == set(BAD_PARAMETERS)


def per_sample_counts(s: Series, topic: str) -> tuple[int, int]:
    """(distinct stamps, last sample) of a per-sample topic."""
    stamps = {st for st, _, _ in s.messages.get(topic, [])}
    return len(stamps), max(stamps) // T_S_NS


def test_7_killed_recorder_sigterm_bag_complete_sigkill_bag_recovered(
        graph_a: GraphRun, graph_b: GraphRun, tmp_path: Path) -> None:
    """SIGTERM: the recorder exits 0 with a closed bag holding every sample of the
    per-sample topics from 0 to the signal.  SIGKILL: reindex recovers a bag whose every
    topic is a prefix of the complete bag's, losing at most flush_messages messages."""
    for run in (graph_a, graph_b):
        s = ok_run(run)
        assert run.extra["sigterm_code"] == 0
        assert (run.bag / "metadata.yaml").exists()
        count, last = per_sample_counts(s, topics.TRUE_HUMAN_POSITION)   # plant -> bag
        assert count == last + 1, f"{last + 1 - count} plant samples missing from the bag"
        assert last >= run.extra["k_at_sigterm"]
        # Everything an independent subscriber (the probe, deep queue) received on
        # hw/drive_command up to the signal is in the bag, once.
        answers = [st for st, _, _ in s.messages[topics.DRIVE_COMMAND]]
        assert len(answers) == len(set(answers)), "a message was recorded twice"
        seen = set(run.extra.get("probe_dc_stamps", []))
        assert seen, "the probe received no hw/drive_command"
        missing = sorted(seen - set(answers))
        run.extra["sigterm_lost"] = len(missing)
        assert not missing, f"{len(missing)} messages the probe saw are not in the bag"
    assert graph_b.extra["sigkill_code"] == -signal.SIGKILL
    assert not (graph_b.extra["kill_bag"] / "metadata.yaml").exists()
    # Recovered in a copy: graph B is shared by both layouts' runs of this test.
    kill_bag = shutil.copytree(graph_b.extra["kill_bag"], tmp_path / "bag_kill")
    bagio.reindex_bag(kill_bag)
    recovered = read_bag(kill_bag)
    full = graph_b.series.messages  # type: ignore[union-attr]
    k_kill = graph_b.extra["k_at_sigkill"]
    lost = 0
    # The per-sample topics of nodes alive the whole run (the planner was SIGKILLed: its
    # last message may reach one recorder and not the other).
    for topic in (topics.JOINT_RAW, topics.SUPPORT_RAW, topics.DRIVE_COMMAND,
                  topics.JOINT_STATES, topics.UPPER_ARM_FORCE, topics.LOWER_ARM_FORCE,
                  topics.CURRENT_COMMAND, topics.TRUE_HUMAN_POSITION):
        msgs = full[topic]
        got = [st for st, _, _ in recovered.get(topic, [])]
        want = [st for st, _, _ in msgs]
        assert got == want[:len(got)], f"{topic}: the recovered bag is not a prefix"
        lost += sum(1 for st in want[len(got):] if 0 <= st <= k_kill * T_S_NS)
    graph_b.extra["sigkill_lost"] = lost
    assert lost <= 2500, f"{lost} messages up to the kill were lost (bound 2500)"



def reenables(run: GraphRun, s: Series) -> list[dict[str, Any]]:
    """Every re-enable of graph A: the first non-zero answer k_on after it, the last
    non-zero answer before the stop, the window until the next stop (<= 100 periods)."""
    starts = [p.k_enable for p in run.phases.values() if p.k_enable > FIRST_FAULT]
    if "reenable" in run.extra:
        starts.append(run.extra["reenable"]["k_enable"])
    out = []
    for k_en in sorted(set(starts)):
        k_on = s.running_from(k_en)
        if k_on is None:
            continue
        pre = max((j for j in range(k_on) if np.all(np.isfinite(s.i_r[j]))
                   and not s.zero(j)), default=None)
        end = next((j for j in range(k_on, min(s.n, k_on + REENABLE_WINDOW))
                    if s.zero(j)), min(s.n, k_on + REENABLE_WINDOW))
        rows = [j for j in range(k_on, end) if np.all(np.isfinite(s.i_r[j]))]
        i_r = np.vstack([np.zeros(4), s.i_r[rows]])
        f = np.fmax(s.f_ua, s.f_la)
        stopped = [j for j in range(pre + 1 if pre is not None else 0, k_on)
                   if np.all(np.isfinite(s.i_cmd[j]))]
        out.append({
            "k_on": k_on, "periods": end - k_on,
            "first": float(np.max(np.abs(i_r[1]))),
            "wound": float(np.max(np.abs(s.i_cmd[stopped[-1]]))) if stopped else None,
            "max_step": float(np.max(np.abs(np.diff(i_r[1:], axis=0)))) if len(rows) > 1
            else 0.0,
            "i_pre": None if pre is None else float(np.max(np.abs(s.i_r[pre]))),
            "i_max": float(np.max(np.abs(i_r))),
            "f_on": float(np.nanmax(f[k_on:k_on + 3])),
            "f_rise": float(np.nanmax(f[k_on:end]) - np.nanmax(f[k_on:k_on + 3])),
            "q_drop_deg": float(np.degrees(np.nanmax(np.abs(s.q[k_on:end] - s.q[k_on])))),
        })
    return out


def test_8_re_enable_restarts_the_command_without_a_step(graph_a: GraphRun) -> None:
    """After every cleared stop the first command is no larger than the last command
    before the stop (+ DI_R_MAX), whatever the current loop computed while its commands
    were not applied ("wound"), and i_r then moves by at most DI_R_MAX per period: the
    loop re-initialised from the measured state; no integrator jumped the command to a
    wound-up value (ros2_control #674)."""
    s = ok_run(graph_a)
    events = reenables(graph_a, s)
    graph_a.extra["reenables"] = events
    # One re-enable per phase; chained, there is no killed-current-loop phase.
    assert len(events) >= (5 if graph_a.extra["loop"] == "chained" else 6), events
    for e in events:
        assert e["i_pre"] is not None and e["first"] <= e["i_pre"] + DI_R_MAX, e
        assert e["max_step"] <= DI_R_MAX, e


def test_8_re_enable_keeps_running_and_force_bounded_for_100_ms(graph_a: GraphRun) -> None:
    """The re-enable left running: for REENABLE_WINDOW periods no stop, the first command
    within DI_R_MAX of the one before the stop (the current loop restarts from the
    model's holding torque g(q), exo4_control CurrentLoop.reset), and |f| on either
    support rising at most F_RISE_MAX above its value at the re-enable.

    Not asserted here: |i_r| within DI_R_MAX of its value before the stop over the whole
    window.  Measured in five runs: 3.6-4.7 V against 3.1-3.7 V before, passing in one;
    the arm has sagged for the stopped samples (0.3-0.9 deg after the enable) and the
    planner's q_r drifts from q on q2 by 0.2-0.4 mrad per period at rest before and after
    the stop (the loop's own finding, docs/results/fault-injection.md), so in the graph the bound
    depends on the harness's timing.  The bound is asserted deterministically in-process
    (test_faults_cores.test_short_stop_re_enable_stays_near_the_held_command), where it
    fails without the holding torque."""
    s = ok_run(graph_a)
    k_en = graph_a.extra["reenable"]["k_enable"]
    e = next(x for x in reenables(graph_a, s) if x["k_on"] >= k_en)
    graph_a.extra["reenable_window"] = e
    assert e["periods"] >= REENABLE_WINDOW, e
    assert e["i_pre"] is not None and e["first"] <= e["i_pre"] + DI_R_MAX, e
    assert e["f_rise"] <= F_RISE_MAX, e


def test_figures_of_the_fault_suite(graph_a: GraphRun, graph_b: GraphRun,
                                    tmp_path_factory: pytest.TempPathFactory) -> None:
    """The note's figures: faults injected, faults that reached the safe state, the
    worst-case time to it (control periods), messages lost; written as JSON and
    printed.  Every injected fault must have reached the safe state."""
    rows = []
    chained = graph_a.extra["loop"] == "chained"
    for run, names in ((graph_a, ("frozen", "estop_topic", "estop_service", "nan",
                                  "stale_joint", *(() if chained else ("killed_current_loop",)))),
                       (graph_b, ("too_much_force",))):
        s = ok_run(run, *names)
        for name in names:
            p = run.phases[name]
            if name == "estop_service":
                p.k_fault = p.k_trip
            if name == "killed_current_loop":     # the first sample without a command
                p.k_fault = last_applied_command(s, p.k_trip) + 1
            if name == "too_much_force":
                over = (s.f_ua > RIG.upper_arm.force_limit) | (s.f_la > RIG.lower_arm.force_limit)
                p.k_fault = int(np.flatnonzero(over[STEP_SAMPLE:])[0]) + STEP_SAMPLE
            safe = time_to_safe(run, s, p)
            rows.append({"fault": name, "trip": p.trip.split(" (")[0], "k_fault": p.k_fault,
                         "detection_delay": p.delay, "k_trip": p.k_trip,
                         "periods_detect_to_safe": safe,
                         "periods_fault_to_safe": safe + p.delay,
                         "spontaneous_stops_before": len(p.spontaneous)})
    lost = {}
    for label, run in (("A", graph_a), ("B", graph_b)):
        s = ok_run(run)
        count, last = per_sample_counts(s, topics.TRUE_HUMAN_POSITION)
        lost[f"graph {label} SIGTERM bag: plant samples missing"] = last + 1 - count
    for label, run in (("A", graph_a), ("B", graph_b)):
        lost[f"graph {label} SIGTERM bag: hw/drive_command the probe saw, not in the bag"] \
            = run.extra.get("sigterm_lost")
    lost["graph B SIGKILL bag: messages up to the kill not recovered"] = \
        graph_b.extra.get("sigkill_lost")
    # The killed planner (graph B) reached its safe state when the loop held the arm
    # within test 2's bounds (no stop there is part of them).
    hold = hold_after_planner_death(graph_b)
    held = (hold["window"] >= MIN_HOLD_WINDOW and hold["answered"] >= 0.9 * hold["window"]
            and not hold["stopped"] and hold.get("max_step_V", math.inf) <= DI_R_MAX
            and hold.get("max_drift_rad", math.inf) <= Q_DRIFT_MAX)
    figures = {
        "faults_injected": len(rows) + 1,   # + the killed planner (graph B)
        "reached_safe_state": sum(1 for r in rows if r["periods_detect_to_safe"] <= 1)
        + int(held),
        "worst_periods_detect_to_safe": max(r["periods_detect_to_safe"] for r in rows),
        "worst_periods_fault_to_safe": max(r["periods_fault_to_safe"] for r in rows),
        "faults": rows, "messages_lost": lost,
        "bad_parameters_refused": sum(len(r.extra["params"]["results"])
                                      for r in (graph_a, graph_b)),
        "hold_after_planner_death": hold,
        "reenables": graph_a.extra.get("reenables"),
        "reenable_window": graph_a.extra.get("reenable_window"),
        "reenable_window_stop": graph_a.extra.get("reenable"),
        "spontaneous_stops": graph_a.spontaneous + graph_b.spontaneous,
    }
    out = tmp_path_factory.mktemp("fault_figures") / "figures.json"
    out.write_text(json.dumps(figures, indent=2, default=str) + "\n")
    print("\nfault-injection figures (" + str(out) + "):\n" +
          json.dumps(figures, indent=2, default=str))
    assert figures["reached_safe_state"] == figures["faults_injected"]
    assert figures["worst_periods_detect_to_safe"] <= 1
