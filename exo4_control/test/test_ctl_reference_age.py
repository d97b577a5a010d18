"""Layer 1: the stale-reference rule of the hosted current loop (`ReferenceAge`).

The age is counted in periods from stamps (never a wall clock); more than `stale_ticks`
ticks in a row older than `max_age` periods is stale; a fresh reference or a restart
clears the run.  Checked against an independent count over random age sequences.
"""

from __future__ import annotations

import pytest
from exo4_control.errors import ParameterError
from exo4_control.reference_age import ReferenceAge
from hypothesis import given, settings
from hypothesis import strategies as st

MS = 1_000_000


def _monitor(max_age: int = 3, stale_ticks: int = 50) -> ReferenceAge:
    return ReferenceAge(t_s_ns=MS, max_age=max_age, stale_ticks=stale_ticks)


@pytest.mark.parametrize("jitter", [-400_000, 0, 400_000])
def test_the_age_is_the_stamp_difference_rounded_to_periods(jitter: int) -> None:
    """Sample stamps up to 0.4 period off the grid give the same whole-period age."""
    m = _monitor()
    for age in range(8):
        m.update(100 * MS + age * MS + jitter, 100 * MS)
        assert m.age == age


@pytest.mark.parametrize(("max_age", "stale_ticks"), [(3, 50), (1, 0), (5, 7)])
def test_a_dead_planner_trips_max_age_plus_stale_ticks_plus_one_ticks_after_its_last(
        max_age: int, stale_ticks: int) -> None:
    """The reference stops at stamp L: the first stale tick is L + max_age + 1, the trip
    comes at the (stale_ticks + 1)-th of them, L + max_age + stale_ticks + 1, not before."""
    m = _monitor(max_age, stale_ticks)
    last = 10
    tripped = [k for k in range(last + 1, last + 200) if m.update(k * MS, last * MS)]
    assert tripped[0] == last + max_age + stale_ticks + 1
    assert tripped == list(range(tripped[0], last + 200)), "it stays stale"


def test_a_reference_max_age_old_never_trips() -> None:
    """A planner steadily max_age periods behind is tolerated for ever (10 000 ticks)."""
    m = _monitor()
    assert not any(m.update(k * MS, (k - 3) * MS) for k in range(10_000))
    assert m.run == 0


def test_one_fresh_reference_or_a_restart_clears_the_run() -> None:
    """50 stale ticks, then one on time: the count starts again; likewise after restart."""
    m = _monitor()
    for k in range(50):
        assert not m.update((k + 4) * MS, 0)
    assert m.run == 50
    assert not m.update(60 * MS, 59 * MS) and m.run == 0
    for k in range(50):
        assert not m.update((k + 100) * MS, 0)
    m.restart()
    assert m.run == 0 and not m.update(200 * MS, 0)


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ParameterError, match="max_age >= 1"):
        _monitor(max_age=0)
    with pytest.raises(ParameterError, match="stale_ticks >= 0"):
        _monitor(stale_ticks=-1)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(ages=st.lists(st.integers(0, 8), min_size=1, max_size=300),
       max_age=st.integers(1, 6), stale_ticks=st.integers(0, 20))
def test_it_trips_exactly_when_an_independent_count_says_so(
        ages: list[int], max_age: int, stale_ticks: int) -> None:
    """Tick k trips iff the last stale_ticks + 1 ages up to k all exceed max_age."""
    m = _monitor(max_age, stale_ticks)
    for k, age in enumerate(ages):
        window = ages[max(0, k - stale_ticks):k + 1]
        expected = len(window) == stale_ticks + 1 and all(a > max_age for a in window)
        assert m.update((1000 + k) * MS, (1000 + k - age) * MS) == expected
