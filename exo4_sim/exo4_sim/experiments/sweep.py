"""Run many `RunSpec`s, on several cores, with a progress line per finished run.

Specs are de-duplicated (a figure that shares runs with another, e.g. Fig. 10 with
Fig. 7, runs them once).  With jobs > 1 the runs go to a process pool of the
'forkserver' context (Linux; 'spawn' elsewhere): each worker imports the package and
builds its own models from the spec (pinocchio objects do not pickle).  A result
depends only on its spec (the plant's noise generator is seeded from `RunSpec.seed`),
so the outcome is the same for any number of jobs and any completion order.  As with
any 'spawn'/'forkserver' pool, a script that calls `run_specs` with jobs > 1 must do so
under `if __name__ == "__main__":`.

Progress (stderr): one line per finished run with the elapsed wall time and an ETA
that weights the remaining runs by their simulated duration.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import TextIO

from .errors import ExperimentError
from .runs import RunResult, RunSpec, build_trial, execute, nominal_model

__all__ = ["run_specs", "default_jobs", "expected_duration"]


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


def run_specs(specs: Sequence[RunSpec], *, jobs: int | None = None, progress: bool = True,
              stream: TextIO | None = None,
              label: Callable[[RunResult], str] | None = None) -> dict[RunSpec, RunResult]:
    """Run every distinct spec once; {spec: result}.

    jobs: worker processes (default os.cpu_count(); 1 runs in this process).
    progress: print a line per finished run to `stream` (default: sys.stderr at call
    time).  label: the text of a progress line for a result (default: the spec's
    description and its peak |f_la|).
    """
    if progress and stream is None:
        stream = sys.stderr
    elif not progress:
        stream = None
    unique = list(dict.fromkeys(specs))
    if not unique:
        return {}
    n_jobs = default_jobs() if jobs is None else int(jobs)
    if n_jobs < 1:
        raise ExperimentError(f"jobs: expected >= 1, got {jobs}")
    durations = {spec: expected_duration(spec) for spec in unique}
    # Longest first: the pool's last minutes are not spent on one long run.
    order = sorted(unique, key=lambda s: -durations[s])
    total_sim = sum(durations.values())
    results: dict[RunSpec, RunResult] = {}
    start = time.perf_counter()
    done_sim = 0.0

    def report(result: RunResult) -> None:
        nonlocal done_sim
        results[result.spec] = result
        done_sim += durations[result.spec]
        if stream is None:
            return
        elapsed = time.perf_counter() - start
        eta = elapsed * (total_sim - done_sim) / done_sim if done_sim > 0 else float("nan")
        text = label(result) if label is not None else (
            f"{result.spec.describe()}: peak |f_la| {result.summary['f_la_peak']:.2f} N")
        print(f"[{len(results):>3}/{len(unique)}] {text}  ({result.wall_s:.1f} s)  "
              f"elapsed {elapsed:.0f} s, ETA {eta:.0f} s", file=stream, flush=True)

    if n_jobs == 1 or len(unique) == 1:
        for spec in order:
            report(execute(spec))
    else:
        with ProcessPoolExecutor(max_workers=min(n_jobs, len(unique)),
                                 mp_context=_context()) as pool:
            pending: set[Future[RunResult]] = {pool.submit(execute, spec) for spec in order}
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in finished:
                    report(future.result())
    return results
