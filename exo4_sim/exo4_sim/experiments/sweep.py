"""Run many `RunSpec`s, on several cores or a Dask cluster, with a progress line per run.

`run_specs` de-duplicates specs, reuses and stores results in a `cache`, and sends the
runs to a dask.distributed scheduler, a 'forkserver' process pool (jobs > 1) or this
process; a result depends only on its spec.  Engines and progress: docs/design/sweep.md.
"""

from __future__ import annotations

import multiprocessing
import os
import queue
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, TextIO

from .cache import ResultCache
from .errors import ExperimentError, SchedulerError
from .runs import RunResult, RunSpec, build_trial, execute, nominal_model

__all__ = ["run_specs", "default_jobs", "expected_duration", "connect", "SweepStats",
           "scheduler_address"]

CONNECT_TIMEOUT = 10.0   # s, to reach a Dask scheduler before giving up
_EXECUTE_LOCK = threading.Lock()


def default_jobs() -> int:
    """os.cpu_count(), at least 1."""
    return max(1, os.cpu_count() or 1)


def expected_duration(spec: RunSpec) -> float:
    """s of simulated time a spec will run (for ordering and the ETA)."""
    if spec.duration > 0:
        return spec.duration
    return float(build_trial(spec, nominal_model()).duration)


def _context() -> multiprocessing.context.BaseContext:
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


def connect(address: str, *, timeout: float = CONNECT_TIMEOUT) -> Any:
    """A dask.distributed Client of the scheduler at `address`; SchedulerError if it
    cannot be reached within `timeout` s."""
    try:
        from distributed import Client
    except ImportError as exc:  # pragma: no cover - pinned in requirements.txt
        raise SchedulerError(f"--scheduler needs dask.distributed: {exc}") from None
    try:
        return Client(address, timeout=f"{timeout}s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SchedulerError(f"cannot reach the Dask scheduler at {address!r} within "
                             f"{timeout:g} s: {exc}") from None


def scheduler_address(scheduler: Any) -> str:
    """The address of a scheduler given as an address or a Client."""
    if isinstance(scheduler, str):
        return scheduler
    rpc = getattr(scheduler, "scheduler", None)
    return str(getattr(rpc, "address", None) or scheduler)


def execute_locked(spec: RunSpec) -> RunResult:
    """`execute` for a Dask task: one run at a time per process (the per-process models
    of runs.nominal_model are not thread-safe, and a worker may run several threads)."""
    with _EXECUTE_LOCK:
        return execute(spec)


class SweepStats:
    """What one `run_specs` did (its `stats` argument, filled in): runs, from the cache,
    computed, the keys of corrupt entries computed again, wall time."""

    def __init__(self, total: int = 0) -> None:
        self.total = total
        self.cached = 0
        self.computed = 0
        self.corrupt: list[str] = []
        self.wall_s = 0.0

    def as_dict(self) -> dict[str, Any]:
        return {"runs": self.total, "cached": self.cached, "computed": self.computed,
                "corrupt_recomputed": list(self.corrupt), "wall_s": self.wall_s}


def _local(order: Sequence[RunSpec], n_jobs: int) -> Iterator[RunResult]:
    if n_jobs == 1 or len(order) == 1:
        for spec in order:
            yield execute(spec)
        return
    with ProcessPoolExecutor(max_workers=min(n_jobs, len(order)),
                             mp_context=_context()) as pool:
        pending: set[Future[RunResult]] = {pool.submit(execute, spec) for spec in order}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                yield future.result()


def _dask(order: Sequence[RunSpec], scheduler: Any) -> Iterator[RunResult]:
    client = connect(scheduler) if isinstance(scheduler, str) else scheduler
    try:
        done: queue.SimpleQueue[Any] = queue.SimpleQueue()
        futures = [client.submit(execute_locked, spec, pure=False) for spec in order]
        for future in futures:         # called in the client's thread as each one ends
            future.add_done_callback(done.put)
        try:
            for _ in futures:
                yield done.get().result()
        finally:
            client.cancel(futures)
    finally:
        if isinstance(scheduler, str):
            client.close()


def run_specs(specs: Sequence[RunSpec], *, jobs: int | None = None, progress: bool = True,
              stream: TextIO | None = None,
              label: Callable[[RunResult], str] | None = None,
              cache: ResultCache | None = None,
              scheduler: Any = None,
              stats: SweepStats | None = None) -> dict[RunSpec, RunResult]:
    """Run every distinct spec once; {spec: result}.

    jobs: local worker processes (default os.cpu_count(); 1 runs in this process).
    progress: print a line per finished run to `stream` (default: sys.stderr at call
    time).  label: the text of a progress line for a result (default: the spec's
    description and its peak |f_la|).  cache: take runs from it and store new ones.
    scheduler: a dask.distributed scheduler address or Client; the runs go there
    instead of to local processes (jobs is then unused).  stats: filled in with what
    was taken from the cache and what was computed.
    """
    if progress and stream is None:
        stream = sys.stderr
    elif not progress:
        stream = None
    unique = list(dict.fromkeys(specs))
    stats = stats if stats is not None else SweepStats()
    stats.total = len(unique)
    if not unique:
        return {}
    n_jobs = default_jobs() if jobs is None else int(jobs)
    if n_jobs < 1:
        raise ExperimentError(f"jobs: expected >= 1, got {jobs}")
    start = time.perf_counter()
    results: dict[RunSpec, RunResult] = {}
    if cache is not None:
        seen = len(cache.corrupt)
        for spec in unique:
            hit = cache.get(spec)
            if hit is not None:
                results[spec] = hit
        stats.cached = len(results)
        for key, reason in cache.corrupt[seen:]:
            stats.corrupt.append(key)
            if stream is not None:
                print(f"cache: entry {key[:12]} is corrupt ({reason}); computing it again",
                      file=stream, flush=True)
    todo = [spec for spec in unique if spec not in results]
    durations = {spec: expected_duration(spec) for spec in todo}
    # Longest first: the pool's last minutes are not spent on one long run.
    order = sorted(todo, key=lambda s: -durations[s])
    total_sim = sum(durations.values())
    done_sim = 0.0
    if stream is not None:
        where = (f" on Dask scheduler {scheduler_address(scheduler)}"
                 if scheduler is not None else
                 f" on {min(n_jobs, len(todo))} local worker(s)" if todo else "")
        print(f"sweep: {len(unique)} runs, {stats.cached} from the cache, {len(todo)} to "
              f"compute{where}", file=stream, flush=True)

    def report(result: RunResult) -> None:
        nonlocal done_sim
        results[result.spec] = result
        stats.computed += 1
        if cache is not None:
            cache.put(result)
        done_sim += durations[result.spec]
        if stream is None:
            return
        elapsed = time.perf_counter() - start
        eta = elapsed * (total_sim - done_sim) / done_sim if done_sim > 0 else float("nan")
        text = label(result) if label is not None else (
            f"{result.spec.describe()}: peak |f_la| {result.summary['f_la_peak']:.2f} N")
        print(f"[{len(results):>3}/{len(unique)}] {text}  ({result.wall_s:.1f} s)  "
              f"elapsed {elapsed:.0f} s, ETA {eta:.0f} s", file=stream, flush=True)

    if order:
        engine = _dask(order, scheduler) if scheduler is not None else _local(order, n_jobs)
        for result in engine:
            report(result)
    stats.wall_s = time.perf_counter() - start
    return results
