"""Child processes of a benchmark: the command line of bench/node_runner.py, and a
`Process` (exo4_description.ros.process: log file, CPU time, ordered stop, never
outliving the benchmark) on the benchmark's ROS domain (ros.domains.child_env)."""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

from exo4_description.ros.domains import child_env, domain_lock_fds
from exo4_description.ros.process import Process

__all__ = ["BENCH_DIR", "PYTHON", "bench_process", "runner_command"]

BENCH_DIR = Path(__file__).resolve().parent
PYTHON = sys.executable


def runner_command(target: str, args: Sequence[str] = (), *, rt: Sequence[str] = (),
                   trace: Path | None = None, trace_topics: str | None = None,
                   report: Path | None = None, lifetime: float | None = None) -> list[str]:
    """`python bench/node_runner.py [rt] [--trace ..] [--report ..] target -- args`."""
    cmd = [PYTHON, str(BENCH_DIR / "node_runner.py"), *rt]
    if lifetime is not None:
        cmd += ["--lifetime", f"{lifetime:g}"]
    if trace is not None:
        cmd += ["--trace", str(trace)]
        if trace_topics:
            cmd += ["--trace-topics", trace_topics]
    if report is not None:
        cmd += ["--report", str(report)]
    return [*cmd, target, "--", *args]


def bench_process(label: str, cmd: Sequence[str], *, log_path: Path,
                  domain_id: int | None = None,
                  env: Mapping[str, str] | None = None) -> Process:
    """A benchmark's child: on `domain_id` (holding its lock) if given, with bench/ on
    PYTHONPATH (then call start())."""
    full = child_env(domain_id, env) if domain_id is not None else {
        **os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
    full["PYTHONPATH"] = os.pathsep.join(
        p for p in (str(BENCH_DIR), full.get("PYTHONPATH", "")) if p)
    return Process(cmd, label=label, env=full, log_path=log_path,
                   pass_fds=() if domain_id is None else domain_lock_fds(domain_id))
