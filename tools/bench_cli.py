#!/usr/bin/env python3
"""Benchmark the command line's start: ``wristctl --help`` and refused arguments.

A user waits for these before anything runs, so they are measured against the floor
any numpy program pays, ``python -c "import numpy"``, interleaved in the same run
(the ratio is what counts on a noisy machine; medians of ``--repeat`` runs).  With
``--baseline REV`` the same commands of another commit are timed in the same run: the
commit is checked out beside the tree (``git worktree``) and run from its ``src/``.

Usage: ``python tools/bench_cli.py [--repeat N] [--baseline REV] [--out FILE]``
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _baseline import ROOT, checkout, short_commit, tree_env

#: What a user types before anything runs: help, a mistyped command, refused arguments.
COMMANDS = (
    ["--help"],
    ["bogus"],
    ["run", "--help"],
    ["run", "--rate", "abc", "square"],
    ["statics", "--tendons", "x"],
    ["ik", "--tilt-deg", "x", "0"],
    ["calibrate", "--help"],
    ["config", "path"],
)


def _time(argv: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, capture_output=True, env=env, check=False)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15, help="runs per command (default 15)")
    ap.add_argument("--baseline", metavar="REV", help="also time this commit, in the same run")
    ap.add_argument("--out", default="bench-results/cli.json", help="JSON output file")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error(f"--repeat must be at least 1, got {args.repeat}")
    if args.baseline:
        try:
            short_commit(args.baseline)
        except ValueError as e:
            ap.error(str(e))

    with contextlib.ExitStack() as stack:
        trees = {"tree": ROOT}
        if args.baseline:
            trees[args.baseline] = stack.enter_context(checkout(args.baseline))
        numpy = [sys.executable, "-c", "import numpy"]
        rows = []
        for command in COMMANDS:
            times: dict[str, list[float]] = {"numpy": []}
            for _ in range(args.repeat):  # interleaved: drift hits every column alike
                times["numpy"].append(_time(numpy, dict(os.environ)))
                for name, tree in trees.items():
                    times.setdefault(name, []).append(
                        _time([sys.executable, "-m", "wristctl", *command], tree_env(tree)))
            med = {k: statistics.median(v) for k, v in times.items()}
            rows.append({"command": " ".join(command),
                         **{f"{k}_median_ms": 1e3 * v for k, v in med.items()},
                         **{f"{k}_over_numpy": med[k] / med["numpy"] for k in trees}})

    names = list(trees)
    hdr = (f"{'wristctl …':28s} {'import numpy ms':>15s} "
           + " ".join(f"{n[:12] + ' ms':>15s} {'/numpy':>7s}" for n in names))
    print(f"CLI start, medians of {args.repeat} runs each, interleaved")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(f"{r['command']:28s} {r['numpy_median_ms']:15.0f} "
              + " ".join(f"{r[f'{n}_median_ms']:15.0f} {r[f'{n}_over_numpy']:7.2f}"
                         for n in names))
    worst = max(r["tree_over_numpy"] for r in rows)
    print(f"\nworst ratio to `import numpy`: {worst:.2f} (target ≤ 2); load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "machine": {"python": sys.version.split()[0], "platform": platform.platform(),
                    "processor": platform.processor(), "cpus": os.cpu_count()},
        "repeat": args.repeat, "baseline": args.baseline, "rows": rows,
        "worst_tree_over_numpy": worst, "load_average": list(os.getloadavg()),
    }, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
