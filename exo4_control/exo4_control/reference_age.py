"""The age of the planner reference a hosted current loop uses, and its stale rule.

In drive_io's thread the current loop takes the newest joint_reference
(docs/design/realtime-loop.md); a planner that dies or falls behind leaves it on an ever older
one.  The age is counted in control periods from the reference's stamp (the planner
stamps its output with the joint state it was computed from; after a (re)start the held
q counts as a reference of the restart's sample) to the sample's stamp, never on a wall
clock.  More than `stale_ticks` ticks in a row on a reference more than `max_age`
periods old is stale: the hosted current loop stops the drives with `reference_stale`
(docs/design/safety.md, "The loop in one thread", with the measured tolerance).
"""

from __future__ import annotations

from .errors import ParameterError

__all__ = ["ReferenceAge"]


class ReferenceAge:
    """Counts the ticks in a row whose reference is more than `max_age` periods old."""

    def __init__(self, *, t_s_ns: int, max_age: int, stale_ticks: int) -> None:
        """t_s_ns: the control period in ns; max_age: periods; stale_ticks: ticks."""
        if t_s_ns <= 0 or max_age < 1 or stale_ticks < 0:
            raise ParameterError(f"ReferenceAge: expected t_s_ns > 0, max_age >= 1 and "
                                 f"stale_ticks >= 0, got {t_s_ns}, {max_age}, {stale_ticks}")
        self.t_s_ns = t_s_ns
        self.max_age = max_age
        self.stale_ticks = stale_ticks
        self.run = 0          # ticks in a row on a reference older than max_age
        self.age = 0          # periods, the age at the last update

    def update(self, sample_ns: int, reference_ns: int) -> bool:
        """The tick of `sample_ns` uses the reference stamped `reference_ns`: True when
        that makes more than `stale_ticks` ticks in a row older than `max_age` periods.
        The age is rounded to whole periods (sample stamps carry jitter on the rig)."""
        self.age = (sample_ns - reference_ns + self.t_s_ns // 2) // self.t_s_ns
        if self.age > self.max_age:
            self.run += 1
        else:
            self.run = 0
        return self.run > self.stale_ticks

    def restart(self) -> None:
        """A (re)start: the count begins again."""
        self.run = 0
        self.age = 0
