#!/usr/bin/env python3
"""What the compiled statics kernel costs at start-up: first use on an empty cache, and
a start with numba's cache filled.

Each measurement is a fresh interpreter (``subprocess``) that imports wristctl, builds
the default ``WristModel`` (its neutral check is the first solve, so it compiles or
loads the kernel) and solves once more.  ``NUMBA_CACHE_DIR`` points at a new empty
folder for the cold run; the cached runs reuse it.  Reported per run: the import
time, the model build (compile or cache load + one solve), and the process wall and
CPU time.  The numpy reference path (``WRISTCTL_STATICS=numpy``) is the baseline.

``--baseline REV`` also times commit REV of this repository the same way, checked out
into a temporary ``git worktree`` (``tools/_baseline.py``) and imported from its
``src/``: cold on its own empty cache and cached, interleaved with this tree's runs,
so that old and new are compared under the same machine load.

Usage: ``python tools/bench_compile.py [--cached-runs N] [--baseline REV] [--out FILE]``
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _baseline import ROOT, checkout, short_commit, tree_env

PROBE = r"""
import json, time
t0 = time.perf_counter(); c0 = time.process_time()
import wristctl.statics
from wristctl.statics import WristModel
t1 = time.perf_counter()
model = WristModel.from_config()
t2 = time.perf_counter()
model.equilibrium([0.024, 0.030, 0.036, 0.030])
t3 = time.perf_counter()
from wristctl.statics.backend import backend_name
print(json.dumps({"backend": backend_name(), "import_s": t1 - t0, "model_s": t2 - t1,
                  "solve_s": t3 - t2, "cpu_s": time.process_time() - c0}))
"""


def run(env: dict[str, str]) -> dict[str, float]:
    """One fresh interpreter running PROBE; its JSON line plus the process wall and CPU
    time (user + system, interpreter start-up included)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, check=True,
                         capture_output=True, text=True)
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    doc["process_wall_s"] = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    doc["process_cpu_s"] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return doc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cached-runs", type=int, default=3,
                    help="runs on the filled cache per tree, and of the numpy path (default 3)")
    ap.add_argument("--baseline", default=None, metavar="REV",
                    help="also time this commit (e.g. main), checked out in a temporary git "
                         "worktree (default: none)")
    ap.add_argument("--out", default="bench-results/compile.json")
    args = ap.parse_args(argv)
    if args.cached_runs < 0:
        ap.error(f"--cached-runs must be >= 0, got {args.cached_runs}")
    if args.baseline:
        try:
            short_commit(args.baseline)
        except ValueError as e:
            ap.error(str(e))
    drop = ("NUMBA_CACHE_DIR", "WRISTCTL_STATICS")
    base = {k: v for k, v in tree_env(ROOT).items() if k not in drop}
    load0 = os.getloadavg()
    rows = []
    with contextlib.ExitStack() as stack:
        trees = [("", base)]
        if args.baseline:
            tree = stack.enter_context(checkout(args.baseline))
            trees.append((f"{args.baseline[:12]} ",
                           {k: v for k, v in tree_env(tree).items() if k not in drop}))
        cache = stack.enter_context(tempfile.TemporaryDirectory(prefix="wristctl-numba-cache-"))
        envs = [(label, {**env, "NUMBA_CACHE_DIR": str(Path(cache) / str(k))})
                for k, (label, env) in enumerate(trees)]
        for label, env in envs:
            Path(env["NUMBA_CACHE_DIR"]).mkdir()
            rows.append({"run": f"{label}cold (empty cache)", **run(env)})
        for i in range(args.cached_runs):
            for label, env in envs:
                rows.append({"run": f"{label}cached {i + 1}", **run(env)})
    for i in range(args.cached_runs):
        rows.append({"run": f"numpy path {i + 1}", **run({**base, "WRISTCTL_STATICS": "numpy"})})
    hdr = (f"{'run':29s} {'backend':8s} {'import s':>9s} {'model s':>8s} {'solve ms':>9s} "
           f"{'process s':>10s} {'cpu s':>7s} {'process cpu s':>13s}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(f"{r['run']:29s} {r['backend']:8s} {r['import_s']:9.2f} {r['model_s']:8.2f} "
              f"{1e3 * r['solve_s']:9.2f} {r['process_wall_s']:10.2f} {r['cpu_s']:7.2f} "
              f"{r['process_cpu_s']:13.2f}")
    load = os.getloadavg()
    print(f"load average at start {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}, at the end "
          f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} CPUs "
          "(targets: cold first use ≤ 5 s, cached start ≤ 0.5 s)")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"rows": rows, "load_average_start": list(load0),
                                "load_average": list(load)}, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
