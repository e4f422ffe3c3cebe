#!/usr/bin/env python3
"""Time the ``table`` inverse-kinematics build against today's build, and check its accuracy.

Each build runs in a fresh interpreter (``WRISTCTL_STATICS=numba`` or ``numpy``) with
the model built (and the kernel compiled or loaded) before the clock starts: this
tree's build, and the same build on revision ``--baseline`` (default ``main``,
checked out into a temporary ``git worktree`` by ``tools/_baseline.py``, as every
benchmark's baseline is), in the same run.  The kernel builds the default
resolution and the small one the numpy path also builds (the numpy path needs minutes
for the default resolution; ``--numpy-resolution 33x25`` runs it anyway).  Wall and
CPU time are printed with the baseline/new ratio per row.

Accuracy: both default-resolution tables answer the same seeded targets (forward
solves of random feasible motor states, ``tools/bench_kinematics.py``) through this
tree's query code, and the forward statics at their motors is compared with this
tree's exact solution: orientation error [deg] and stiffness error [%]; and the two
tables' nodes are compared on the columns both reach (largest motor and log K
differences, columns whose binding constraints differ).

Usage: ``python tools/bench_table.py [--resolution 33x25] [--numpy-resolution 9x7]
[--baseline REV | --no-baseline] [--targets 300] [--wrist FILE] [--out FILE]``
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _baseline import ROOT, checkout, short_commit, tree_env

PROBE = r"""
import json, sys, tempfile, time
import numpy as np
from wristctl.kinematics import InverseKinematics, TableResolution
from wristctl.statics import WristModel
from wristctl.statics.backend import backend_name
a, b = (int(x) for x in sys.argv[1].lower().split("x"))
model = WristModel.from_config(sys.argv[2] or None)
with tempfile.TemporaryDirectory(prefix="wristctl-table-") as cache:
    ik = InverseKinematics(model, cache_directory=cache, table_resolution=TableResolution(a, b),
                           progress=False)
    t0, c0 = time.perf_counter(), time.process_time()
    table = ik.table
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
if sys.argv[3]:
    np.savez(sys.argv[3], tilt_axis=table.tilt_axis, u_axis=table.u_axis, data=table.data,
             valid=table.valid, binding=table.binding)
print(json.dumps({"backend": backend_name(), "build_s": table.build_time_s, "wall_s": wall,
                  "cpu_s": cpu, "columns": int(table.valid.size),
                  "reachable": int(table.valid.sum())}))
