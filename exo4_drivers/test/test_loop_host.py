"""The chain host: the chain is checked at configure, each controller runs in order on
the values of one tick, and faults, overruns and the controllers' own stops trip, by name,
in the same tick."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pytest
from exo4_description.controller import (
    HOST_STATE,
    REFERENCE_STALE,
    SUPPORT_STATE,
    ChainableController,
    ControllerStop,
    Interfaces,
)
from exo4_description.errors import ConfigError
from exo4_drivers.loop_host import ChainHost, HostParams
from exo4_drivers.trips import CONTROLLER_FAULT, CONTROLLER_OVERRUN

T_S = 1e-3
PERIOD = 1_000_000
Z = np.zeros(4)
LAW = Interfaces(state=HOST_STATE, provides=("i_r",))


class FakeLaw:
    """A controller writing a fixed i_r; `fail` makes it raise; records its calls."""

    def __init__(self, name: str = "fake", interfaces: Interfaces = LAW, *,
                 order: list[str] | None = None) -> None:
        self.name = name
        self.order = order if order is not None else []
        self.interfaces = interfaces
        self.calls: list[tuple[int, Any]] = []
        self.fail = False
        self.stop: ControllerStop | None = None
        self.restarts = 0
        self.stopped = 0
        self.chained: bool | None = None
        self.published: list[tuple[int, list[float]]] = []
        self.out = np.array([0.1, -0.2, 0.3, -0.4])
        self.values: Mapping[str, Any] = {}

    @property
    def nodes(self) -> Sequence[Any]:
        return ()

    def configure(self, values: Mapping[str, Any], *, chained: bool) -> None:
        self.values = values
        self.chained = chained

    def activate(self) -> None:
        self.restarts += 1

    def deactivate(self) -> None:
        self.stopped += 1

    def update(self, stamp_ns: int) -> None:
        self.calls.append((stamp_ns, self.values["q"].copy()))
        self.order.append(self.name)
        if self.fail:
            raise ZeroDivisionError("law blew up")
        if "i_r" in self.interfaces.provides:
            np.copyto(self.values["i_r"], self.out)
        if self.stop is not None:
            raise self.stop

    def publish(self, stamp_ns: int) -> None:
        self.published.append((stamp_ns, list(self.values["i_r"])))

    def close(self) -> None:
        pass


class ScriptedClock:
    """perf_counter_ns stand-in: each chain tick lasts the next of `durations` (ns)."""

    def __init__(self, durations: list[int]) -> None:
        self.t = 0
        self.durations = list(durations)
        self._start = True

    def __call__(self) -> int:
        if not self._start:
            self.t += self.durations.pop(0)
        self._start = not self._start
        return self.t


def host(durations: list[int] | None = None, *, overrun_periods: int = 3,
         chain: Sequence[FakeLaw] | None = None) -> tuple[ChainHost, FakeLaw, list[str]]:
    chain = list(chain) if chain is not None else [FakeLaw()]
    errors: list[str] = []
    clock = ScriptedClock(durations if durations is not None else [10_000] * 100)
    h = ChainHost(chain, HostParams(tuple(c.name for c in chain), T_S, overrun_periods, 1),
                  provided=HOST_STATE, log_error=errors.append, clock_ns=clock)
    return h, chain[-1], errors


def test_fake_law_is_a_chainable_controller() -> None:
    """The protocol is what the host relies on (runtime-checkable)."""
    assert isinstance(FakeLaw(), ChainableController)


def test_a_tick_returns_the_chains_command() -> None:
    """The host's values reach the controller and its i_r comes back, no trip."""
    h, law, errors = host()
    q = np.array([1.0, 2.0, 3.0, 4.0])
    np.copyto(h.values["q"], q)
    i_r, trip = h.tick(7, 123)
    assert trip is None and np.array_equal(i_r, law.out)       # type: ignore[arg-type]
    assert law.calls[0][0] == 123 and np.array_equal(law.calls[0][1], q)
    assert h.ticks == 1 and not errors


SENSE = Interfaces(state=SUPPORT_STATE, provides=("f_h_ua", "f_h_la"))
PLAN = Interfaces(state=("q", "dq"), reference=("f_h_ua", "f_h_la"),
                  provides=("q_r", "dq_r", "ddq_r", "x_hat_h_la"))
LOOP = Interfaces(state=HOST_STATE, reference=("q_r",), provides=("i_r",))


