"""Layer 3: the rig's layout (current loop in drive_io's thread) in a lockstep graph of
real processes, the planner SIGKILLed: drive_io trips reference_stale a counted number
of samples after the planner's last reference, and answers zero from that sample on.

The graph is the fault suite's (test/fault_harness, step_q1 trial at rest, m_vd 0.5 kg)
with drive_io hosting the current loop (`controllers: [current_loop]`, control.yaml for its
parameters) and no current_loop process.  The plant waits for drive_io's command, the
planner's reference and support_sensing's forces of each sample before the next
(barrier_topics), so while the planner lives every tick uses the reference of the
sample before (age 1).  After the kill the plant drops joint_reference from its
barrier and goes on.  Everything is counted in plant samples: the trip sample k_trip is
drive_io's trip stamp; the planner's last reference k_ref is the newest joint_reference
stamp in the bag or, if newer, the one the trip names (the reference the loop had): a
SIGKILLed planner can have delivered its last references to drive_io and never to the
slower recorder (a loaded fresh-clone run: the bag's newest was 251, drive_io's 395;
test_faults_graph's last_applied_command says the same of the current loop).  The trip
must name at least the bag's newest, less one.  The rule's bound is k_trip - k_ref =
reference_max_age + reference_stale_ticks + 1 (54 with rig.yaml's 3 and 50), one sample
either side allowed for a reference the recorder got and drive_io's hosted node did not.
"""

from __future__ import annotations

import re
import signal
from typing import Any

import numpy as np
import pytest
from exo4_drivers.trips import REFERENCE_STALE
from exo4_sim.bringup import NodeSpec
from fault_harness.graph import (
    HOLD_TIMEOUT,
    T_S_NS,
    WAIT,
    FaultRig,
    GraphRun,
    Phase,
    fault_graph,
    run_graph,
    trial_options,
)
from testkit.rig import RIG

from exo4_description import topics

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.timeout(1200)]

MAX_AGE = int(RIG.tree["current_loop"]["reference_max_age"])
STALE_TICKS = int(RIG.tree["current_loop"]["reference_stale_ticks"])
BOUND = MAX_AGE + STALE_TICKS + 1     # samples from the last reference to the trip
COMMAND_TIMEOUT = 10.0                # s, drive_io's wall-clock backstop: not tested here


def hosted(specs: tuple[NodeSpec, ...]) -> tuple[NodeSpec, ...]:
    """The graph with the current loop inside drive_io: no current_loop process; drive_io
    gets its parameter file, its joint_reference subscription and current_command."""
    cl = next(s for s in specs if s.name == "current_loop")
    out = []
    for s in specs:
        if s.name == "current_loop":
            continue
        if s.name == "drive_io":
            s = NodeSpec(s.name, s.package, s.executable, params=s.params,
                         params_files=s.params_files + tuple(
                             f for f in cl.params_files if f not in s.params_files),
                         subscribes=tuple(t for t in s.subscribes
                                          if t != topics.CURRENT_COMMAND)
                         + (topics.JOINT_REFERENCE,),
                         publishes=s.publishes + (topics.CURRENT_COMMAND,),
                         first_output=s.first_output)
        out.append(s)
    return tuple(out)


@pytest.fixture(scope="module")
def graph(tmp_path_factory: pytest.TempPathFactory) -> GraphRun:
    base = tmp_path_factory.mktemp("reference_stale")
    opts = trial_options(base, drive_io={"controllers": ["current_loop"],
                                         # Wall-clock overruns of a loaded machine are
                                         # test_loop_host's, not this test's.
                                         "overrun_periods": 1000,
                                         "command_timeout": COMMAND_TIMEOUT},
                         plant={"lockstep_timeout": HOLD_TIMEOUT})
    specs = hosted(fault_graph(opts, injector=False, barrier=(
        topics.DRIVE_COMMAND, topics.JOINT_REFERENCE, topics.UPPER_ARM_FORCE,
        topics.LOWER_ARM_FORCE)))
    return run_graph(base, specs, _phases)


def _phases(rig: FaultRig, phases: dict[str, Phase], extra: dict[str, Any]) -> None:
    probe = rig.probe
    rig.wait(lambda: probe.k_now() >= 100, WAIT, "sample 100")
    extra["trip_before_kill"] = "" if rig.enabled() else rig.trip()[0]
    previous = rig.trip()[1]
    extra["k_kill"] = probe.k_now()
    extra["planner_code"] = rig.kill_planner()
    p = Phase("reference_stale", (REFERENCE_STALE,))
    p.trip, p.trip_stamp_ns = rig.wait_trip(previous, timeout=WAIT)
    phases[p.name] = p
    rig.wait_samples(10)


def test_killed_planner_trips_reference_stale_within_the_bound_in_samples(
        graph: GraphRun) -> None:
    """No stop before the kill; then the first trip is reference_stale, BOUND (+/- 1)
    samples after the planner's last reference; the answer to that sample and every one
    after it is zero, and hw/drive_enable went False."""
    tails = {n: "\n".join(t.splitlines()[-15:]) for n, t in graph.logs.items()}
    assert not graph.error, f"{graph.error}\n" + "\n".join(f"--- {n}:\n{t}"
                                                          for n, t in tails.items())
    assert not graph.extra["trip_before_kill"], graph.extra["trip_before_kill"]
    assert graph.codes["planner"] == -signal.SIGKILL
    p = graph.phases["reference_stale"]
    assert p.trip.startswith(REFERENCE_STALE), p.trip
    s = graph.series
    assert s is not None, "no bag was written"
    k_bag = max(st for st, _, _ in s.messages[topics.JOINT_REFERENCE]) // T_S_NS
    named = re.search(r"joint_reference stamped (\d+) ns", p.trip)
    assert named, f"the trip does not name the loop's newest reference: {p.trip}"
    k_loop = int(named.group(1)) // T_S_NS
    assert k_loop >= k_bag - 1, (f"the loop's newest reference ({k_loop}) is older than "
                                 f"the recorder's ({k_bag})")
    k_ref = max(k_bag, k_loop)
    k_trip = p.k_trip
    print(f"planner killed at ~{graph.extra['k_kill']}, last reference {k_ref} (bag "
          f"{k_bag}, drive_io {k_loop}), reference_stale at {k_trip}: {k_trip - k_ref} "
          f"samples (rule: {BOUND})")
    assert BOUND - 1 <= k_trip - k_ref <= BOUND + 1, (k_ref, k_trip, p.trip)
    zero_before = [k for k in range(k_ref, k_trip)
                   if np.all(np.isfinite(s.i_r[k])) and s.zero(k)]
    assert not zero_before, f"zero answers before the trip: {zero_before[:10]}"
    assert s.safe_from(k_trip, s.n) == k_trip, "not zero from the trip's own sample on"
    assert False in s.enable
