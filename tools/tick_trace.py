#!/usr/bin/env python3
"""Which control ticks are slow, and why: one scene run traced tick by tick.

Wrappers composed here (not in production code) record per tick its CPU time
(``time.thread_time``), its stage split (the controller's own timers), the frames
the poll took in, whether the safety check's predictor or the path inverse left
their last linearisation point (a nearest-point search, or an exact solve), and
whether the garbage collector ran inside the tick.  The report compares the ticks
above the scene's 99th percentile of CPU time with the rest.

With ``--record`` each run writes its recording (telemetry, CAN log, summary) into a
temporary folder, as ``run --record`` does; ``--baseline REV`` first traces the same
scenes on revision REV of this repository (its ``src`` and ``config`` from ``git
archive``, in a subprocess) and prints both side by side, so that both columns come
from one run on one machine.

Usage: ``python tools/tick_trace.py [SCENE ...] [--repeat N] [--record] [--realtime]
[--baseline REV] [--out FILE]`` (default: every built-in scene; writes
``bench-results/tick_trace.json``).
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

from wristctl.scenes import builtin_scene_names

try:
    from wristctl.session import open_scene, prepare
except ImportError:  # a baseline commit from before the session layer left control/
    from wristctl.control.session import open_scene, prepare

try:
    from wristctl.control.telemetry import STAGES
except ImportError:  # a baseline tree from before the telemetry module
    from wristctl.control.controller import STAGES

US = 1e6


def trace(name: str, prepared, record: bool = False,
          realtime: bool = False) -> dict[str, np.ndarray]:
    """One run of ``name`` (recorded into a temporary folder when ``record``); per-tick
    columns (CPU time [s], stages [s], events, wall time of the whole tick [s])."""
    rows: list[tuple] = []
    gc_runs = [0]

    def on_gc(phase: str, info: dict) -> None:
        if phase == "start":
            gc_runs[0] += 1

    folder = tempfile.TemporaryDirectory(prefix="tick-trace-") if record else None
    with contextlib.ExitStack() as stack:
        if folder is not None:
            stack.callback(folder.cleanup)
        rows = _trace_rows(name, prepared, None if folder is None else Path(folder.name),
                           gc_runs, on_gc, realtime)
    a = np.array(rows, dtype=float)
    cols = ("cpu", *STAGES, "frames", "pred_moved", "pred_solve", "path_moved",
            "path_solve", "gc", "wall")
    return {k: a[:, i] for i, k in enumerate(cols)}


def _hint(cache) -> int:
    """The point that served a first-order cache's last query (``lookup.hint``; a
    baseline commit from before the shared lookup kept it as ``_hint``)."""
    lookup = getattr(cache, "lookup", None)
    return lookup.hint if lookup is not None else cache._hint


def _trace_rows(name: str, prepared, record_dir, gc_runs, on_gc, realtime) -> list[tuple]:
    rows: list[tuple] = []
    with open_scene(name, prepared=prepared, record_dir=record_dir, realtime=realtime) as run:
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
            h0, s0 = _hint(pred), pred.solves
            ph0 = _hint(path) if path is not None else 0
            ps0 = path.solves if path is not None else 0
            c0 = time.thread_time()
            w0 = time.perf_counter()
            done = tick(*args, **kwargs)
            wall = time.perf_counter() - w0
            cpu = time.thread_time() - c0
            r = c._times_row
            rows.append((cpu, *(r[i] for i in range(2, 2 + len(STAGES))), polled[0],
                         _hint(pred) != h0 or pred.solves != s0, pred.solves != s0,
                         path is not None and (_hint(path) != ph0 or path.solves != ps0),
                         path is not None and path.solves != ps0, gc_runs[0] != g0, wall))
            return done

        book = c._book
        commits = _COMMITS
        commits.clear()

        def timed_book(*args, **kwargs):
            # The tick's row is committed here, after the tick (the old recorder
            # wrote its block from this call): its wall time joins the tick's.
            w0 = time.perf_counter()
            missed = book(*args, **kwargs)
            if rows:
                spent = time.perf_counter() - w0
                rows[-1] = (*rows[-1][:-1], rows[-1][-1] + spent)
                commits.append(spent)
            return missed

        c._tick = timed_tick
        c._book = timed_book
        gc.callbacks.append(on_gc)
        try:
            summary = run.run(handle_signals=False)
        finally:
            gc.callbacks.remove(on_gc)
    late = summary["lateness_s"]
    _LOOP.update({"lateness_max_us": late["max"] * US, "lateness_p99_us": late["p99"] * US,
                  "overruns": summary["overruns"], "stalls": summary["stalls"],
                  "faults": [f["detail"] for f in summary["faults"]]})
    return rows


_COMMITS: list[float] = []
"""Wall time of each tick's commit (``Controller._book``) in the last traced run [s]."""
_LOOP: dict = {}
"""The loop's own figures of the last traced run (lateness, overruns, stalls)."""