def test_a_chain_runs_in_order_each_chained_to_the_one_before() -> None:
    """[sense, plan, loop] with the supports read: every controller but the first is
    chained (its references come from the one before), and they run in that order."""
    order: list[str] = []
    chain = [FakeLaw("sense", SENSE, order=order), FakeLaw("plan", PLAN, order=order),
             FakeLaw("loop", LOOP, order=order)]
    h = ChainHost(chain, HostParams(("sense", "plan", "loop"), T_S, 3, 1),
                  provided=HOST_STATE + SUPPORT_STATE, log_error=print)
    assert h.chained == (False, True, True)
    assert [c.chained for c in chain] == [False, True, True]
    h.tick(0, 1)
    assert order == ["sense", "plan", "loop"]


def test_a_controller_alone_reads_its_references_from_its_topics() -> None:
    """[loop] alone: nothing provides q_r, so it is not chained (joint_reference on)."""
    h, law, _ = host(chain=[FakeLaw("loop", LOOP)])
    assert h.chained == (False,) and law.chained is False


@pytest.mark.parametrize(("chain", "provided", "missing"), [
    ([("sense", SENSE), ("plan", PLAN), ("loop", LOOP)], HOST_STATE, "'v_s'"),
    ([("sense", SENSE), ("plan", PLAN)], HOST_STATE + SUPPORT_STATE, "'i_r'"),
    ([("plan", PLAN), ("loop", Interfaces(state=("q", "q_r"), provides=("i_r",)))],
     ("dq",), "'q'"),
    ([("loop", Interfaces(state=HOST_STATE, reference=("q_r", "f_h_la"),
                          provides=("i_r",))), ("plan", PLAN)],
     HOST_STATE, "'i_r'"),
])
def test_a_chain_whose_inputs_are_not_provided_is_refused_naming_the_value(
        chain: list[tuple[str, Interfaces]], provided: tuple[str, ...], missing: str) -> None:
    """A value read before anything provides it (or a chain that gives no i_r) is
    refused at configure with one line naming it, before any controller is bound."""
    laws = [FakeLaw(n, i) for n, i in chain]
    with pytest.raises(ConfigError, match=missing) as err:
        ChainHost(laws, HostParams(tuple(n for n, _ in chain), T_S, 3, 1), provided=provided,
                  log_error=print)
    assert "\n" not in str(err.value)
    assert all(law.chained is None for law in laws), "nothing was configured"


def test_feedback_comes_from_anywhere_in_the_chain_and_is_refused_when_absent() -> None:
    """A value read as the previous tick left it (the planner's `limited`) may come from
    a later controller; when nothing in the chain provides it, the chain is refused."""
    plan = Interfaces(state=("q",), provides=("q_r",), feedback=("limited",))
    loop = Interfaces(state=HOST_STATE, reference=("q_r",), provides=("i_r", "limited"))
    h = ChainHost([FakeLaw("plan", plan), FakeLaw("loop", loop)],
                  HostParams(("plan", "loop"), T_S, 3, 1), provided=HOST_STATE, log_error=print)
    assert h.chained == (False, True)
    assert np.array_equal(h.values["limited"], np.zeros(4)), "none limited before a write"
    with pytest.raises(ConfigError, match="plan reads 'limited' of the previous tick"):
        ChainHost([FakeLaw("plan", plan), FakeLaw("loop", LOOP)],
                  HostParams(("plan", "loop"), T_S, 3, 1), provided=HOST_STATE, log_error=print)


def test_a_written_command_that_differs_marks_the_joint_limited() -> None:
    """After the write, a joint whose written command differs from the chain's i_r (the
    supervisor clamped it, or nothing was written) is limited in i_r's direction; the
    others keep what the chain wrote."""
    h, law, _ = host()
    h.tick(0, 1)
    h.values["limited"][:] = (0.0, 0.0, 0.0, -1.0)       # the law's own saturation
    h.written(np.array([0.1, -0.15, 0.3, -0.4]))          # q2 clamped by the supervisor
    assert h.values["limited"].tolist() == [0.0, -1.0, 0.0, -1.0]
    h.values["limited"][:] = 0.0
    h.written(np.zeros(4))                                # nothing written: all limited
    assert h.values["limited"].tolist() == np.sign(law.out).tolist()


def test_a_partly_provided_reference_is_refused() -> None:
    """A controller whose references come half from the chain, half from nowhere."""
    odd = Interfaces(state=HOST_STATE, reference=("q_r", "f_h_la"), provides=("i_r",))
    plan = Interfaces(state=("q",), provides=("q_r",))
    with pytest.raises(ConfigError, match="'f_h_la'"):
        ChainHost([FakeLaw("plan", plan), FakeLaw("odd", odd)],
                  HostParams(("plan", "odd"), T_S, 3, 1), provided=HOST_STATE, log_error=print)


