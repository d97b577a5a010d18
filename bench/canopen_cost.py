"""Benchmark: the canopen backend's own cost per sample, on python-can's virtual bus.

    .venv/bin/python bench/canopen_cost.py [--samples 5000] [--quick] [--out DIR]

The backend (exo4_drivers.canopen, mode `external`) runs against the simulated rig
(exo4_sim.can_rig: 4 CiA 402 drives + the CiA 401 module around the plant, enabled,
a slow i_r).  Per sample it times, with perf_counter_ns and thread_time_ns:

  loop   read() + write() + cycle() on the calling thread: decode handed over, RPDO
         packing and sending (4 frames), SYNC + master heartbeat;
  rx     the receive thread's handling of the sample's 6 TPDOs (python-canopen's
         dispatch into the backend's callback, length check, decode of the complete set),
         summed per sample;
  total  loop + rx.

`loop_no_transport` repeats the loop calls with bus.send a no-op and the last sample
handed over again: the backend's own Python alone.

The virtual bus's send (python-can deep-copies each frame into every other bus's queue,
~30 us here) is timed apart: `*_without_send` is the backend's cost with the transport's
send taken out (on SocketCAN a send is one write() system call).

`--free-running SECONDS` also runs the backend's own SYNC thread at t_s (the rig's mode)
with an on_sample that answers at once on the receive thread, and reports the SYNC
period's deviation from t_s (jitter) and the time from SYNC n to sample n complete
(TPDOs in), in us, and how many windows closed with a TPDO missing.

Not included: python-can's own receive thread wake-ups and the virtual bus's queues (on
SocketCAN the kernel's), and the simulated devices (another thread).  Figures in us:
median, p90, p99, max.
"""

from __future__ import annotations

import argparse
import gc
import sys
import time
from typing import Any

import numpy as np
from latency_stats import distribution
from results import machine_state, new_run_dir, write_json

__all__ = ["main"]


def _wait(pred: Any, what: str) -> None:
    end = time.monotonic() + 20.0
    while not pred():
        if time.monotonic() > end:
            raise RuntimeError(f"timed out waiting for {what}")
        time.sleep(0.0001)


def _rig(mode: str) -> tuple[Any, Any, Any]:
    """(rig.yaml, simulated CAN rig, backend in `mode`) on fresh virtual buses."""
    from exo4_description.model import ExoModel
    from exo4_drivers.canopen import CanopenBackend, load_canopen_config
    from exo4_sim.can_rig.compose import sim_rig_for, virtual_config
    from exo4_sim.plant import Plant
    from exo4_sim.plant_node import make_trial

    from exo4_description.config import load_rig
    rig = load_rig()
    names = tuple(rig.joints.name)
    cfg = virtual_config(load_canopen_config(joint_names=names))
    plant = Plant(rig, trial=make_trial("kuka", model=ExoModel(rig)), drive_enabled=False)
    sim = sim_rig_for(cfg, plant)
    be = CanopenBackend(cfg, t_s=rig.t_s, joint_names=names, mode=mode, log=lambda s: None)
    return rig, sim, be