"""


def build(resolution: str, backend: str, wrist: str, tree: Path, save: str = "") -> dict:
    """One table build in a fresh interpreter on ``backend``, importing ``tree``'s
    ``src``; its JSON line."""
    out = subprocess.run([sys.executable, "-c", PROBE, resolution, wrist, save],
                         env=tree_env(tree, WRISTCTL_STATICS=backend), check=True,
                         capture_output=True, text=True, cwd=tree)
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    doc["resolution"] = resolution
    return doc


def accuracy(tables: dict[str, Path], wrist: str, n_targets: int, seed: int) -> list[dict]:
    """Table-vs-exact errors of saved tables on the same seeded targets (this tree's
    query code and exact solution)."""
    from bench_kinematics import draw_targets, nearest_neighbour_order, run_method
    from wristctl.errors import WristError
    from wristctl.kinematics import InverseKinematics, KinematicsTable
    from wristctl.statics import WristModel

    model = WristModel.from_config(wrist or None)
    ik = InverseKinematics(model, progress=False)
    targets = draw_targets(ik, n_targets, math.radians(30.0), seed)
    reference: list[np.ndarray | None] = [None] * len(targets)
    for i in nearest_neighbour_order(targets):
        tilt, k = targets[i]
        try:
            reference[i] = ik.solve(tilt, k).quaternion
        except WristError:
            reference[i] = None
    rows = []
    for label, path in tables.items():
        with np.load(path) as z:
            table = KinematicsTable(z["tilt_axis"], z["u_axis"], z["data"], z["valid"],
                                    z["binding"], "", 0.0)
        tik = InverseKinematics(model, table=table, progress=False)
        r = run_method(tik, "table", targets, reference)
        r["label"] = label
        rows.append(r)
    return rows


def node_differences(tables: dict[str, Path]) -> dict | None:
    """Node-by-node comparison of the first two saved default-resolution tables (this
    tree's and the baseline's) on the columns both reach: the largest difference of
    each motor [rad or m] and of log K, and the columns whose binding constraints
    differ."""
    if len(tables) < 2:
        return None
    (la, pa), (lb, pb) = list(tables.items())[:2]
    with np.load(pa) as a, np.load(pb) as b:
        both = a["valid"] & b["valid"]
        da, db = a["data"][both], b["data"][both]  # (columns, n_u, fields)
        diff = np.abs(da - db).max(axis=(0, 1)) if both.any() else np.full(da.shape[-1], 0.0)
        same_axes = bool(np.array_equal(a["tilt_axis"], b["tilt_axis"])
                         and np.array_equal(a["u_axis"], b["u_axis"]))
        binding = int(np.any(a["binding"][both] != b["binding"][both], axis=-1).sum())
        only = (int((a["valid"] & ~b["valid"]).sum()), int((b["valid"] & ~a["valid"]).sum()))
    return {"tables": [la, lb], "columns_both": int(both.sum()), "same_axes": same_axes,
            "max_abs_diff_fields": diff.tolist(), "binding_differs": binding,
            "only_in": list(only)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", default="33x25", help="n_tilt x n_u (default: the default)")
    ap.add_argument("--numpy-resolution", default="9x7",
                    help="resolution of the numpy-path build (and of the kernel's equal one); "
                         "none leaves the numpy path out (default 9x7)")
    ap.add_argument("--baseline", default="main", metavar="REV",
                    help="commit built beside this tree, checked out in a temporary git "
                         "worktree (default main)")
    ap.add_argument("--no-baseline", action="store_true", help="leave out today's build")
    ap.add_argument("--targets", type=int, default=300, help="seeded accuracy targets")
    ap.add_argument("--seed", type=int, default=12345)
    ap.add_argument("--wrist", default="", help="wrist configuration (default: built-in)")
    ap.add_argument("--out", default="bench-results/table.json", help="JSON output file")
    args = ap.parse_args(argv)
    if args.wrist:  # by its absolute path: the baseline's build runs in its worktree
        args.wrist = str(Path(args.wrist).resolve())
    if not args.no_baseline:
        try:
            commit = short_commit(args.baseline)
        except ValueError as e:
            ap.error(str(e))
    numpy_res = None if args.numpy_resolution.lower() == "none" else args.numpy_resolution
    for opt, value in (("--resolution", args.resolution), ("--numpy-resolution", numpy_res)):
        parts = (value or "2x2").lower().split("x")
        if len(parts) != 2 or not all(p.isdigit() and int(p) >= 2 for p in parts):
            ap.error(f"{opt} must be N_TILTxN_U with integers >= 2 (e.g. 33x25), got {value!r}")
    res = [] if numpy_res is None else [numpy_res]
    if args.resolution != numpy_res:
        res.append(args.resolution)
    rows: list[dict] = []
    with contextlib.ExitStack() as stack:
        tmp = stack.enter_context(tempfile.TemporaryDirectory(prefix="bench-table-"))
        trees: list[tuple[str, Path]] = [("this tree", ROOT)]
        if not args.no_baseline:
            trees.append((f"{args.baseline} ({commit})",
                          stack.enter_context(checkout(args.baseline))))
        saved: dict[str, Path] = {}
        for resolution in res:
            for backend in ("numpy", "numba") if resolution == numpy_res else ("numba",):
                for code, tree in trees:
                    save = ""
                    if resolution == args.resolution and backend == "numba":
                        save = str(Path(tmp) / f"table-{len(saved)}.npz")
                        saved[f"{resolution} {code}"] = Path(save)
                    print(f"building {resolution} on {backend}, {code} ...", flush=True)
                    r = build(resolution, backend, args.wrist, tree, save)
                    r["code"] = code
                    rows.append(r)
        acc = accuracy(saved, args.wrist, args.targets, args.seed) if args.targets else []
        nodes = node_differences(saved)
    print(f"\ntable build ({args.wrist or 'built-in wrist.yaml'}); wall and CPU time of the "
          "build in a fresh interpreter")
    print(f"{'resolution':>10s} {'backend':8s} {'code':24s} {'columns':>7s} {'reach':>6s} "
          f"{'build s':>8s} {'CPU s':>8s} {'s/column':>9s} {'base/tree':>9s}")
    for r in rows:
        base = [b for b in rows if b is not r and b["resolution"] == r["resolution"]
                and b["backend"] == r["backend"]]
        ratio = (f"{base[0]['build_s'] / r['build_s']:8.1f}x"
                 if base and r["code"] == "this tree" else "")
        print(f"{r['resolution']:>10s} {r['backend']:8s} {r['code']:24s} {r['columns']:7d} "
              f"{r['reachable']:6d} {r['build_s']:8.2f} {r['cpu_s']:8.2f} "
              f"{r['build_s'] / r['columns']:9.4f} {ratio:>9s}")
    if acc:
        print(f"\ntable vs exact at {args.resolution}, {args.targets} seeded targets "
              f"(seed {args.seed}, tilt <= 30 deg)")
        print(f"{'table':34s} {'ori max deg':>11s} {'ori rms deg':>11s} {'K max %':>8s} "
              f"{'K rms %':>8s} {'fail':>5s}")
        for a in acc:
            print(f"{a['label']:34s} {a['orientation_max_deg']:11.5f} "
                  f"{a['orientation_rms_deg']:11.5f} {a['stiffness_max_pct']:8.4f} "
                  f"{a['stiffness_rms_pct']:8.4f} {a['failures']:5d}")
    if nodes is not None:
        d = nodes["max_abs_diff_fields"]
        motors = ", ".join(f"{x:.2g}" for x in d[:-1])
        print(f"\nnodes, {nodes['tables'][0]} vs {nodes['tables'][1]}, on the "
              f"{nodes['columns_both']} columns both reach (same axes: {nodes['same_axes']}): "
              f"max |difference| motors [{motors}] (rad, rad, m), log K {d[-1]:.2g}; "
              f"binding differs in {nodes['binding_differs']} columns; reached by one only: "
              f"{nodes['only_in'][0]} / {nodes['only_in'][1]}")
    load = os.getloadavg()
    print(f"target: default resolution <= 10 s; load average {load[0]:.2f} {load[1]:.2f} "
          f"{load[2]:.2f}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"rows": rows, "accuracy": acc, "nodes": nodes,
                               "load_average": list(load)}, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