def test_an_exception_in_the_law_is_a_named_trip_in_the_same_tick() -> None:
    """A raising controller gives no command and a controller_fault trip naming the
    controller and the error; the controllers after it do not run."""
    first, law = FakeLaw("first", Interfaces(state=("q",), provides=("q_r",))), FakeLaw()
    h, law, errors = host(chain=[first, law])
    first.fail = True
    i_r, trip = h.tick(5, 1)
    assert i_r is None and trip is not None
    assert trip.name == CONTROLLER_FAULT and trip.sample == 5
    assert trip.detail.startswith("first: ")
    assert "ZeroDivisionError" in trip.detail and "law blew up" in trip.detail
    assert len(errors) == 1 and "Traceback" in errors[0]
    assert not law.calls
    h.tick(6, 2)
    assert len(errors) == 1, "the same fault is logged once"
    assert h.faults == 2
    h.publish(2)
    assert not first.published and not law.published, "a faulted tick publishes nothing"


def test_a_law_that_asks_for_a_stop_trips_the_trip_it_names() -> None:
    """ControllerStop: no command, the named trip with its value and unit, counted as a
    stop, not as a fault, no traceback; its outputs of that tick are still published."""
    h, law, errors = host()
    law.stop = ControllerStop(REFERENCE_STALE, 54.0, "periods", "planner gone")
    i_r, trip = h.tick(9, 1)
    assert i_r is None and trip is not None
    assert (trip.name, trip.value, trip.unit, trip.sample) == (REFERENCE_STALE, 54.0,
                                                               "periods", 9)
    assert "planner gone" in trip.detail
    assert h.stops == 1 and h.faults == 0 and not errors
    h.publish(1)
    assert law.published == [(1, list(law.out))]


def test_a_stop_with_a_bad_trip_name_is_refused() -> None:
    """A trip name with a space cannot be built (the law would then fault instead)."""
    with pytest.raises(ConfigError, match="without spaces"):
        ControllerStop("reference stale", 1.0)


@pytest.mark.parametrize("overrun_periods", [0, 3])
def test_one_call_longer_than_n_periods_trips_overrun(overrun_periods: int) -> None:
    """A tick that held the command for more than N periods trips controller_overrun."""
    h, _law, _ = host([(overrun_periods + 1) * PERIOD + 1], overrun_periods=overrun_periods)
    i_r, trip = h.tick(0, 1)
    assert i_r is None and trip is not None and trip.name == CONTROLLER_OVERRUN
    assert trip.value == overrun_periods + 1 and trip.unit == "periods"


def test_consecutive_overruns_add_up_and_an_on_time_call_resets_them() -> None:
    """Held periods count across consecutive late ticks; one tick within its period
    clears the run; N held periods in a row are tolerated, N + 1 trip."""
    h, _law, _ = host([PERIOD + 5, PERIOD + 5, 10_000, PERIOD + 5, 2 * PERIOD + 5,
                       PERIOD + 5], overrun_periods=3)
    trips = [h.tick(k, k + 1)[1] for k in range(6)]
    assert trips[:5] == [None] * 5            # 1, 2, (reset), 1, 3 held in a row
    assert trips[5] is not None and trips[5].name == CONTROLLER_OVERRUN
    assert trips[5].value == 4
    assert h.overruns == 5 and h.held_periods == 6


def test_activate_clears_the_overrun_run_and_restarts_the_chain() -> None:
    """After a re-enable every controller re-initialises and earlier held periods are
    forgotten; a stop deactivates them."""
    h, law, _ = host([3 * PERIOD + 5, PERIOD + 5], overrun_periods=3)
    assert h.tick(0, 1)[1] is None
    h.activate()
    assert law.restarts == 1
    assert h.tick(1, 2)[1] is None
    h.deactivate()
    assert law.stopped == 1


# --- drive_io hosting a law (in-process node test) ----------------------------------------
def _drive_io_with(law: FakeLaw, ros: Any) -> Any:
    from drive_io_probe import DriveIoProbe
    from rclpy.parameter import Parameter

    return DriveIoProbe(ros, [Parameter("overrun_periods", value=1000)], controllers=[law])


