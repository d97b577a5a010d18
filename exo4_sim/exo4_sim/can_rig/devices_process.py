"""can_devices: the simulated CiA 402 drives and CiA 401 module alone, in their own process.

drive_io (backend canopen, free-running SYNC) runs as another process and reaches them
over exo4_udp buses (udp_bus): both read the same canopen.yaml, whose channels are
drive_io's ends; the devices open the peer ends.  The devices' time is the SYNC count
times t_s, as in the in-process rig; when no SYNC comes for more than one period of grace
(the host died, stopped or hung), it advances one t_s per period of the wall clock, so
the drives' own RPDO deadline (0x1400:05) and consumer heartbeat (0x1016) fire as a real
drive's would.  No ROS: it prints one line per change of the drives' states and one per
drive that stops on its own, counted in device periods (the layer-3 test reads them).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import replace
from types import FrameType
from typing import TextIO

from exo4_description.errors import Exo4Error
from exo4_description.model import ExoModel
from exo4_drivers.canopen import load_canopen_config

from exo4_description.config import load_rig

from ..errors import SimError
from ..plant import DEFAULT_SUBSTEPS, Plant
from ..plant_node import TRIALS, make_trial
from .compose import sim_rig_for
from .devices import SimRig
from .udp_bus import INTERFACE

__all__ = ["WallClock", "main"]

PROG = "can_devices"


class WallClock:
    """Advances the rig's device time on the wall clock while no SYNC comes (module doc).

    `poll()` runs on the rig's worker thread (SimRig.call), after every frame received.
    """

    def __init__(self, rig: SimRig, *, out: TextIO = sys.stdout) -> None:
        self.rig = rig
        self._out = out
        self._seen = 0              # rig.syncs at the last poll
        self._idled = 0             # periods advanced since the newest SYNC
        self._states: tuple[str, ...] = ()
        self._reported = [0] * len(rig.drives)
        self._torque_on = False

    def poll(self) -> None:
        rig = self.rig
        if rig.syncs == 0:
            return                  # not started: no time passes before the first SYNC
        if rig.syncs != self._seen:
            self._seen, self._idled = rig.syncs, 0
        # The SYNC after the newest one is due one t_s after it; one more t_s of grace.
        due = int((time.monotonic() - rig.sync_wall) / rig.t_s) - 1
        while self._idled < due:
            rig.advance(rig.t_s)
            self._idled += 1
        self._report()

    def _say(self, line: str) -> None:
        print(f"{PROG}: {line}", file=self._out, flush=True)

    def _report(self) -> None:
        rig = self.rig
        n = rig.syncs - 1           # SYNC index of the newest SYNC
        states = tuple(d.state for d in rig.drives)
        if states != self._states:
            self._states = states
            self._say(f"SYNC {n}: drives {', '.join(states)}")
        torque = all(d.enabled and d.target_raw != 0 for d in rig.drives)
        if torque and not self._torque_on:
            self._say(f"SYNC {n}: every drive OPERATION ENABLED with a target torque "
                      f"{[d.target_raw for d in rig.drives]} per mille")
        self._torque_on = torque
        for i, d in enumerate(rig.drives):
            for r in d.reactions[self._reported[i]:]:
                after_rpdo = round((r.t - r.last_rpdo_t) / rig.t_s)
                after_sync = round((r.t - r.last_sync_t) / rig.t_s)
                self._say(f"drive {d.id}: {r.why}: {r.was} -> {r.state}, "
                          f"EMCY 0x{r.emcy:04X}; off {after_rpdo} periods after its last "
                          f"RPDO, {after_sync} after the last SYNC ({n})")
            self._reported[i] = len(d.reactions)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("--canopen-config", required=True,
                   help="drive_io's canopen.yaml with every bus on interface "
                        f"{INTERFACE} (its channels are drive_io's ends)")
    p.add_argument("--t-s", type=float, default=None,
                   help="control period [s], drive_io's t_s (default rig.yaml control.t_s)")
    p.add_argument("--trial", default="kuka", choices=TRIALS, help="the plant's trial")
    return p


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of `can_devices` (--help)."""
    opts = _parser().parse_args(args)
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        rig_cfg = load_rig()
        t_s = rig_cfg.t_s if opts.t_s is None else opts.t_s
        ratio = round(t_s / rig_cfg.t_s)
        if not (0 < t_s < 0.1) or abs(ratio * rig_cfg.t_s - t_s) > 1e-12:
            raise SimError(f"--t-s {t_s!r}: expected a multiple of rig.yaml control.t_s = "
                            f"{rig_cfg.t_s:g} s below 0.1 s")
        rig_cfg = replace(rig_cfg, t_s=t_s)
        cfg = load_canopen_config(opts.canopen_config, joint_names=tuple(rig_cfg.joints.name))
        if any(b.interface != INTERFACE for b in cfg.buses):
            raise SimError(f"{cfg.path}: every bus must be on interface {INTERFACE}, got "
                            f"{[b.interface for b in cfg.buses]}")
        # DEFAULT_SUBSTEPS a period whatever t_s: at 10 ms, h = 2.5 ms, coarser than the
        # rig's 0.25 ms but stable, and the step leaves time for the TPDO window (40
        # sub-steps took 6.6 ms of a 10 ms period).  This process tests the bus, not the arm.
        plant = Plant(rig_cfg, trial=make_trial(opts.trial, model=ExoModel(rig_cfg)),
                      drive_enabled=False, substeps=DEFAULT_SUBSTEPS)
        rig = sim_rig_for(cfg, plant)
    except (Exo4Error, OSError) as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - e.g. python-can's errors: one line
        print(f"{PROG}: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    clock = WallClock(rig)
    print(f"{PROG}: up: t_s {t_s:g} s, buses "
          f"{', '.join(f'{b.name} {b.channel}' for b in cfg.buses)} (drive_io's ends)",
          flush=True)
    try:
        while not stop.wait(t_s / 2):
            rig.call(clock.poll)
    finally:
        rig.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
