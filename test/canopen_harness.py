"""A CanopenBackend on python-can's virtual bus with the simulated rig, cycle by cycle.

The backend runs in `external` mode: the harness closes each window itself
(`period()`), after a fence that waits until the simulated devices have handled the
SYNC and the master has received every frame they sent.  Nothing depends on wall-clock
timing; waits only end hung tests.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import can
import numpy as np
from exo4_description.model import ExoModel
from exo4_description.ros.testing import wait_for as ros_wait_for
from exo4_drivers.canopen import CanopenBackend, load_canopen_config
from exo4_drivers.canopen.config import CanopenConfig
from exo4_sim.can_rig.compose import sim_rig_for, virtual_config
from exo4_sim.plant import Plant
from exo4_sim.plant_node import make_trial
from testkit.rig import RIG

NAMES = tuple(RIG.joints.name)
WAIT = 20.0     # s, only ends a hung test


def wait_for(pred: Callable[[], bool], what: str, timeout: float = WAIT) -> None:
    """exo4_description.ros.testing.wait_for, polled every 0.2 ms: the fence of every
    simulated period waits here (WaitTimeoutError is an AssertionError)."""
    ros_wait_for(pred, timeout, what, poll=0.0002)


class Sniffer:
    """Records every frame on the given virtual channels."""

    def __init__(self, cfg: CanopenConfig) -> None:
        self.frames: list[can.Message] = []
        self._buses = [can.Bus(interface="virtual", channel=b.channel) for b in cfg.buses]
        self._notifier = can.Notifier(self._buses, [self.frames.append], 0.05)

    def ids(self) -> set[int]:
        return {m.arbitration_id for m in self.frames if not m.is_error_frame}

    def close(self) -> None:
        self._notifier.stop(0.5)
        for b in self._buses:
            b.shutdown()


def base_config(**timing: float) -> CanopenConfig:
    """canopen.yaml on fresh virtual buses (virtual_config raises the SDO and boot-up
    timeouts for the in-process devices; a test may set them)."""
    cfg = virtual_config(load_canopen_config(joint_names=NAMES))
    return replace(cfg, timing=replace(cfg.timing, **timing)) if timing else cfg


class Harness:
    """Simulated rig + backend; `period()` runs one control period."""

    def __init__(self, *, cfg: CanopenConfig | None = None, never_boot: Sequence[int] = (),
                 fault_at_start: Sequence[int] = (), before_boot: Callable[[Any], None] |
                 None = None, noise: bool = False) -> None:
        self.cfg = cfg if cfg is not None else base_config()
        trial = make_trial("kuka", model=ExoModel(RIG))
        self.plant = Plant(RIG, trial=trial, drive_enabled=False, noise=noise)
        self.sim = sim_rig_for(self.cfg, self.plant, never_boot=never_boot,
                               fault_at_start=fault_at_start)
        self.sniffer = Sniffer(self.cfg)
        if before_boot is not None:
            before_boot(self.sim)
        self.log: list[str] = []
        self.samples: list[Any] = []
        self.be: CanopenBackend | None = None
        self.be = CanopenBackend(self.cfg, t_s=RIG.t_s, joint_names=NAMES, mode="external",
                                 log=self.log.append)
        self.be.start(lambda: None)
        self.fence()

    @property
    def backend(self) -> CanopenBackend:
        assert self.be is not None
        return self.be

    def fence(self) -> None:
        be, sim = self.backend, self.sim
        n = be._n
        wait_for(lambda: sim.handled >= n + 1, f"the simulated rig to handle SYNC {n}")
        wait_for(lambda: be.rx_frames >= sim.sent, "the master to receive the rig's frames")

    def period(self, i_r: np.ndarray | None = None) -> Any:
        """Read sample n, answer it, close window n and send SYNC n+1; the sample."""
        be = self.backend
        s = be.read()
        self.samples.append(s)
        while (more := be.read()) is not None:     # a repeated sample, then the new one
            s = more
            self.samples.append(s)
        stamp = s.stamp_ns if s is not None else be._n * be._t_s_ns
        be.write(np.zeros(4) if i_r is None else i_r, stamp)
        be.cycle()
        self.fence()
        return s

    def sim_call(self, fn: Callable[[], None]) -> None:
        self.sim.call(fn)
        wait_for(lambda: self.backend.rx_frames >= self.sim.sent,
                 "the master to receive the rig's frames")

    def enable(self, limit: int = 10) -> int:
        """enable() and run periods until every drive is OPERATION ENABLED; periods used."""
        self.backend.enable()
        for k in range(1, limit + 1):
            self.period()
            if all(d.enabled for d in self.sim.drives):
                return k
        raise AssertionError(f"drives not enabled after {limit} periods: "
                             f"{[d.state for d in self.sim.drives]}")

    def safe(self) -> bool:
        """Every simulated drive's output is off and the plant's amplifiers disabled."""
        return not any(d.enabled for d in self.sim.drives) and not self.plant.drive_enabled

    def periods_to_safe(self, limit: int = 1000,
                        on_fault: Callable[[Any], None] | None = None) -> int:
        """Periods until safe(); on_fault(trip) is called when fault() reports one."""
        for k in range(0, limit + 1):
            if self.safe():
                return k
            trip = self.backend.fault()
            if trip is not None and on_fault is not None:
                on_fault(trip)
            self.period()
        raise AssertionError(f"not safe after {limit} periods: "
                             f"{[d.state for d in self.sim.drives]}")

    def close(self) -> None:
        if self.be is not None:
            self.be.close()
        self.sim.close()
        self.sniffer.close()
