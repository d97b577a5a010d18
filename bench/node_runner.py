"""Run a node's `main()` in this process under the real-time setup, with optional tracing.

    python bench/node_runner.py [--fifo 80] [--cpus 1] [--mlock] [--gc freeze] \
        [--trace out.npz] [--report out.json] exo4_drivers.drive_io_node -- --ros-args ...

The module's `main()` is called as a console script would call it (sys.argv set to the
module name and the arguments after `--`), so the node runs exactly as installed; this
wrapper only adds, around it:

1. CPU affinity, SCHED_FIFO and mlockall *before* the module is imported, so that the
   DDS threads rclpy.init starts inherit the policy (`realtime.py`);
2. the GC policy after the imports (so gc.freeze covers numpy, pinocchio and rclpy);
3. tracing of publish/receive instants and GC passes (`tracing.py`), saved on exit;
4. a JSON report on exit: what was applied, CPU time, context switches, exit status;
   with `--profile DIR` (or $EXO4_PROFILE_DIR), a cProfile of main() in DIR;
5. with `--lifetime S`, a backstop: after S s the process interrupts itself (SIGINT,
   then SIGTERM 5 s later, then exits hard 5 s after that), so that a node outlives
   its benchmark by at most S s even if the orchestrator is killed.

A target of the form `path/to/script.py` is run by file (the bench's own processes).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import os
import resource
import signal
import sys
import threading
import time
from pathlib import Path
from types import ModuleType

from realtime import GC_POLICIES, RealtimeRequest, apply_gc_policy, apply_realtime

__all__ = ["main"]


def _parse(argv: list[str]) -> tuple[argparse.Namespace, list[str]]:
    if "--" in argv:
        cut = argv.index("--")
        own, rest = argv[:cut], argv[cut + 1:]
    else:
        own, rest = argv, []
    parser = argparse.ArgumentParser(prog="node_runner", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("target", help="module with a main() (a.b.c) or a script path (.py)")
    parser.add_argument("--fifo", type=int, default=None, metavar="PRIORITY",
                        help="SCHED_FIFO priority 1..99 (only if permitted)")
    parser.add_argument("--cpus", default=None, help="CPU affinity, e.g. 1 or 0,1")
    parser.add_argument("--mlock", action="store_true", help="mlockall(current|future)")
    parser.add_argument("--gc", default="default", choices=GC_POLICIES, help="GC policy")
    parser.add_argument("--trace", default=None, help="save traced instants to this .npz")
    parser.add_argument("--trace-topics", default=None,
                        help="comma-separated topic suffixes to trace (default: all)")
    parser.add_argument("--trace-capacity", type=int, default=2_000_000,
                        help="events kept (default 2e6: 6 events/tick for 5 min at 1 kHz)")
    parser.add_argument("--report", default=None, help="write a JSON report here on exit")
    parser.add_argument("--profile", default=os.environ.get("EXO4_PROFILE_DIR"),
                        metavar="DIR", help="cProfile main() into DIR/<target>.prof "
                        "(default: $EXO4_PROFILE_DIR, so a benchmark's children inherit it)")
    parser.add_argument("--lifetime", type=float, default=None, metavar="SECONDS",
                        help="stop this process after SECONDS (SIGINT, SIGTERM, exit)")
    return parser.parse_args(own), rest


def _load(target: str) -> ModuleType:
    if target.endswith(".py"):
        path = Path(target).resolve()
        sys.path.insert(0, str(path.parent))
        spec = importlib.util.spec_from_file_location(path.stem, path)
        if spec is None or spec.loader is None:
            raise SystemExit(f"node_runner: cannot load {target}")
        module = importlib.util.module_from_spec(spec)
        sys.modules[path.stem] = module
        spec.loader.exec_module(module)
        return module
    return importlib.import_module(target)


def _backstop(lifetime: float) -> None:
    """A daemon thread that ends this process `lifetime` s from now."""
    def stop() -> None:
        time.sleep(lifetime)
        print(f"node_runner: lifetime of {lifetime:g} s over, stopping", file=sys.stderr,
              flush=True)
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(5.0)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5.0)
        os._exit(124)
    threading.Thread(target=stop, name="lifetime", daemon=True).start()


def main(argv: list[str] | None = None) -> int:
    args, rest = _parse(list(sys.argv[1:] if argv is None else argv))
    if args.lifetime is not None:
        _backstop(args.lifetime)
    cpus = None if args.cpus is None else tuple(int(c) for c in args.cpus.split(","))
    # Scheduling and memory first: threads started later (DDS) inherit them.
    report = apply_realtime(RealtimeRequest(fifo_priority=args.fifo, cpus=cpus,
                                            lock_memory=args.mlock))
    module = _load(args.target)
    entry = getattr(module, "main", None)
    if entry is None:
        raise SystemExit(f"node_runner: {args.target} has no main()")
    messages = dict(report.messages)
    applied = dict(report.applied)
    if args.gc != "default":
        applied["gc"], messages["gc"] = apply_gc_policy(args.gc)
    print(f"node_runner {args.target}: " + ("; ".join(f"{k}: {v}" for k, v in
                                                      messages.items()) or "no RT setup"),
          file=sys.stderr, flush=True)
    tracer = None
    if args.trace:
        from tracing import Tracer, install
        topics = None if args.trace_topics is None else tuple(
            t for t in args.trace_topics.split(",") if t)
        tracer = Tracer(args.trace_capacity, topics=topics)
        install(tracer)
    sys.argv = [args.target, *rest]
    t0, c0 = time.monotonic(), time.process_time()
    status: int | None = 0
    profiler = None
    if args.profile:
        import cProfile
        profiler = cProfile.Profile()
        profiler.enable()
    try:
        status = entry()
    except SystemExit as exc:
        status = exc.code if isinstance(exc.code, int) else 1
    finally:
        wall, cpu = time.monotonic() - t0, time.process_time() - c0
        if profiler is not None:
            profiler.disable()
            Path(args.profile).mkdir(parents=True, exist_ok=True)
            name = Path(args.target).stem if args.target.endswith(".py") else args.target
            profiler.dump_stats(str(Path(args.profile) / f"{name}.prof"))
        if tracer is not None:
            tracer.save(args.trace)
        if args.report:
            usage = resource.getrusage(resource.RUSAGE_SELF)
            Path(args.report).write_text(json.dumps({
                "target": args.target, "argv": rest, "applied": applied,
                "messages": messages, "wall_s": wall, "cpu_s": cpu,
                "cpu_fraction": cpu / wall if wall > 0 else None,
                "voluntary_switches": usage.ru_nvcsw,
                "involuntary_switches": usage.ru_nivcsw,
                "max_rss_kb": usage.ru_maxrss, "status": status,
                "trace_events": None if tracer is None else tracer.n,
                "trace_dropped": None if tracer is None else tracer.dropped,
            }, indent=1))
    return int(status or 0)


if __name__ == "__main__":
    sys.exit(main())
