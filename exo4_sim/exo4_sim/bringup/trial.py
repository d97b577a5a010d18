"""One trial from start to trial/done: `run_trial` and its `TrialResult`."""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from exo4_description.topics import DEFAULT_NAMESPACE

from .graph import SimGraph
from .spec import BringupError, Launcher, TrialOptions, default_launcher, sim_graph

__all__ = ["TrialResult", "run_trial"]


@dataclass
class TrialResult:
    """What one run measured."""

    label: str
    sim_time: float          # s plant time at the end
    wall_time: float         # s from the first sample to trial/done
    real_time_factor: float  # plant time / wall time (the plant's own measurement)
    samples: int             # samples the plant published
    steps: int
    timeouts: int            # lockstep timeouts (0 in a healthy graph)
    bag: Path | None
    run_dir: Path
    startup_time: float      # s wall from the first process to the first sample
    exit_codes: dict[str, int | None] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"label": self.label, "sim_time": self.sim_time, "wall_time": self.wall_time,
                "real_time_factor": self.real_time_factor, "samples": self.samples,
                "steps": self.steps, "timeouts": self.timeouts,
                "bag": None if self.bag is None else str(self.bag),
                "run_dir": str(self.run_dir), "startup_time": self.startup_time,
                "exit_codes": self.exit_codes}



def _progress_printer(label: str, stream: Any) -> Callable[[dict[str, str]], None]:
    def show(status: dict[str, str]) -> None:
        t = float(status.get("sim_time", "0") or 0)
        dur = float(status.get("duration", "nan") or math.nan)
        rtf = float(status.get("real_time_factor", "0") or 0)
        eta = (dur - t) / rtf if rtf > 0 and math.isfinite(dur) else math.nan
        eta_text = f", ETA {eta:.0f} s" if math.isfinite(eta) else ""
        print(f"[{label}] t = {t:7.2f} / {dur:.2f} s, real-time factor {rtf:.2f}{eta_text}",
              file=stream, flush=True)
    return show


def run_trial(opts: TrialOptions, run_dir: Path, *, namespace: str = DEFAULT_NAMESPACE,
              domain_id: int | None = None, launcher: Launcher = default_launcher,
              startup_timeout: float = 90.0, quiet: bool = False,
              stream: Any = None) -> TrialResult:
    """Start the graph of `opts`, run the trial to its end, stop the graph."""
    stream = sys.stderr if stream is None else stream
    say: Callable[[str], None] = (lambda text: None) if quiet else (
        lambda text: print(f"[{opts.label}] {text}", file=stream, flush=True))
    graph = SimGraph(sim_graph(opts), run_dir=run_dir, namespace=namespace,
                     domain_id=domain_id, launcher=launcher)
    codes: dict[str, int | None] = {}
    try:
        graph.start()
        say(f"started {len(graph.nodes)} processes on ROS domain {graph.domain_id} "
            f"(namespace {graph.namespace}); logs in {run_dir}")
        graph.wait_connected(startup_timeout)
        graph.start_plant(20.0)
        graph.wait_outputs(30.0)
        say(f"graph up ({graph.t_started - graph.t_launch:.1f} s): every node's first output "
            f"seen; {opts.mode}")
        graph.wait_done(progress=None if quiet else _progress_printer(opts.label, stream))
        status = graph.plant_status()
        behind = graph.wait_recorded(int(status["samples_published"]), 120.0)
        if behind:
            say(f"the recorder is still {behind} hw/joint_raw messages short of the "
                f"{status['samples_published']} samples after 120 s; stopping it anyway")
    finally:
        codes = graph.stop()
    bad = {k: v for k, v in codes.items() if v != 0}
    if bad:
        logs = "\n".join(f"--- {k} ({graph.children[k].log_path}):\n{graph.children[k].tail()}"
                         for k in bad)
        raise BringupError(f"node(s) exited with an error status {bad}\n{logs}")
    result = TrialResult(
        label=opts.label, sim_time=float(status["sim_time"]),
        wall_time=graph.t_done - graph.t_started,
        real_time_factor=float(status["real_time_factor"]),
        samples=int(status["samples_published"]), steps=int(status["steps"]),
        timeouts=int(status["timeouts"]), bag=opts.bag if opts.record else None,
        run_dir=run_dir, startup_time=graph.t_started - graph.t_launch, exit_codes=codes)
    say(f"done: {result.sim_time:.2f} s plant time in {result.wall_time:.1f} s wall "
        f"(real-time factor {result.real_time_factor:.3f}), {result.samples} samples, "
        f"{result.timeouts} lockstep timeouts" + (f"; bag {result.bag}" if result.bag else ""))
    (run_dir / "result.json").write_text(json.dumps(result.as_dict(), indent=2) + "\n")
    return result