def run(samples: int) -> dict[str, Any]:
    rig, sim, be = _rig("external")
    rx_ns: list[int] = []
    inner = be._on_tpdo

    def timed(cob_id: int, data: bytearray, ts: float) -> None:
        t0 = time.thread_time_ns()
        inner(cob_id, data, ts)
        rx_ns.append(time.thread_time_ns() - t0)
    for net in be._networks.values():
        for cob, cbs in net.subscribers.items():
            net.subscribers[cob] = [timed if cb == inner else cb for cb in cbs]
    send_ns = [0]

    def timed_send(send: Any) -> Any:
        def run(msg: Any, timeout: float | None = None) -> None:
            t0 = time.thread_time_ns()
            send(msg, timeout)
            send_ns[0] += time.thread_time_ns() - t0
        return run
    for net in be._networks.values():
        net.bus.send = timed_send(net.bus.send)
    be.start(lambda: None)

    def fence() -> None:
        n = be._n
        _wait(lambda: sim.handled >= n + 1, "the simulated rig")
        _wait(lambda: be.rx_frames >= sim.sent, "the master's receive thread")
    fence()
    be.enable()
    loop_wall, loop_cpu, rx_per, sends = [], [], [], []
    i_r = np.zeros(4)
    for k in range(samples + 20):
        rx_ns.clear()
        fence()
        rx_sum = sum(rx_ns)
        gc.disable()
        send_ns[0] = 0
        t0w, t0c = time.perf_counter_ns(), time.thread_time_ns()
        s = be.read()
        i_r[:] = 0.2 * np.sin(1e-3 * k)
        be.write(i_r, s.stamp_ns if s is not None else be._n * be._t_s_ns)
        be.cycle()
        t1c, t1w = time.thread_time_ns(), time.perf_counter_ns()
        gc.enable()
        if k >= 20:                       # the enable sequence and warm-up
            loop_wall.append(t1w - t0w)
            loop_cpu.append(t1c - t0c)
            rx_per.append(rx_sum)
            sends.append(send_ns[0])
    states = be.drive_states
    # The same calls with the transport taken out (bus.send a no-op, the last sample
    # handed over again): the backend's own Python, without the virtual bus's copies and
    # the thread wake-ups they cause.
    for net in be._networks.values():
        net.bus.send = lambda msg, timeout=None: None
    bare = []
    for _ in range(samples):
        with be._lock:
            be._complete_n = be._n
            be._ready = [be._last] if be._last is not None else []
        gc.disable()
        t0c = time.thread_time_ns()
        s = be.read()
        be.write(i_r, s.stamp_ns if s is not None else 0)
        be.cycle()
        bare.append(time.thread_time_ns() - t0c)
        gc.enable()
    be.close()
    sim.close()
    us = 1e-3
    loop_c = np.array(loop_cpu) * us
    rx = np.array(rx_per) * us
    sent = np.array(sends) * us
    return {"loop_cpu_no_transport_us": distribution(np.array(bare) * us),
            "virtual_send_cpu_us": distribution(sent),
            "loop_cpu_without_send_us": distribution(loop_c - sent),
            "total_cpu_without_send_us": distribution(loop_c - sent + rx),
            "samples": samples, "drive_states": states,
            "loop_wall_us": distribution(np.array(loop_wall) * us),
            "loop_cpu_us": distribution(loop_c), "rx_cpu_us": distribution(rx),
            "total_cpu_us": distribution(loop_c + rx), "machine": machine_state()}


def free_running(seconds: float) -> dict[str, Any]:
    rig, sim, be = _rig("free_running")
    sync_ns: list[int] = []
    done_ns: list[tuple[int, int]] = []
    inner_cycle = be.cycle

    def cycle() -> None:
        sync_ns.append(time.perf_counter_ns())
        inner_cycle()
    be.cycle = cycle  # type: ignore[method-assign]
    zero = np.zeros(4)

    def on_sample() -> None:
        s = be.read()
        if s is not None:
            done_ns.append((s.stamp_ns // be._t_s_ns, time.perf_counter_ns()))
            be.write(zero, s.stamp_ns)
    be.start(on_sample)
    be.enable()
    time.sleep(seconds)
    be.close()
    missing = be.missing_cycles
    late = be.late_cycles
    sim.close()
    s = np.array(sync_ns, dtype=np.int64)
    period = np.diff(s) * 1e-3
    lat = [(t - s[n]) * 1e-3 for n, t in done_ns if n < len(s)]
    return {"seconds": seconds, "cycles": int(s.size), "missing_cycles": missing,
            "late_cycles": late,
            "sync_period_deviation_us": distribution(np.abs(period - rig.t_s * 1e6)),
            "sync_to_sample_us": distribution(np.array(lat))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=5000)
    ap.add_argument("--quick", action="store_true", help="500 samples")
    ap.add_argument("--out", type=str, default=None)
    ap.add_argument("--free-running", type=float, default=0.0, metavar="SECONDS")
    ns = ap.parse_args(argv)
    res = run(500 if ns.quick else ns.samples)
    if ns.free_running > 0:
        res["free_running"] = fr = free_running(ns.free_running)
        print(f"free running {fr['cycles']} cycles, {fr['missing_cycles']} missing, "
              f"{fr['late_cycles']} late")
        for key in ("sync_period_deviation_us", "sync_to_sample_us"):
            d = fr[key]
            print(f"{key:26s} p50 {d['p50_us']:8.1f}  p90 {d['p90_us']:8.1f}  "
                  f"p99 {d['p99_us']:8.1f}  max {d['max_us']:8.1f}")
    for key in ("loop_wall_us", "loop_cpu_us", "loop_cpu_no_transport_us",
                "virtual_send_cpu_us",
                "loop_cpu_without_send_us", "rx_cpu_us", "total_cpu_us",
                "total_cpu_without_send_us"):
        d = res[key]
        print(f"{key:26s} p50 {d['p50_us']:8.1f}  p90 {d['p90_us']:8.1f}  "
              f"p99 {d['p99_us']:8.1f}  max {d['max_us']:8.1f}")
    out = new_run_dir("canopen_cost") if ns.out is None else __import__("pathlib").Path(ns.out)
    out.mkdir(parents=True, exist_ok=True)
    print("wrote", write_json(out / "canopen_cost.json", res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
