#!/usr/bin/env python3
"""Benchmark the loop across processes: the virtual wrist in its own process.

For each loop rate (500 Hz and 1 kHz by default) the scene (``square``) runs in real
time in three set-ups, side by side in one run:

1. **in process**: the baseline, the virtual wrist served by a thread of the
   controller's process (``run_scene(realtime=True)``);
2. **udp_multicast**: ``wristctl sim`` and ``wristctl run`` as two processes on
   python-can's ``udp_multicast`` inside a private network namespace (``unshare``;
   nothing leaves the host), normal scheduling;
3. **udp_multicast, SCHED_FIFO**: the same under ``chrt -f`` (wrist 20, controller
   30), where permitted (root outside a user namespace);
4. **slcan**: the drives behind the emulated CAN–USB adapter (``wristctl sim
   --slcan``, a pseudo-terminal), python-can's ``slcan`` interface in the controller;
   no namespace needed; then the same under SCHED_FIFO where permitted (the wrist
   ``chrt -f 20``, the controller ``--rt-priority 30``).

Reported per run: tick lateness and compute p50/p99/max [µs], overruns, the longest
run of consecutive misses, command success rate, faults, tracking error, and the
machine's load average before and after (the build machine is shared: read the
numbers with it).  Prints a table and writes JSON.

Usage: ``python tools/bench_hil.py [--scene square] [--rates 500 1000] [--out FILE]
[--setups baseline udp_multicast slcan] [--no-fifo]``
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

US = 1e6
# The sim serves the virtual ODrive's endpoint table, which wristctl refuses on a bus
# unless told to run without the drive watchdog (docs/drive-safety.md).
NO_DRIVE_WATCHDOG = "--no-drive-watchdog"
SETUPS = ("baseline", "udp_multicast", "slcan")
GROUP = "239.74.163.200"
POSE = "127.0.0.1:5200"


def _row(setup: str, rate: float, summary: dict, load_before: float, load_after: float) -> dict:
    tr = summary.get("tracking_error_deg") or {}
    return {
        "setup": setup, "rate_hz": rate, "duration_s": summary["duration_s"],
        "lateness_s": summary["lateness_s"], "tick_compute_s": summary["tick_compute_s"],
        "overruns": summary["overruns"], "ticks": summary["ticks"],
        "max_consecutive_overruns": summary["max_consecutive_overruns"],
        "command_success_rate": summary["command_success_rate"],
        "faults": [f["detail"] for f in summary["faults"]],
        "tracking_rms_deg": tr.get("rms"), "tracking_max_at_dwell_deg": tr.get("max_at_dwell"),
        "load_before": load_before, "load_after": load_after,
    }


def _inner(scene: str, rates: list[float], fifo: bool) -> list[dict]:
    """Inside the namespace: every rate with the wrist in its own process."""
    from wristctl.sim.process import SimProcess

    sim_prefix = ["chrt", "-f", "20"] if fifo else []
    run_prefix = ["chrt", "-f", "30"] if fifo else []
    bus = ["--interface", "udp_multicast", "--channel", GROUP]
    rows = []
    for rate in rates:
        before = os.getloadavg()[0]
        with SimProcess([*bus, "--pose-udp", POSE], prefix=sim_prefix) as sim:
            proc = subprocess.run([*run_prefix, sys.executable, "-m", "wristctl", "run", scene,
                                   *bus, "--pose-udp", POSE, "--rate", str(rate), "--json",
                                   NO_DRIVE_WATCHDOG],
                                  capture_output=True, text=True, timeout=300)
            sim.stop()
        if proc.returncode not in (0, 1):
            raise RuntimeError(f"wristctl run failed ({proc.returncode}): {proc.stderr[-2000:]}")
        setup = "udp_multicast, SCHED_FIFO" if fifo else "udp_multicast"
        rows.append(_row(setup, rate, json.loads(proc.stdout), before, os.getloadavg()[0]))
    return rows


def _slcan(scene: str, rates: list[float], fifo: bool) -> list[dict]:
    """Every rate with the wrist behind the emulated slcan adapter (no namespace)."""
    from wristctl.sim.process import SimProcess

    link = str(Path(tempfile.gettempdir()) / f"wristctl-bench-slcan-{os.getpid()}")
    # python-can's slcan waits 2 s after opening a port for a real adapter to boot
    env = dict(os.environ, CAN_CONFIG=json.dumps({"sleep_after_open": 0}))
    rows = []
    for rate in rates:
        before = os.getloadavg()[0]
        with SimProcess(["--slcan", link, "--pose-udp", POSE],
                        prefix=["chrt", "-f", "20"] if fifo else ()) as sim:
            proc = subprocess.run([sys.executable, "-m", "wristctl", "run", scene,
                                   "--interface", "slcan", "--channel", link, "--pose-udp",
                                   POSE, "--rate", str(rate), "--json", NO_DRIVE_WATCHDOG,
                                   *(["--rt-priority", "30"] if fifo else [])],
                                  capture_output=True, text=True, timeout=300, env=env)
            log = sim.stop()
        if proc.returncode not in (0, 1):
            raise RuntimeError(f"wristctl run failed ({proc.returncode}): {proc.stderr[-2000:]}")
        row = _row("slcan (pty), SCHED_FIFO" if fifo else "slcan (pty)", rate,
                   json.loads(proc.stdout), before, os.getloadavg()[0])
        adapter = [line for line in log.splitlines() if "slcan adapter:" in line]
        row["adapter"] = adapter[-1].split("slcan adapter: ", 1)[-1] if adapter else None
        rows.append(row)
    return rows


def _cross_process(prefix: list[str], scene: str, rates: list[float],
                   fifo: bool) -> list[dict]:
    from wristctl.sim.process import NETNS_SETUP

    me = [sys.executable, str(Path(__file__).resolve()), "--inner", "--scene", scene,
          "--rates", *map(str, rates)] + (["--fifo"] if fifo else [])
    inner = " ".join(f"'{a}'" for a in me)
    proc = subprocess.run([*prefix, "sh", "-c", f"{NETNS_SETUP} && exec {inner}"],
                          capture_output=True, text=True, timeout=900)
    if proc.returncode != 0:
        raise RuntimeError(f"cross-process runs failed: {proc.stderr[-3000:]}")
    return json.loads(proc.stdout)


def _fifo_permitted(prefix: list[str]) -> bool:
    if shutil.which("chrt") is None:
        return False
    return subprocess.run([*prefix, "chrt", "-f", "1", "true"],
                          capture_output=True, timeout=30).returncode == 0


def _print(rows: list[dict]) -> None:
    print(f"{'setup':27s} {'rate':>5s} {'late p50':>8s} {'p99':>7s} {'max':>7s} "
          f"{'compute p50':>11s} {'p99':>6s} {'max':>6s} {'overruns':>14s} {'run':>4s} "
          f"{'success':>8s} {'dwell err °':>11s} {'load':>9s}  faults")
    for r in rows:
        la, tc = r["lateness_s"], r["tick_compute_s"]
        dwell = r["tracking_max_at_dwell_deg"]
        print(f"{r['setup']:27s} {r['rate_hz']:5.0f} {la['p50'] * US:8.0f} {la['p99'] * US:7.0f} "
              f"{la['max'] * US:7.0f} {tc['p50'] * US:11.0f} {tc['p99'] * US:6.0f} "
              f"{tc['max'] * US:6.0f} {r['overruns']:6d} of {r['ticks']:5d} "
              f"{r['max_consecutive_overruns']:4d} {r['command_success_rate'] * 100:7.2f}% "
              f"{'-' if dwell is None else f'{dwell:.4f}':>11s} "
              f"{r['load_before']:4.2f}>{r['load_after']:4.2f}  {'; '.join(r['faults']) or '-'}")
        if r.get("adapter"):
            print(f"{'':27s} adapter: {r['adapter']}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="square", help="scene to run (default square)")
    ap.add_argument("--rates", type=float, nargs="+", default=[500.0, 1000.0],
                    help="loop rates [Hz] (default 500 1000)")
    ap.add_argument("--out", default="bench-results/hil.json", help="JSON output file")
    ap.add_argument("--setups", nargs="+", choices=SETUPS, default=list(SETUPS),
                    help="which set-ups to run (default: all)")
    ap.add_argument("--no-fifo", action="store_true",
                    help="leave out the SCHED_FIFO runs (default: run them where permitted)")
    ap.add_argument("--inner", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--fifo", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.inner:
        print(json.dumps(_inner(args.scene, args.rates, args.fifo)))
        return 0

    from wristctl.session import prepare, run_scene

    rows = []
    if "baseline" in args.setups:
        prepared = prepare(args.scene, table_progress=False)
        for rate in args.rates:
            before = os.getloadavg()[0]
            s = run_scene(args.scene, prepared=prepared, realtime=True, rate_hz=rate,
                          handle_signals=False)
            rows.append(_row("in process (baseline)", rate, s, before, os.getloadavg()[0]))
    from wristctl.sim.process import private_netns

    prefix, reason = (None, "") if "udp_multicast" not in args.setups else private_netns()
    if prefix is None:
        if reason:
            print(f"no udp_multicast runs: {reason}", file=sys.stderr)
    else:
        rows += _cross_process(prefix, args.scene, args.rates, fifo=False)
        if args.no_fifo:
            pass
        elif _fifo_permitted(prefix):
            rows += _cross_process(prefix, args.scene, args.rates, fifo=True)
        else:
            print("chrt -f is not permitted here: no SCHED_FIFO runs", file=sys.stderr)
    if "slcan" in args.setups:
        rows += _slcan(args.scene, args.rates, fifo=False)
        if args.no_fifo:
            pass
        elif _fifo_permitted([]):
            rows += _slcan(args.scene, args.rates, fifo=True)
        else:
            print("chrt -f is not permitted here: no SCHED_FIFO slcan runs", file=sys.stderr)
    print(f"{args.scene}, real clock; {platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}; load = 1-min load average before>after")
    _print(rows)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "scene": args.scene, "rows": rows,
        "machine": {"cpu_count": os.cpu_count(), "python": platform.python_version(),
                    "platform": platform.platform()},
    }, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
