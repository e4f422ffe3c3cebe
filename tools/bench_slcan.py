#!/usr/bin/env python3
"""Benchmark receiving over slcan: wristctl's host bus against python-can's own.

The emulated CAN–USB adapter (``wristctl.sim.slcan``, a pseudo-terminal) sends bursts
of ODrive-sized frames (8 data bytes, ``--burst`` at a time, as a control cycle's
feedback arrives); the host takes each burst in with ``recv``, and the thread CPU time
of the receiving calls is divided by the frames received.  Both peers read the same
port in the same run, interleaved burst by burst: python-can's ``slcanBus.recv`` (its
receive as shipped: a pyserial ``read(1)`` per byte) and :class:`SlcanHostBus` (every
waiting byte in one read, the lines split by ``wristctl.canbus.slcan_lines``).  Each
burst is waited for until all its bytes are in the port, so neither peer waits inside
the measurement.  Every frame received is compared with the frame sent (identifier,
DLC, data): the error column counts mismatches and frames missing.

Prints a table (medians over ``--repeat`` rounds) and writes JSON.

Usage: ``python tools/bench_slcan.py [--bursts N] [--burst K] [--repeat R] [--out FILE]``
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import tempfile
import threading
import time
from pathlib import Path

import can

from wristctl.canbus.slcan_host import SlcanHostBus
from wristctl.canbus.slcan_lines import format_frame
from wristctl.sim.slcan import SlcanAdapter, SlcanPtyBus

PEERS = ("python-can slcanBus.recv", "wristctl SlcanHostBus.recv")


def _burst(wire: SlcanPtyBus, port, k: int, seq: int) -> list[can.Message]:
    """Send ``k`` frames from the drives' side; return when all their bytes wait."""
    sent = [can.Message(arbitration_id=0x009 + (seq + i) % 3 * 0x20,
                        data=bytes([(seq + i) % 256] * 8), is_extended_id=False)
            for i in range(k)]
    waiting = port.in_waiting + sum(len(format_frame(m)) + 1 for m in sent)
    for m in sent:
        wire.send(m)
    deadline = time.monotonic() + 2.0
    while port.in_waiting < waiting and time.monotonic() < deadline:
        time.sleep(0.0002)  # the terminal hands the bytes over asynchronously
    return sent


def _take(recv, sent: list[can.Message]) -> tuple[float, int]:
    """Thread CPU [s] of receiving ``len(sent)`` frames, and the frames wrong or missing."""
    t0 = time.thread_time()
    got = [recv() for _ in sent]
    cpu = time.thread_time() - t0
    bad = sum(g is None or (g.arbitration_id, g.dlc, bytes(g.data))
              != (s.arbitration_id, s.dlc, bytes(s.data)) for g, s in zip(got, sent))  # noqa: B905
    return cpu, bad


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bursts", type=int, default=200, help="bursts per round (default 200)")
    ap.add_argument("--burst", type=int, default=4, help="frames per burst (default 4)")
    ap.add_argument("--repeat", type=int, default=5, help="rounds (default 5)")
    ap.add_argument("--out", default="bench-results/slcan.json", help="JSON output file")
    args = ap.parse_args(argv)
    for name in ("bursts", "burst", "repeat"):
        if getattr(args, name) < 1:
            ap.error(f"--{name} must be at least 1, got {getattr(args, name)}")
    with tempfile.TemporaryDirectory() as d:
        wire = SlcanPtyBus(str(Path(d) / "ttyCAN"), SlcanAdapter())
        inner = can.Bus(interface="slcan", channel=wire.link, bitrate=1_000_000,
                        sleep_after_open=0)
        host = SlcanHostBus(inner, wire.link)
        stop = threading.Event()

        def serve() -> None:  # the adapter takes the host's commands (the open)
            while not stop.is_set():
                wire.recv(timeout=0.01)

        server = threading.Thread(target=serve, daemon=True)
        server.start()
        try:
            while not wire.adapter.is_open and not stop.wait(0.01):
                pass
            port = inner.serialPortOrig
            recvs = {PEERS[0]: lambda: inner.recv(timeout=1.0),
                     PEERS[1]: lambda: host.recv(timeout=1.0)}
            rounds: dict[str, list[float]] = {p: [] for p in PEERS}
            errors = dict.fromkeys(PEERS, 0)
            frames = dict.fromkeys(PEERS, 0)
            seq = 0
            for _ in range(args.repeat):
                cpu = dict.fromkeys(PEERS, 0.0)
                for _ in range(args.bursts):
                    for peer in PEERS:  # interleaved: the same machine state for both
                        sent = _burst(wire, port, args.burst, seq)
                        seq += args.burst
                        c, bad = _take(recvs[peer], sent)
                        cpu[peer] += c
                        errors[peer] += bad
                        frames[peer] += len(sent)
                for peer in PEERS:
                    rounds[peer].append(cpu[peer] / (args.bursts * args.burst))
        finally:
            stop.set()
            server.join(timeout=5.0)
            host.shutdown()
            wire.shutdown()
    med = {p: statistics.median(rounds[p]) for p in PEERS}
    print(f"slcan receive, {args.burst}-frame bursts, {args.bursts} bursts x {args.repeat} "
          f"rounds; {platform.machine()}, Python {platform.python_version()}, python-can "
          f"{can.__version__}")
    print(f"{'peer':30s} {'CPU us/frame (median)':>22s} {'min':>7s} {'max':>7s} "
          f"{'frames':>7s} {'wrong or missing':>17s}")
    for p in PEERS:
        print(f"{p:30s} {med[p] * 1e6:22.1f} {min(rounds[p]) * 1e6:7.1f} "
              f"{max(rounds[p]) * 1e6:7.1f} {frames[p]:7d} {errors[p]:17d}")
    ratio = med[PEERS[0]] / med[PEERS[1]]
    print(f"python-can / wristctl: {ratio:.1f}x")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "burst": args.burst, "bursts": args.bursts, "repeat": args.repeat,
        "python_can": can.__version__,
        "peers": {p: {"median_us_per_frame": med[p] * 1e6,
                      "rounds_us_per_frame": [r * 1e6 for r in rounds[p]],
                      "frames": frames[p], "wrong_or_missing": errors[p]} for p in PEERS},
        "ratio": ratio,
    }, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {out}")
    return 0 if not any(errors.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
