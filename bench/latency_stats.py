"""Statistics of a timed loop: round trip, late periods, spacing, hops (pure numpy).

Definitions (the README's "how to read it"):

- round trip of sample k: arrival of the hw/drive_command with stamp k at the timing
  plant minus the instant sample k was taken (just before it was published), both
  CLOCK_MONOTONIC in the timing plant.  Percentiles are over the answered samples.
- lost: no answer by the end of the run (+ a grace of 50 ms): 50 periods, so a lost
  sample is also a late one.
- late: lost, or answered more than one period after it was taken, i.e. after the next
  sample is due, or answered by drive_io's stop path (below); `late_fraction` is the
  share of periods that are late.  Without trips this is the "miss" of the earlier
  floor table (reply lost or later than 1 ms).
- stop-path answers: answered with i_r = 0 while drive_io was disabled (after a
  watchdog trip, until re-armed); they are counted as late (the current loop did not
  answer), and excluded from the round trip (they skip the current loop).
- spacing: differences of consecutive instants (timing plant sends, drive_io's
  joint_states publications), with the fraction of gaps over 1.5 periods.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["PERCENTILES", "distribution", "loop_stats", "spacing_stats", "hop_medians",
           "events_by_stamp"]

PERCENTILES = (50.0, 90.0, 99.0, 99.9)
I64 = NDArray[np.int64]


def distribution(values_us: NDArray[np.float64]) -> dict[str, float | int | None]:
    """n, mean, p50, p90, p99, p99.9 and max of a sample in us (None when empty)."""
    n = int(values_us.size)
    if n == 0:
        return {"n": 0, "mean_us": None, "max_us": None,
                **{f"p{p:g}_us": None for p in PERCENTILES}}
    pct = np.percentile(values_us, PERCENTILES)
    out: dict[str, float | int | None] = {"n": n, "mean_us": float(values_us.mean())}
    for p, v in zip(PERCENTILES, pct, strict=True):
        out[f"p{p:g}_us"] = float(v)
    out["max_us"] = float(values_us.max())
    return out


def loop_stats(run: Mapping[str, Any]) -> dict[str, Any]:
    """Statistics of one timing-plant window (the arrays its .npz holds)."""
    period = float(run["period_ns"])
    send = np.asarray(run["send_ns"], dtype=np.int64)
    arrival = np.asarray(run["arrival_ns"], dtype=np.int64)
    nonzero = np.asarray(run["nonzero"], dtype=bool)
    enabled = np.asarray(run["enabled_at_arrival"], dtype=bool)
    answers = np.asarray(run["answers"])
    n = int(send.size)
    answered = arrival > 0
    stop_path = answered & ~(nonzero & enabled) if bool(run.get("check_nonzero", True)) \
        else np.zeros(n, dtype=bool)
    real = answered & ~stop_path
    rtt = (arrival - send).astype(np.float64) / 1e3
    late_mask = ~answered | stop_path | (answered & (rtt > period / 1e3))
    after_next = np.zeros(n, dtype=bool)
    if n > 1:
        after_next[:-1] = answered[:-1] & (arrival[:-1] > send[1:])
    out: dict[str, Any] = {
        "samples": n,
        "answered": int(answered.sum()),
        "lost": int(n - answered.sum()),
        "stop_path_answers": int(stop_path.sum()),
        "duplicates": int((answers > 1).sum()),
        "late": int(late_mask.sum()),
        "late_fraction": float(late_mask.mean()) if n else None,
        "late_after_next_send": int(after_next.sum() + (~answered).sum()),
        "round_trip": distribution(rtt[real]),
        "plant_spacing": spacing_stats(send, period),
    }
    return out


def spacing_stats(t_ns: I64, period_ns: float) -> dict[str, float | int | None]:
    """Spacing of consecutive instants: distribution (us), std, share of gaps > 1.5 T."""
    t = np.sort(np.asarray(t_ns, dtype=np.int64))
    d = np.diff(t).astype(np.float64) / 1e3
    out = distribution(d)
    out["std_us"] = float(d.std()) if d.size else None
    out["gaps_over_1.5T"] = int((d > 1.5 * period_ns / 1e3).sum())
    out["gap_fraction"] = float((d > 1.5 * period_ns / 1e3).mean()) if d.size else None
    return out


def events_by_stamp(stamps: I64, times: I64) -> tuple[I64, I64]:
    """(unique stamps sorted, first instant of each) of one traced event stream."""
    order = np.lexsort((times, stamps))
    s, t = stamps[order], times[order]
    first = np.ones(s.size, dtype=bool)
    first[1:] = s[1:] != s[:-1]
    return s[first], t[first]


def hop_medians(chain: Sequence[tuple[str, tuple[I64, I64]]]) -> list[dict[str, Any]]:
    """Median, p99 (us) and count of the delay between consecutive events of a chain.

    `chain` lists (label, (stamps, instants)) in the order a sample passes them; each
    hop is matched on the stamps present in both neighbours.
    """
    out = []
    for (label_a, (sa, ta)), (label_b, (sb, tb)) in zip(chain[:-1], chain[1:], strict=True):
        _common, ia, ib = np.intersect1d(sa, sb, assume_unique=True, return_indices=True)
        d = (tb[ib] - ta[ia]).astype(np.float64) / 1e3
        out.append({"hop": f"{label_a} -> {label_b}", "n": int(d.size),
                    "p50_us": float(np.median(d)) if d.size else None,
                    "p99_us": float(np.percentile(d, 99)) if d.size else None})
    return out