@pytest.mark.ros
@pytest.mark.timeout(60)
def test_drive_io_writes_the_hosted_laws_command_for_each_sample_then_publishes() -> None:
    """Each raw sample is answered by the hosted law's i_r (supervised), stamped with the
    sample; the law saw the checked q; joint_states and the observers' copy follow; drive_io
    does not listen to current_command."""
    from exo4_description.ros.stamps import to_nanoseconds
    from exo4_description.ros.testing import InProcessRos

    from exo4_description import topics
    law = FakeLaw()
    with InProcessRos() as ros:
        h = _drive_io_with(law, ros)
        for _ in range(5):
            n = len(h.dc)
            stamp = h.sample()
            ros.wait_for(lambda n=n: len(h.dc) > n, 5.0, "hw/drive_command")
            assert to_nanoseconds(h.dc.last.header.stamp) == stamp
            assert np.allclose(h.dc.last.effort, law.out)
        ros.wait_for(lambda: len(law.published) == 5, 5.0, "the observers' copies")
        assert [s for s, _ in law.calls] == [s for s, _ in law.published]
        assert np.allclose(law.calls[-1][1], np.asarray(h.js.last.position))
        assert len(law.calls) == 5
        assert h.node.count_subscribers(topics.DRIVE_COMMAND) >= 1
        assert h.node.count_publishers(topics.CURRENT_COMMAND) == 0
        assert not [s for s in h.node.subscriptions if s.topic_name.endswith(
            topics.CURRENT_COMMAND)]


def _stopped_in_the_next_sample(h: Any, ros: Any) -> Any:
    """One more sample: it is answered with zero, hw/drive_enable goes False and the
    supervisor is tripped; the supervisor."""
    from exo4_description.ros.stamps import to_nanoseconds
    from exo4_drivers.supervisor import DriveState
    n = len(h.dc)
    stamp = h.sample()
    ros.wait_for(lambda: len(h.dc) > n, 5.0, "the answer to the stopping sample")
    assert to_nanoseconds(h.dc.last.header.stamp) == stamp
    assert np.all(np.asarray(h.dc.last.effort) == 0.0)
    ros.wait_for(lambda: len(h.enable_log) > 0 and not h.enable_log.last.data, 5.0,
                 "hw/drive_enable False")
    sup = h.node.supervisor
    assert sup.state is DriveState.TRIPPED
    return sup


@pytest.mark.ros
@pytest.mark.timeout(60)
def test_a_raising_hosted_law_disables_the_drives_in_that_sample() -> None:
    """The sample whose law call raised is answered with zero, the enable line drops,
    the trip is controller_fault; later samples are answered with zero while the chain
    goes on running for the observers, and ~/enable restarts it."""
    from exo4_description.ros.testing import InProcessRos
    law = FakeLaw()
    with InProcessRos() as ros:
        h = _drive_io_with(law, ros)
        h.sample()
        ros.wait_for(lambda: len(h.dc) >= 1, 5.0, "the first command")
        law.fail = True
        sup = _stopped_in_the_next_sample(h, ros)
        assert sup.trip.name == CONTROLLER_FAULT
        law.fail = False
        calls = len(law.calls)
        n = len(h.dc)
        h.sample()
        ros.wait_for(lambda: len(h.dc) > n, 5.0, "a zero answer while tripped")
        assert np.all(np.asarray(h.dc.last.effort) == 0.0) and len(law.calls) == calls + 1
        assert law.stopped == 1
        assert h.call("enable").success
        assert law.restarts == 1


@pytest.mark.ros
@pytest.mark.timeout(60)
def test_a_hosted_law_that_asks_for_a_stop_disables_the_drives_in_that_sample() -> None:
    """The sample whose law call raised ControllerStop(reference_stale) is answered with
    zero and the enable line drops; the latched trip is reference_stale at that sample."""
    from exo4_description.ros.testing import InProcessRos
    law = FakeLaw()
    with InProcessRos() as ros:
        h = _drive_io_with(law, ros)
        h.sample()
        ros.wait_for(lambda: len(h.dc) >= 1, 5.0, "the first command")
        assert np.allclose(h.dc.last.effort, law.out)
        law.stop = ControllerStop(REFERENCE_STALE, 54.0, "periods", "planner gone")
        sup = _stopped_in_the_next_sample(h, ros)
        assert sup.trip.name == REFERENCE_STALE
        assert sup.trip.sample == len(law.calls) - 1


def test_a_late_tick_holds_nothing_while_the_drives_are_off_or_in_lockstep() -> None:
    """A tick 5 periods long with the drives off, or on a host without deadlines (the
    lockstep plant waits for the answer), is no overrun; with the drives on it trips."""
    h, _law, _ = host([5 * PERIOD] * 3)
    assert h.tick(0, 1, driving=False)[1] is None and h.overruns == 0
    h2 = ChainHost([FakeLaw()], HostParams(("fake",), T_S, 3, 1), provided=HOST_STATE,
                   log_error=print, clock_ns=ScriptedClock([5 * PERIOD]), deadlines=False)
    assert h2.tick(0, 1)[1] is None and h2.overruns == 0
    trip = h.tick(1, 2)[1]
    assert trip is not None and trip.name == CONTROLLER_OVERRUN