def report(name: str, t: dict[str, np.ndarray]) -> dict:
    """Print the slow-vs-rest comparison of one scene; return it as a JSON-able dict."""
    cpu = t["cpu"]
    p99 = np.percentile(cpu, 99)
    slow, rest = cpu > p99, cpu <= p99
    print(f"\n{name}: {len(cpu)} ticks, cpu p50 {np.median(cpu) * US:.0f} us, "
          f"p99 {p99 * US:.0f} us, max {cpu.max() * US:.0f} us")
    print(f"  {'':22s} {'slow (>p99)':>12s} {'rest':>10s}")
    print(f"  {'ticks':22s} {slow.sum():12.0f} {rest.sum():10.0f}")
    for k in STAGES:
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
    w, rec = t["wall"], t["record"]
    print(f"  loop: {_LOOP}")
    print(f"  tick wall (with its commit) p50/p99.9/max us: {np.median(w) * US:.0f}/"
          f"{np.percentile(w, 99.9) * US:.0f}/{w.max() * US:.0f}; record stage "
          f"p50/p99.9/max us: {np.nanmedian(rec) * US:.1f}/"
          f"{np.nanpercentile(rec, 99.9) * US:.1f}/{np.nanmax(rec) * US:.0f}")
    return {
        "ticks": len(cpu), "cpu_p50_us": float(np.median(cpu) * US),
        "cpu_p99_us": float(p99 * US), "cpu_max_us": float(cpu.max() * US),
        "stage_median_us": {k: {"slow": _median_us(t[k][slow]), "rest": _median_us(t[k][rest])}
                            for k in STAGES},
        "share": {k: {"slow": float(t[k][slow].mean()), "rest": float(t[k][rest].mean())}
                  for k in ("frames", "pred_moved", "pred_solve", "path_moved", "path_solve",
                            "gc")},
        "cpu_by_frames_us": {str(n): {"p50": float(np.median(cpu[f == n]) * US),
                                      "p99": float(np.percentile(cpu[f == n], 99) * US),
                                      "ticks": int((f == n).sum())}
                             for n in sorted(set(f.tolist()))},
        "quiet_cpu_p99_us": float(np.percentile(cpu[quiet], 99) * US),
        "wall_us": {"p50": float(np.median(t["wall"]) * US),
                    "p99": float(np.percentile(t["wall"], 99) * US),
                    "p99.9": float(np.percentile(t["wall"], 99.9) * US),
                    "max": float(t["wall"].max() * US)},
        "loop": dict(_LOOP),
        "commit_us": {"p50": float(np.median(_COMMITS) * US),
                      "p99.9": float(np.percentile(_COMMITS, 99.9) * US),
                      "max": float(np.max(_COMMITS) * US),
                      "over_1ms": int(np.sum(np.array(_COMMITS) > 1e-3))},
        "record_us": {"p50": float(np.nanmedian(t["record"]) * US),
                      "p99.9": float(np.nanpercentile(t["record"], 99.9) * US),
                      "max": float(np.nanmax(t["record"]) * US)},
    }


