"""Raw Python UDP ping-pong on localhost, no ROS: the transport floor below rclpy.

    python bench/udp_pingpong.py --role echo --port P
    python bench/udp_pingpong.py --role probe --port P --out run.npz --duration 10

The probe sends a datagram of the size of a CDR JointState with 4 names and 8 doubles
(160 bytes) every period on an absolute CLOCK_MONOTONIC schedule (select() with the
time to the next deadline, so replies are taken while waiting), the echo sends each
datagram straight back.  The probe writes the timing plant's .npz format, so
latency_stats treats both alike.  The echo exits after `--idle` s without traffic.
"""

from __future__ import annotations

import argparse
import select
import socket
import struct
import sys
import time

import numpy as np

__all__ = ["main"]

_PAYLOAD = 160


def _echo(args: argparse.Namespace) -> int:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", args.port))
    sock.settimeout(args.idle)
    print("ECHO_READY", flush=True)
    try:
        while True:
            try:
                data, addr = sock.recvfrom(2048)
            except TimeoutError:
                return 0
            sock.sendto(data, addr)
    except KeyboardInterrupt:
        return 0
    finally:
        sock.close()


def _probe(args: argparse.Namespace) -> int:
    period = int(round(1e9 / args.rate))
    n_warm = int(args.warmup * args.rate)
    n = n_warm + int(args.duration * args.rate)
    send = np.zeros(n, dtype=np.int64)
    arrival = np.zeros(n, dtype=np.int64)
    answers = np.zeros(n, dtype=np.int16)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.connect(("127.0.0.1", args.port))
    sock.setblocking(False)
    pad = bytes(_PAYLOAD - 8)
    t0 = time.monotonic_ns() + period
    print(f"MEASURE_START {n_warm} {t0 + n_warm * period}", flush=True)

    def drain(until_ns: int) -> None:
        while True:
            wait = (until_ns - time.monotonic_ns()) / 1e9
            ready, _, _ = select.select([sock], [], [], max(wait, 0.0))
            if ready:
                try:
                    data = sock.recv(2048)
                except (BlockingIOError, ConnectionRefusedError):
                    continue
                t = time.monotonic_ns()
                (k,) = struct.unpack_from("<q", data)
                if 0 <= k < n:
                    if answers[k] == 0:
                        arrival[k] = t
                    answers[k] += 1
            elif wait <= 0:
                return

    for k in range(n):
        drain(t0 + k * period)
        send[k] = time.monotonic_ns()
        try:
            sock.send(struct.pack("<q", k) + pad)
        except ConnectionRefusedError:
            pass
    drain(time.monotonic_ns() + int(args.grace * 1e9))
    print(f"MEASURE_END {n} {time.monotonic_ns()}", flush=True)
    sl = slice(n_warm, n)
    np.savez(args.out, k0=np.int64(n_warm), period_ns=np.int64(period), epoch_ns=np.int64(0),
             send_ns=send[sl], arrival_ns=arrival[sl], answers=answers[sl],
             nonzero=np.ones(n - n_warm, dtype=bool),
             enabled_at_arrival=np.ones(n - n_warm, dtype=bool),
             enable_events=np.zeros((0, 2), dtype=np.int64), unmatched=np.int64(0),
             rearms=np.int64(0), status=np.int64(0), measured=np.bool_(True),
             cpu_s=np.float64(time.process_time()), samples_sent=np.int64(n))
    sock.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="udp_pingpong", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--role", choices=("probe", "echo"), required=True)
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--out", help="probe: .npz to write")
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--warmup", type=float, default=1.0)
    p.add_argument("--grace", type=float, default=0.05)
    p.add_argument("--rate", type=float, default=1000.0)
    p.add_argument("--idle", type=float, default=30.0, help="echo: exit after idle s")
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    if args.role == "probe" and not args.out:
        p.error("--out is required for the probe")
    return _echo(args) if args.role == "echo" else _probe(args)


if __name__ == "__main__":
    sys.exit(main())
