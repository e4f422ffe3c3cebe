#!/usr/bin/env python3
"""Time the ``table`` inverse-kinematics build, compiled kernel against the numpy path.

Each build runs in a fresh interpreter (``WRISTCTL_STATICS=numba`` or ``numpy``) into
an empty cache folder; the model is built (and the kernel compiled or loaded) before
the clock starts.  The kernel builds the default resolution and, for a ratio on equal
work, the small one the numpy path also builds (the numpy path needs minutes for the
default resolution; ``--numpy-resolution 33x25`` runs it anyway).  Prints a table and
writes JSON.

Usage: ``python tools/bench_table.py [--resolution 33x25] [--numpy-resolution 9x7]
[--wrist FILE] [--out FILE]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

PROBE = r"""
import json, sys, tempfile, time
from wristctl.kinematics import InverseKinematics, TableResolution
from wristctl.statics import WristModel
from wristctl.statics.backend import backend_name
a, b = (int(x) for x in sys.argv[1].lower().split("x"))
model = WristModel.from_config(sys.argv[2] or None)
with tempfile.TemporaryDirectory(prefix="wristctl-table-") as cache:
    ik = InverseKinematics(model, cache_directory=cache, table_resolution=TableResolution(a, b))
    t0 = time.perf_counter()
    table = ik.table
    wall = time.perf_counter() - t0
print(json.dumps({"backend": backend_name(), "build_s": table.build_time_s, "wall_s": wall,
                  "columns": int(table.valid.size), "reachable": int(table.valid.sum())}))
"""


def build(resolution: str, backend: str, wrist: str) -> dict:
    """One table build in a fresh interpreter on ``backend``; its JSON line."""
    env = {**os.environ, "WRISTCTL_STATICS": backend}
    out = subprocess.run([sys.executable, "-c", PROBE, resolution, wrist], env=env,
                         check=True, capture_output=True, text=True)
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    doc["resolution"] = resolution
    return doc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", default="33x25", help="n_tilt x n_u (default: the default)")
    ap.add_argument("--numpy-resolution", default="9x7",
                    help="resolution of the numpy-path build (and of the kernel's equal one)")
    ap.add_argument("--wrist", default="", help="wrist configuration (default: built-in)")
    ap.add_argument("--out", default="bench-results/table.json", help="JSON output file")
    args = ap.parse_args(argv)
    rows = [build(args.numpy_resolution, "numpy", args.wrist),
            build(args.numpy_resolution, "numba", args.wrist)]
    if args.resolution != args.numpy_resolution:
        rows.append(build(args.resolution, "numba", args.wrist))
    print(f"table build ({args.wrist or 'built-in wrist.yaml'})")
    print(f"{'resolution':>10s} {'backend':8s} {'columns':>8s} {'build s':>9s} {'s/column':>9s}")
    for r in rows:
        print(f"{r['resolution']:>10s} {r['backend']:8s} {r['columns']:8d} {r['build_s']:9.2f} "
              f"{r['build_s'] / r['columns']:9.4f}")
    ratio = rows[0]["build_s"] / rows[1]["build_s"]
    load = os.getloadavg()
    print(f"numpy path / kernel at {args.numpy_resolution}: {ratio:.1f}x; target: default "
          f"resolution ≤ 10 s; load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"rows": rows, "numpy_over_kernel": ratio,
                               "load_average": list(load)}, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
