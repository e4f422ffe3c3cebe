#!/usr/bin/env python3
"""What the first ``wristctl run square`` on a fresh machine costs, option by option,
against a cached run measured in the same tool run.

A fresh machine is an empty numba cache (``NUMBA_CACHE_DIR``) and an empty wristctl
cache (``WRISTCTL_CACHE_DIR``: the limit-tilt searches a task scene's limit waypoints
need, ``scenes.limit_finder``, and its primed path, ``PathInverse.prime``), both new
temporary folders for every run.  Each run is a fresh interpreter running ``python -m
wristctl run square --json`` in a temporary working folder; reported: its wall and CPU
time (user + system of the process and its waited-for children) and the backend its
summary names (``statics_backend``).  The options:

* ``cached``: the baseline, both caches filled by a run before.
* ``compile in the foreground`` (``WRISTCTL_KERNEL_COMPILE=foreground``), at numba's
  default optimisation (``NUMBA_OPT=3``) and at each ``--opt-levels`` level: the kernel
  compiles in the command.  The entry points that got compiled (numba's cache index
  files) and their specialisations are counted; a probe then times a warm solve on that
  cache (median of batches of ``--solves`` warm-started solves), the speed a lower level
  costs.
* ``numpy reference`` (``WRISTCTL_STATICS=numpy``): the command without a compile.
* ``background compile`` (the command line's default, ``WRISTCTL_KERNEL_COMPILE``
  unset): the command solves on numpy while a worker process compiles the kernel; the
  worker's CPU (from its log) is reported apart, and the tool waits for the worker's
  lock to be released before the next run, so that runs never overlap.

Medians over ``--runs`` fresh runs per option (default 3), taken round-robin (run k of
every option before run k + 1 of any); ratios are against the
cached run's median.  ``--dry`` prints the table's rows and writes the JSON without
running anything (the smoke test).

Usage: ``python tools/bench_first_run.py [--runs N] [--opt-levels 0,1,2] [--solves N]
[--scene NAME] [--dry] [--out FILE]``
"""

from __future__ import annotations

import argparse
import fcntl
import json
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _baseline import ROOT, tree_env

#: A warm solve's cost on the cache a run filled: warm-started solves alternating
#: between two nearby inputs, the controller's predictor's pattern.
SOLVE_PROBE = r"""
import json, sys, time
from wristctl.statics import WristModel
model = WristModel.from_config()
a, b = [0.024, 0.030, 0.036, 0.030], [0.0241, 0.0299, 0.0361, 0.0300]
sol = model.equilibrium(a)
n = int(sys.argv[1])
batches = []
for _ in range(5):
    t0 = time.perf_counter()
    for i in range(n):
        sol = model.equilibrium(a if i % 2 else b, start=sol)
    batches.append((time.perf_counter() - t0) / n)
batches.sort()
print(json.dumps({"solve_s": batches[2]}))
"""

DROP = ("NUMBA_CACHE_DIR", "NUMBA_OPT", "WRISTCTL_STATICS", "WRISTCTL_KERNEL_COMPILE",
        "WRISTCTL_CACHE_DIR")


def options(opt_levels: list[int]) -> list[dict[str, Any]]:
    """The options measured, in order: name, extra environment, how the caches start."""
    rows = [{"option": "cached (baseline)", "env": {}, "fresh": False}]
    rows.append({"option": "compile in the foreground, NUMBA_OPT=3 (default)",
                 "env": {"WRISTCTL_KERNEL_COMPILE": "foreground"}, "fresh": True,
                 "opt": 3})
    for level in opt_levels:
        rows.append({"option": f"compile in the foreground, NUMBA_OPT={level}",
                     "env": {"WRISTCTL_KERNEL_COMPILE": "foreground",
                             "NUMBA_OPT": str(level)}, "fresh": True, "opt": level})
    rows.append({"option": "numpy reference, no compile",
                 "env": {"WRISTCTL_STATICS": "numpy"}, "fresh": True})
    rows.append({"option": "background compile, numpy meanwhile (default)", "env": {},
                 "fresh": True, "background": True})
    return rows


