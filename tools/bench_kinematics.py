"""Benchmark the inverse-kinematics methods against ``exact`` (not a timed test).

Draws seeded random reachable targets (forward solves of random motor states that
satisfy every constraint), solves each with every method through the fast path
:meth:`InverseKinematics.motors` (timed), then runs the forward statics at the
returned motors (untimed) to measure the orientation error against the exact
solution [deg] and the stiffness error against the target [%].  Prints a table,
writes JSON and draws run time against error (the Pareto front) as a PNG.

    python tools/bench_kinematics.py --targets 1000 --out bench_kinematics
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from wristctl.errors import WristError
from wristctl.kinematics import InverseKinematics, TableResolution
from wristctl.kinematics.exact import NoSolution
from wristctl.kinematics.table import KinematicsTable
from wristctl.statics import WristModel
from wristctl.statics.rotations import angle_between

RESOLUTIONS = ((9, 9), (17, 17), (33, 25))


def draw_targets(ik: InverseKinematics, n: int, max_tilt_rad: float, seed: int
                 ) -> list[tuple[np.ndarray, float]]:
    """``n`` reachable ``(tilt [rad], K [N/m])`` pairs from random feasible motor states."""
    rng = np.random.default_rng(seed)
    solver = ik.exact
    zero = solver.stiffness_range(np.zeros(2))
    th = 1.25 * max_tilt_rad / 0.4  # the capstans tilt the palm ~0.4 rad per rad
    out: list[tuple[np.ndarray, float]] = []
    while len(out) < n:
        m = np.array([rng.uniform(-th, th), rng.uniform(-th, th),
                      rng.uniform(zero.d3_min_m, zero.d3_max_m)])
        try:
            st = solver.reach(m, solver.neutral)
        except NoSolution:
            continue
        if solver.score(st) < 1e-3 or np.max(np.abs(st.tilt)) > max_tilt_rad:
            continue
        out.append((st.tilt.copy(), math.exp(st.log_k)))
    return out


def run_method(ik: InverseKinematics, method: str, targets: list[tuple[np.ndarray, float]],
               reference: list[np.ndarray | None]) -> dict[str, Any]:
    """Time ``ik.motors`` per target and measure its errors on the forward statics."""
    times, motors = [], []
    for tilt, k in targets:
        t0 = time.perf_counter()
        try:
            m, _ = ik.motors(tilt, k, method=method)
        except WristError as exc:  # unreachable: a benchmark result, counted
            m = exc
        times.append(time.perf_counter() - t0)
        motors.append(m)
    ori, stiff, failures = [], [], 0
    start = ik.exact.neutral
    for (_tilt, k), m, ref in zip(targets, motors, reference, strict=True):
        if isinstance(m, Exception) or ref is None:
            failures += 1
            continue
        try:
            st = ik.exact.reach(m, start)
        except NoSolution:
            failures += 1
            continue
        start = st
        ori.append(math.degrees(angle_between(st.eq.palm_quaternion, ref)))
        stiff.append(100.0 * (math.exp(st.log_k) / k - 1.0))
    t = np.array(times) * 1e6
    o, s = np.array(ori), np.array(stiff)
    return {
        "method": method,
        "calls": len(targets),
        "failures": failures,
        "median_us": float(np.median(t)),
        "p99_us": float(np.percentile(t, 99)),
        "orientation_max_deg": float(o.max()) if o.size else math.nan,
        "orientation_rms_deg": float(np.sqrt(np.mean(o**2))) if o.size else math.nan,
        "stiffness_max_pct": float(np.abs(s).max()) if s.size else math.nan,
        "stiffness_rms_pct": float(np.sqrt(np.mean(s**2))) if s.size else math.nan,
    }


def nearest_neighbour_order(targets: list[tuple[np.ndarray, float]]) -> list[int]:
    """A greedy path through the targets (tilt and log K scaled alike)."""
    pts = np.array([[t[0], t[1], 0.3 * math.log(k)] for t, k in targets])
    left = list(range(1, len(pts)))
    order = [0]
    while left:
        d = np.linalg.norm(pts[left] - pts[order[-1]], axis=1)
        order.append(left.pop(int(np.argmin(d))))
    return order


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    """Run time against orientation and stiffness error (log-log), one point per row."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot (pip install matplotlib)", file=sys.stderr)
        return
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    for ax, key, label in ((axes[0], "orientation_max_deg", "max orientation error [deg]"),
                           (axes[1], "stiffness_max_pct", "max stiffness error [%]")):
        for r in rows:
            y = max(r[key], 1e-9)
            ax.loglog(r["median_us"], y, "o")
            ax.annotate(r["label"], (r["median_us"], y), textcoords="offset points",
                        xytext=(4, 4), fontsize=8)
        ax.set_xlabel("median time per call [µs]")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle("wristctl inverse kinematics: run time vs error (vs exact)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


class LinearUTable(KinematicsTable):
    """The baseline: linear interpolation along the stiffness axis ``u`` (the table
    interpolates with PCHIP; linear cost up to 1.5 % in stiffness)."""

    def _along_u(self, lk, motors, target, u_lo, u_hi):
        u = self.u_axis
        us = min(max(float(np.interp(target, lk, u)), u_lo), u_hi)  # log K rises along u
        i = min(int(np.searchsorted(u, us, side="right")) - 1, u.size - 2)
        w = (us - u[i]) / (u[i + 1] - u[i])
        return (1.0 - w) * motors[:, i] + w * motors[:, i + 1]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--targets", type=int, default=1000)
    p.add_argument("--seed", type=int, default=12345)
    p.add_argument("--max-tilt-deg", type=float, default=30.0)
    p.add_argument("--cache-dir", default=None, help="table cache (default: wristctl's)")
    p.add_argument("--resolutions", default=",".join(f"{a}x{b}" for a, b in RESOLUTIONS),
                   help="table resolutions n_tilt x n_u, comma separated")
    p.add_argument("--out", default="bench_kinematics", help="output prefix (.json, .png)")
    args = p.parse_args(argv)
    model = WristModel.from_config()
    ik = InverseKinematics(model, cache_directory=args.cache_dir)
    targets = draw_targets(ik, args.targets, math.radians(args.max_tilt_deg), args.seed)
    # Reference: exact, checked, along a nearest-neighbour path (warm starts).
    reference: list[np.ndarray | None] = [None] * len(targets)
    for i in nearest_neighbour_order(targets):
        tilt, k = targets[i]
        try:
            reference[i] = ik.solve(tilt, k).quaternion
        except WristError:  # counted as a failure of the reference
            reference[i] = None
    rows = []
    r = run_method(ik, "exact", targets, reference)
    r["label"] = "exact (random order, warm)"
    rows.append(r)
    order = nearest_neighbour_order(targets)
    r = run_method(ik, "exact", [targets[i] for i in order], [reference[i] for i in order])
    r["label"] = "exact (path order, warm)"
    rows.append(r)
    for spec in args.resolutions.split(","):
        a, b = (int(x) for x in spec.lower().split("x"))
        tik = InverseKinematics(model, cache_directory=args.cache_dir,
                                table_resolution=TableResolution(a, b))
        t0 = time.perf_counter()
        table = tik.table
        loaded = time.perf_counter() - t0
        # Baseline first, same table: linear interpolation along the stiffness axis.
        table.__class__ = LinearUTable
        r = run_method(tik, "table", targets, reference)
        r["label"] = f"table {a}x{a}x{b} (linear u)"
        rows.append(r)
        table.__class__ = KinematicsTable
        r = run_method(tik, "table", targets, reference)
        r["label"] = f"table {a}x{a}x{b}"
        r["table_build_s"] = table.build_time_s
        r["table_load_s"] = loaded
        rows.append(r)
    _ = ik.linear  # fit outside the timing (about half a second, once)
    r = run_method(ik, "linear", targets, reference)
    r["label"] = "linear"
    rows.append(r)
    head = (f"{'method':28s} {'median µs':>10s} {'p99 µs':>10s} {'ori max°':>9s} "
            f"{'ori rms°':>9s} {'K max %':>8s} {'K rms %':>8s} {'fail':>5s}")
    print(f"{len(targets)} targets, tilt ≤ {args.max_tilt_deg}°, seed {args.seed}")
    print(head)
    for r in rows:
        print(f"{r['label']:28s} {r['median_us']:10.1f} {r['p99_us']:10.1f} "
              f"{r['orientation_max_deg']:9.2e} {r['orientation_rms_deg']:9.2e} "
              f"{r['stiffness_max_pct']:8.3f} {r['stiffness_rms_pct']:8.3f} {r['failures']:5d}")
    for r in rows:
        if "table_build_s" in r:
            print(f"{r['label']}: build {r['table_build_s']:.1f} s (this run loaded it in "
                  f"{r['table_load_s']:.2f} s)")
    out = Path(args.out)
    Path(f"{out}.json").write_text(json.dumps(
        {"targets": len(targets), "seed": args.seed, "max_tilt_deg": args.max_tilt_deg,
         "rows": rows}, indent=2))
    plot(rows, Path(f"{out}.png"))
    print(f"wrote {out}.json and {out}.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