def _median_us(x: np.ndarray) -> float | None:
    """Median [us] of a stage's times; None where the stage never ran (all NaN)."""
    x = x[~np.isnan(x)]
    return float(np.median(x) * US) if x.size else None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="*", help="scene names (default: all built-in)")
    ap.add_argument("--repeat", type=int, default=1, help="runs per scene, pooled")
    ap.add_argument("--out", type=Path, default=Path("bench-results/tick_trace.json"),
                    help="JSON summary (default: %(default)s)")
    ap.add_argument("--record", action="store_true",
                    help="record each run (telemetry, CAN log) into a temporary folder")
    ap.add_argument("--realtime", action="store_true",
                    help="run the virtual wrist in real time (a real clock) instead of "
                         "simulated time")
    ap.add_argument("--baseline", metavar="REV",
                    help="trace the same scenes on git revision REV first and compare")
    args = ap.parse_args(argv)
    scenes = args.scenes or builtin_scene_names()
    base = None
    if args.baseline:
        print(f"tracing {args.baseline} in a subprocess ...", flush=True)
        base = _baseline(args.baseline, scenes, args.repeat, args.record, args.realtime)
    summary = {}
    for name in scenes:
        p = prepare(name, table_progress=False)
        runs = [trace(name, p, args.record, args.realtime) for _ in range(args.repeat)]
        summary[name] = report(name, {k: np.concatenate([r[k] for r in runs]) for k in runs[0]})
    if base is not None:
        _compare(args.baseline, base, summary)
        summary = {"baseline": {"rev": args.baseline, "scenes": base}, "new": summary}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(summary, indent=2) + "\n")
    print(f"\nwrote {args.out}")
    return 0


def _baseline(rev: str, scenes: list[str], repeat: int, record: bool,
              realtime: bool) -> dict:
    """This script's summary on revision ``rev`` (its ``src`` and ``config``)."""
    repo = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory(prefix="tick-trace-baseline-") as tmp:
        archive = Path(tmp) / "tree.tar"
        subprocess.run(["git", "archive", "-o", str(archive), rev, "src", "config"],
                       cwd=repo, check=True)
        with tarfile.open(archive) as tar:
            tar.extractall(tmp)  # our own repository's files
        out = Path(tmp) / "trace.json"
        env = {k: v for k, v in os.environ.items() if k != "WRISTCTL_CONFIG_DIR"}
        env["PYTHONPATH"] = str(Path(tmp) / "src")
        subprocess.run([sys.executable, __file__, *scenes, "--repeat", str(repeat),
                        "--out", str(out), *(["--record"] if record else []),
                        *(["--realtime"] if realtime else [])],
                       cwd=tmp, env=env, check=True, stdout=subprocess.DEVNULL)
        return json.loads(out.read_text())


def _compare(rev: str, base: dict, new: dict) -> None:
    print(f"\n{'scene':10s} {'':9s} {'commit p50':>10s} {'p99.9':>7s} {'max':>8s} "
          f"{'>1 ms':>5s} {'wall p50':>8s} {'p99':>7s} {'p99.9':>7s} {'max':>8s}"
          f" {'record p50':>10s} {'p99.9':>7s} {'max':>8s} {'late p99':>8s} {'max':>8s}"
          f" {'overruns':>8s} {'stalls':>6s}   (us)")
    for name, row in new.items():
        for label, r in ((rev, base.get(name)), ("this tree", row)):
            if r is None:
                continue
            w, rec = r["wall_us"], r["record_us"]
            lp = r["loop"]
            cm = r["commit_us"]
            print(f"{name:10s} {label[:9]:9s} {cm['p50']:10.1f} {cm['p99.9']:7.1f} "
                  f"{cm['max']:8.0f} {cm['over_1ms']:5d} {w['p50']:8.0f} {w['p99']:7.0f} "
                  f"{w['p99.9']:7.0f} {w['max']:8.0f} {rec['p50']:10.1f} "
                  f"{rec['p99.9']:7.1f} {rec['max']:8.0f} {lp['lateness_p99_us']:8.0f} "
                  f"{lp['lateness_max_us']:8.0f} {lp['overruns']:8d} {lp['stalls']:6d}")


if __name__ == "__main__":
    sys.exit(main())