def run_command(env: dict[str, str], scene: str) -> dict[str, Any]:
    """One ``wristctl run SCENE --json`` in a fresh interpreter and a temporary folder:
    wall and CPU [s], the summary's backend, and the first line it wrote on stderr."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    with tempfile.TemporaryDirectory(prefix="wristctl-first-run-") as cwd:
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-m", "wristctl", "run", scene, "--json"],
                             env=env, cwd=cwd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        raise RuntimeError(f"wristctl run {scene} exited {out.returncode}: {out.stderr[-2000:]}")
    summary = json.loads(out.stdout)
    return {"wall_s": wall,
            "cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
            "backend": summary.get("statics_backend"),
            "first_line": (out.stderr.splitlines() or [""])[0]}


def compiled_entries(cache: Path) -> dict[str, int]:
    """Kernel functions numba cached under ``cache`` and how many specialisations each
    (numba's index files ``<module>.<function>-<line>.py<ver>.nbi``)."""
    found: dict[str, int] = {}
    for index in cache.rglob("*.nbi"):
        name = re.sub(r"-\d+\.py\d+\.nbi$", "", index.name)
        found[name] = found.get(name, 0) + len(list(index.parent.glob(
            index.name[:-len(".nbi")] + ".*.nbc")))
    return dict(sorted(found.items()))


def wait_for_worker(cache: Path) -> float | None:
    """Block until the background compile's lock is free; the worker's CPU [s] from
    its log (None without a log)."""
    logs = list(cache.rglob("wristctl-compile.log"))
    for lock in cache.rglob("wristctl-compile.lock"):
        with open(lock) as fh:
            fcntl.flock(fh, fcntl.LOCK_EX)  # released when the worker exits
    if not logs:
        return None
    text = logs[0].read_text(encoding="utf-8")
    m = re.search(r"done: [\d.]+ s wall, ([\d.]+) s CPU", text)
    if m is None:
        raise RuntimeError(f"the compile worker did not finish; its log ends: {text[-2000:]}")
    return float(m.group(1))


def solve_time(env: dict[str, str], solves: int) -> float:
    """Median warm solve [s] on the cache of ``env``."""
    out = subprocess.run([sys.executable, "-c", SOLVE_PROBE, str(solves)], env=env,
                         check=True, capture_output=True, text=True)
    return float(json.loads(out.stdout.strip().splitlines()[-1])["solve_s"])


def measure_once(row: dict[str, Any], base: dict[str, str], scene: str, solves: int,
                 cached: tuple[str, str], last: bool) -> None:
    """One run of one option, appended to ``row["runs"]``; after the ``last`` run of a
    compiling option, the warm-solve probe on the cache it filled."""
    with tempfile.TemporaryDirectory(prefix="wristctl-fresh-") as fresh:
        if row["fresh"]:
            numba_dir, own_dir = Path(fresh) / "numba", Path(fresh) / "wristctl"
        else:
            numba_dir, own_dir = (Path(p) for p in cached)
        numba_dir.mkdir(exist_ok=True)
        env = {**base, **row["env"], "NUMBA_CACHE_DIR": str(numba_dir),
               "WRISTCTL_CACHE_DIR": str(own_dir)}
        r = run_command(env, scene)
        if row.get("background"):
            r["worker_cpu_s"] = wait_for_worker(own_dir)  # its lock and log are there
        if row["fresh"] and "opt" in row:
            r["compiled"] = compiled_entries(numba_dir)
            if last:
                row["solve_us"] = 1e6 * solve_time(env, solves)
        row.setdefault("runs", []).append(r)


def summarise(row: dict[str, Any]) -> None:
    """The medians of ``row``'s runs and the backends they named, into ``row``."""
    results = row.get("runs", [])
    for key in ("wall_s", "cpu_s", "worker_cpu_s"):
        values = [r[key] for r in results if r.get(key) is not None]
        row[f"median_{key}"] = statistics.median(values) if values else None
    row["backends"] = sorted({str(r["backend"]) for r in results})


def table(rows: list[dict[str, Any]]) -> list[str]:
    """The table's lines (markdown), ratios against the cached row."""
    base = rows[0]
    lines = ["| first run | backend | wall s | CPU s | wall × cached | CPU × cached | "
             "background CPU s | warm solve µs |", "|---|---|---|---|---|---|---|---|"]

    def num(v: float | None, fmt: str) -> str:
        return "-" if v is None else format(v, fmt)

    for r in rows:
        w, c = r.get("median_wall_s"), r.get("median_cpu_s")
        bw, bc = base.get("median_wall_s"), base.get("median_cpu_s")
        lines.append(
            f"| {r['option']} | {', '.join(r.get('backends', [])) or '-'} | {num(w, '.2f')} | "
            f"{num(c, '.2f')} | {num(None if w is None or not bw else w / bw, '.2f')} | "
            f"{num(None if c is None or not bc else c / bc, '.2f')} | "
            f"{num(r.get('median_worker_cpu_s'), '.1f')} | {num(r.get('solve_us'), '.1f')} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="fresh runs per option (default 3)")
    ap.add_argument("--opt-levels", default="0,1,2",
                    help="NUMBA_OPT levels to compile at besides 3 (default 0,1,2; '' none)")
    ap.add_argument("--solves", type=int, default=2000,
                    help="warm solves per batch of the solve-speed probe (default 2000)")
    ap.add_argument("--scene", default="square")
    ap.add_argument("--dry", action="store_true",
                    help="print the table's rows and write the JSON without running")
    ap.add_argument("--out", default="bench-results/first_run.json")
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error(f"--runs must be >= 1, got {args.runs}")
    if args.solves < 1:
        ap.error(f"--solves must be >= 1, got {args.solves}")
    try:
        levels = [int(v) for v in args.opt_levels.split(",") if v.strip()]
    except ValueError:
        ap.error(f"--opt-levels must be comma-separated integers 0..3, got {args.opt_levels!r}")
    if any(not 0 <= v <= 2 for v in levels):
        ap.error(f"--opt-levels takes levels 0, 1 or 2 (3 is always measured), got {levels}")
    rows = options(levels)
    base = {k: v for k, v in tree_env(ROOT).items() if k not in DROP}
    load0 = os.getloadavg()
    if not args.dry:
        with tempfile.TemporaryDirectory(prefix="wristctl-cached-") as cached:
            numba_dir, own_dir = Path(cached) / "numba", Path(cached) / "wristctl"
            numba_dir.mkdir()
            run_command({**base, "NUMBA_CACHE_DIR": str(numba_dir),
                         "WRISTCTL_CACHE_DIR": str(own_dir),
                         "WRISTCTL_KERNEL_COMPILE": "foreground"}, args.scene)  # fill both
            # Round-robin: run k of every option before run k + 1 of any, so a change
            # of the machine's speed during the tool's run weighs on every option alike.
            for k in range(args.runs):
                for row in rows:
                    print(f"... run {k + 1} of {args.runs}: {row['option']}", file=sys.stderr,
                          flush=True)
                    measure_once(row, base, args.scene, args.solves,
                                 (str(numba_dir), str(own_dir)), last=k == args.runs - 1)
                    summarise(row)
                    write(args, rows, load0, table(rows))  # what is measured so far
    load = os.getloadavg()
    lines = table(rows)
    print("\n".join(lines))
    print(f"`wristctl run {args.scene}`, medians of {args.runs} runs per option; load average "
          f"{load0[0]:.2f} at the start, {load[0]:.2f} at the end, {os.cpu_count()} CPUs "
          "(target: the first run ≤ 2.5× the cached one)")
    for r in rows:
        if r.get("runs"):
            print(f"{r['option']}: first line: {r['runs'][0]['first_line']}")
            if r["runs"][0].get("compiled"):
                c = r["runs"][0]["compiled"]
                print(f"  compiled: {len(c)} functions, specialisations "
                      f"{sorted(set(c.values()))}: {', '.join(c)}")
    print(f"wrote {write(args, rows, load0, lines)}")
    return 0


def write(args: argparse.Namespace, rows: list[dict[str, Any]],
          load0: tuple[float, float, float], lines: list[str]) -> Path:
    """The JSON of the rows measured so far."""
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"scene": args.scene, "runs_per_option": args.runs,
                               "dry": args.dry, "rows": rows, "table": lines,
                               "load_average_start": list(load0),
                               "load_average": list(os.getloadavg())}, indent=2))
    return out


if __name__ == "__main__":
    sys.exit(main())
