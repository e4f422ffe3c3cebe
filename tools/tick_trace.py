#!/usr/bin/env python3
"""Which control ticks are slow, and why: one scene run traced tick by tick.

Wrappers composed here (not in production code) record per tick its CPU time
(``time.thread_time``), its stage split (the controller's own timers), the frames
the poll took in, whether the safety check's predictor or the path inverse left
their last linearisation point (a nearest-point search, or an exact solve), and
whether the garbage collector ran inside the tick.  The report compares the ticks
above the scene's 99th percentile of CPU time with the rest.

Usage: ``python tools/tick_trace.py [SCENE ...] [--repeat N] [--out FILE]`` (default:
every built-in scene; writes ``bench-results/tick_trace.json``).
"""

from __future__ import annotations

import argparse
import gc
import json
import sys
import time
from pathlib import Path

import numpy as np

from wristctl.control import controller as ctl
from wristctl.control.session import open_scene, prepare
from wristctl.scenes import builtin_scene_names

US = 1e6


def trace(name: str, prepared) -> dict[str, np.ndarray]:
    """One run of ``name``; per-tick columns (CPU time [s], stages [s], events)."""
    rows: list[tuple] = []
    gc_runs = [0]

    def on_gc(phase: str, info: dict) -> None:
        if phase == "start":
            gc_runs[0] += 1

    with open_scene(name, prepared=prepared) as run:
        c = run.controller
        drv, pred = c.driver, c.predictor
        path = getattr(c.to_motors, "__self__", None)  # a PathInverse's bound method
        polled = [0]
        poll = drv.poll

        def counted_poll(*args, **kwargs):
            n = poll(*args, **kwargs)
            polled[0] += n
            return n

        drv.poll = counted_poll
        tick = c._tick

        def timed_tick(*args, **kwargs):
            polled[0] = 0
            g0 = gc_runs[0]
            h0, s0 = pred._hint, pred.solves
            ph0 = path._hint if path is not None else 0
            ps0 = path.solves if path is not None else 0
            c0 = time.thread_time()
            done = tick(*args, **kwargs)
            cpu = time.thread_time() - c0
            r = c._times_row
            rows.append((cpu, *(r[i] for i in range(2, 2 + len(ctl.STAGES))), polled[0],
                         pred._hint != h0 or pred.solves != s0, pred.solves != s0,
                         path is not None and (path._hint != ph0 or path.solves != ps0),
                         path is not None and path.solves != ps0, gc_runs[0] != g0))
            return done

        c._tick = timed_tick
        gc.callbacks.append(on_gc)
        try:
            run.run(handle_signals=False)
        finally:
            gc.callbacks.remove(on_gc)
    a = np.array(rows, dtype=float)
    cols = ("cpu", *ctl.STAGES, "frames", "pred_moved", "pred_solve", "path_moved",
            "path_solve", "gc")
    return {k: a[:, i] for i, k in enumerate(cols)}


def report(name: str, t: dict[str, np.ndarray]) -> dict:
    """Print the slow-vs-rest comparison of one scene; return it as a JSON-able dict."""
    cpu = t["cpu"]
    p99 = np.percentile(cpu, 99)
    slow, rest = cpu > p99, cpu <= p99
    print(f"\n{name}: {len(cpu)} ticks, cpu p50 {np.median(cpu) * US:.0f} us, "
          f"p99 {p99 * US:.0f} us, max {cpu.max() * US:.0f} us")
    print(f"  {'':22s} {'slow (>p99)':>12s} {'rest':>10s}")
    print(f"  {'ticks':22s} {slow.sum():12.0f} {rest.sum():10.0f}")
    for k in ctl.STAGES:
        print(f"  {k + ' median us':22s} {np.nanmedian(t[k][slow]) * US:12.1f} "
              f"{np.nanmedian(t[k][rest]) * US:10.1f}")
    print(f"  {'frames polled, mean':22s} {t['frames'][slow].mean():12.2f} "
          f"{t['frames'][rest].mean():10.2f}")
    for k in ("pred_moved", "pred_solve", "path_moved", "path_solve", "gc"):
        print(f"  {k + ' share':22s} {t[k][slow].mean() * 100:11.1f}% "
              f"{t[k][rest].mean() * 100:9.2f}%")
    f = t["frames"].astype(int)
    print("  cpu p50/p99 us by frames polled: " + ", ".join(
        f"{n}: {np.median(cpu[f == n]) * US:.0f}/{np.percentile(cpu[f == n], 99) * US:.0f} "
        f"({(f == n).sum()})" for n in sorted(set(f.tolist()))))
    quiet = (t["pred_moved"] == 0) & (t["path_moved"] == 0) & (t["gc"] == 0)
    print(f"  cpu p99 of ticks with no search, solve or gc: "
          f"{np.percentile(cpu[quiet], 99) * US:.0f} us ({quiet.sum()} ticks)")
    return {
        "ticks": len(cpu), "cpu_p50_us": float(np.median(cpu) * US),
        "cpu_p99_us": float(p99 * US), "cpu_max_us": float(cpu.max() * US),
        "stage_median_us": {k: {"slow": float(np.nanmedian(t[k][slow]) * US),
                                "rest": float(np.nanmedian(t[k][rest]) * US)}
                            for k in ctl.STAGES},
        "share": {k: {"slow": float(t[k][slow].mean()), "rest": float(t[k][rest].mean())}
                  for k in ("frames", "pred_moved", "pred_solve", "path_moved", "path_solve",
                            "gc")},
        "cpu_by_frames_us": {str(n): {"p50": float(np.median(cpu[f == n]) * US),
                                      "p99": float(np.percentile(cpu[f == n], 99) * US),
                                      "ticks": int((f == n).sum())}
                             for n in sorted(set(f.tolist()))},
        "quiet_cpu_p99_us": float(np.percentile(cpu[quiet], 99) * US),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="*", help="scene names (default: all built-in)")
    ap.add_argument("--repeat", type=int, default=1, help="runs per scene, pooled")
    ap.add_argument("--out", type=Path, default=Path("bench-results/tick_trace.json"),
                    help="JSON summary (default: %(default)s)")
    args = ap.parse_args(argv)
    summary = {}
    for name in args.scenes or builtin_scene_names():
        p = prepare(name, table_progress=False)
        runs = [trace(name, p) for _ in range(args.repeat)]
        summary[name] = report(name, {k: np.concatenate([r[k] for r in runs]) for k in runs[0]})
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(summary, indent=2) + "\n")
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
