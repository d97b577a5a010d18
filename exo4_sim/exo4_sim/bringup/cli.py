"""exo4-bringup: the simulated exo4 graph as separate processes, and the main job (`demo`).

    exo4-bringup [run] [options]   one trial: plant, drive_io, support_sensing, planner,
                                   current_loop (+ trial_recorder with --record)
    exo4-bringup demo [options]    the main job (`make demo`): the KUKA trial at rig.yaml's
                                   k_s_la and at 312 N/m, both bags, Table 2 summary

What a run does, step by step: docs/howto/bringup.md.
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from exo4_description.errors import Exo4Error
from exo4_description.graph import LOOPS
from exo4_description.params import rig_default
from exo4_description.ros.signals import StopSignals, raise_if_stopped
from exo4_description.ros.stacks import enable_stack_dump
from exo4_description.topics import DEFAULT_NAMESPACE

from exo4_description.config import CurrentLoopDefaults

from .spec import DEMO_STIFFNESS, DEMO_TURNS, BringupError, TrialOptions, console_script
from .trial import run_trial

__all__ = ["build_parser", "main"]


def _timestamp() -> str:
    return datetime.now(UTC).strftime("%Y%m%d-%H%M%S")


def _new_folder(path: Path | None, default_name: str) -> Path:
    out = Path("results") / f"{default_name}-{_timestamp()}" if path is None else Path(path)
    if out.exists():
        raise BringupError(f"{out} exists already: not overwriting it (pick another --out)")
    return out


def _parse_extra(items: Sequence[str]) -> dict[str, dict[str, Any]]:
    import yaml
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        node, sep, rest = item.partition(":")
        name, sep2, value = rest.partition("=")
        if not (sep and sep2 and node and name):
            raise BringupError(f"--param {item!r}: expected NODE:NAME=VALUE, e.g. "
                               f"planner:m_vd=[1.0,1.0,1.0]")
        out.setdefault(node, {})[name] = yaml.safe_load(value)
    return out


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=None,
                        help="the run folder to create (must not exist); default "
                             "results/<command>-<UTC time>")
    parser.add_argument("--namespace", default=DEFAULT_NAMESPACE, help="robot namespace")
    parser.add_argument("--domain-id", type=int, default=None,
                        help="ROS domain id; default: a free one (1..100)")
    parser.add_argument("--seed", type=int, default=0, help="sensor-noise seed")
    parser.add_argument("--no-noise", action="store_true", help="noise-free sensors")
    parser.add_argument("--startup-timeout", type=float, default=90.0,
                        help="s to wait for the graph to connect")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    parser.add_argument("--loop", choices=LOOPS, default="separate",
                        help="loop layout: separate = each node its own process (default), "
                             "chained = support_sensing, planner and current_loop hosted in "
                             "drive_io's thread (the rig's layout)")


def build_parser() -> argparse.ArgumentParser:
    """The exo4-bringup command line."""
    parser = argparse.ArgumentParser(
        prog="exo4-bringup", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command")
    run = sub.add_parser("run", help="one trial over real topics (the default command)")
    _common(run)
    run.add_argument("--mode", choices=("lockstep", "free_running"), default="lockstep")
    run.add_argument("--trial", default="kuka",
                     choices=("kuka", "step_q1", "step_q2", "step_q3", "step_q4", "step_all",
                              "none"))
    run.add_argument("--duration", type=float, default=0.0,
                     help="s of plant time; 0 = the trial's own length")
    run.add_argument("--turns", type=float, default=2.0, help="kuka: revolutions")
    run.add_argument("--k-s-la", type=float, default=rig_default("supports.lower_arm.k_s", 0),
                     help="N/m lower-arm support stiffness (the planner's estimate too)")
    run.add_argument("--k-hat-s-la", type=float, default=None,
                     help="N/m the planner's stiffness estimate, if not k_s_la")
    run.add_argument("--m-vd", type=float, default=None, help="kg desired mass (b = 40 m)")
    run.add_argument("--compensator", choices=("dob_dltc", "sltc", "none"), default=None)
    run.add_argument("--design", choices=CurrentLoopDefaults.DESIGNS, default="arm",
                     help="current-loop design: arm = rig.yaml's defaults (c(s) for drive + "
                          "link), paper = its current_loop.paper_design (c(s) on the drive "
                          "alone; unstable in the KUKA trial, docs/results/current-loop-status.md)")
    run.add_argument("--record", action="store_true",
                     help="record a bag with trial_recorder (into the run folder)")
    run.add_argument("--param", action="append", default=[], metavar="NODE:NAME=VALUE",
                     help="an extra node parameter (YAML value), repeatable")
    demo = sub.add_parser("demo", help="the main job: KUKA trial at 1245 and 312 N/m, bags, "
                                       "Table 2 summary and plots")
    _common(demo)
    demo.add_argument("--turns", type=float, default=DEMO_TURNS,
                      help="revolutions of the circle per trial")
    demo.add_argument("--stiffness", type=float, nargs="+", default=list(DEMO_STIFFNESS),
                      help="N/m values of k_s_la; the first is the reference")
    demo.add_argument("--design", choices=CurrentLoopDefaults.DESIGNS, default="arm",
                      help="current-loop design (default arm: rig.yaml's defaults, stable "
                           "in this trial; paper: current_loop.paper_design, unstable here, "
                           "docs/results/current-loop-status.md)")
    return parser


def _cmd_run(ns: argparse.Namespace) -> int:
    out = _new_folder(ns.out, "bringup")
    opts = TrialOptions(
        label=ns.trial, mode=ns.mode, trial=ns.trial, duration=ns.duration,
        kuka_turns=ns.turns, k_s_la=ns.k_s_la, k_hat_s_la=ns.k_hat_s_la, m_vd=ns.m_vd,
        compensator=ns.compensator, design=ns.design, seed=ns.seed, noise=not ns.no_noise,
        record=ns.record, loop=ns.loop,
        bag=out / "bag" if ns.record else None, extra=_parse_extra(ns.param))
    result = run_trial(opts, out / "logs", namespace=ns.namespace, domain_id=ns.domain_id,
                       startup_timeout=ns.startup_timeout, quiet=ns.quiet)
    print(json.dumps(result.as_dict(), indent=2))
    return 0


def _cmd_demo(ns: argparse.Namespace) -> int:
    wall0 = time.monotonic()
    out = _new_folder(ns.out, "demo")
    out.mkdir(parents=True)
    results = []
    stiffness = [float(k) for k in ns.stiffness]
    for i, k in enumerate(stiffness):
        raise_if_stopped()
        label = f"kuka_k{k:g}"
        print(f"== exo4 demo {i + 1}/{len(stiffness)}: KUKA trial, {ns.turns:g} turns, "
              f"k_s_la = K_hat_s_la = {k:g} N/m, {ns.design} design, lockstep",
              file=sys.stderr, flush=True)
        opts = TrialOptions(label=label, trial="kuka", kuka_turns=ns.turns, k_s_la=k,
                            design=ns.design, seed=ns.seed, noise=not ns.no_noise, record=True,
                            bag=out / "bags" / label, loop=ns.loop)
        (out / "bags").mkdir(exist_ok=True)
        results.append(run_trial(opts, out / "logs" / label, namespace=ns.namespace,
                                 domain_id=ns.domain_id, startup_timeout=ns.startup_timeout,
                                 quiet=ns.quiet))
    print("== exo4 demo: analysis (exo4-analyze)", file=sys.stderr, flush=True)
    reference = results[0].bag
    assert reference is not None
    analysis_dir = out / "analysis"
    cmd = console_script("exo4-analyze") + [str(r.bag) for r in results] + [
        "--reference", str(reference), "--out", str(analysis_dir)]
    raise_if_stopped()
    proc = subprocess.run(cmd, capture_output=True, text=True, stdin=subprocess.DEVNULL)
    raise_if_stopped()
    (out / "analysis.log").write_text("$ " + shlex.join(cmd) + "\n" + proc.stdout + proc.stderr)
    wall = time.monotonic() - wall0
    summary = {"wall_time": wall, "runs": [r.as_dict() for r in results],
               "analysis": {"command": cmd, "returncode": proc.returncode,
                            "out": str(analysis_dir)}}
    (out / "demo.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(proc.stdout, end="")
    if proc.returncode != 0:
        print(proc.stderr, end="", file=sys.stderr)
        raise BringupError(f"exo4-analyze failed ({proc.returncode}); see {out / 'analysis.log'}")
    print(f"\nexo4 demo done in {wall:.0f} s wall; lockstep real-time factors "
          + ", ".join(f"{r.label} {r.real_time_factor:.3f}" for r in results)
          + f"\nresults: {out} (bags/, analysis/, logs/, demo.json)")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `exo4-bringup`."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] not in ("run", "demo", "-h", "--help"):
        args = ["run"] + args
    ns = build_parser().parse_args(args)
    enable_stack_dump()   # `kill -USR1 <pid>`: its stacks (exo4_description.ros.stacks)
    try:
        # SIGINT and SIGTERM only count; the graph's waits raise KeyboardInterrupt on the
        # count (ros.signals: rclpy loses a KeyboardInterrupt raised in spin_once).
        with StopSignals():
            return _cmd_demo(ns) if ns.command == "demo" else _cmd_run(ns)
    except KeyboardInterrupt:
        print("exo4-bringup: interrupted; the graph was stopped", file=sys.stderr)
        return 130
    except Exo4Error as exc:
        print(f"exo4-bringup: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
