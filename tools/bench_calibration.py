#!/usr/bin/env python3
"""Benchmark ``calibrate fit``: run time against identification error.

Dwells are made by the statics of a perturbed "true" mechanism
(``config/plants/perturbed.yaml``, the acceptance test's: screw gain −15 %, capstan
gains −8 % / +5 %, offsets 2.9°, −2.0°, 0.5 mm, springs +10 %, tendons halved) on
the sweep's motor grid, exact or with seeded Gaussian motion-capture noise.  Each
case is fitted with warm-started equilibria (what the tool does) and, as the
baseline in the same run, with every equilibrium solved cold from the assembly pose.
Reported: median wall time over the repeats, model evaluations, and the largest
error of the identified parameters (gains and stiffnesses in %, capstan offsets in
deg, the screw offset in mm).

Usage: ``python tools/bench_calibration.py [--repeat N] [--out FILE]``
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

from wristctl.calibration.dwells import Dwells
from wristctl.calibration.fit import FitOptions, FitResult, fit
from wristctl.config.paths import default_config_dir
from wristctl.config.wrist import load_wrist_config
from wristctl.testing.dwells import synthetic_dwells

PLANT = default_config_dir() / "plants" / "perturbed.yaml"
TRUTH = {"M1.gain": 0.92, "M2.gain": 1.05, "M3.gain": 0.85, "springs.stiffness": 880.0,
         "tendons.stiffness": 10000.0, "springs.free_length": 0.015,
         "M1.zero_offset": 0.05, "M2.zero_offset": -0.035, "M3.zero_offset": 0.0005}
FITTED = ["M1.gain", "M2.gain", "M3.gain", "M1.zero_offset", "M2.zero_offset",
          "M3.zero_offset", "springs.stiffness", "tendons.stiffness", "springs.free_length"]


def make_dwells(n: int, levels: tuple[float, ...], noise_deg: float, noise_mm: float,
                seed: int) -> Dwells:
    """Dwell means a pose measurement of the true mechanism gives on an n × n grid."""
    unit = np.linspace(-1.0, 1.0, n)
    motors = np.array([[a * 0.6, b * 0.6, d] for d in levels for a in unit for b in unit])
    return synthetic_dwells(load_wrist_config(None, (PLANT,)), motors, noise_deg=noise_deg,
                            noise_mm=noise_mm, seed=seed,
                            source=f"grid {n}x{n}x{len(levels)}")


def errors(result: FitResult) -> dict[str, float]:
    """Largest error per parameter class: % for gains/stiffness, deg / mm for offsets."""
    rel, cap, screw = 0.0, 0.0, 0.0
    for p in result.identified:
        true = TRUTH[p.name]
        if p.name in ("M1.zero_offset", "M2.zero_offset"):
            cap = max(cap, abs(math.degrees(p.value - true)))
        elif p.name == "M3.zero_offset":
            screw = max(screw, abs(p.value - true) * 1e3)
        else:
            rel = max(rel, abs(p.value / true - 1.0) * 100.0)
    return {"max_rel_error_pct": rel, "capstan_offset_error_deg": cap,
            "screw_offset_error_mm": screw}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default="bench-results/bench_calibration.json")
    args = ap.parse_args()
    base = load_wrist_config()
    cases = [
        ("3x3x2 exact", 3, (-0.002, 0.004), 0.0, 0.0),
        ("3x3x2 noise 0.05", 3, (-0.002, 0.004), 0.05, 0.05),
        ("5x5x3 exact", 5, (-0.002, 0.002, 0.006), 0.0, 0.0),
        ("5x5x3 noise 0.05", 5, (-0.002, 0.002, 0.006), 0.05, 0.05),
    ]
    rows = []
    for name, n, levels, nd, nm in cases:
        data = make_dwells(n, levels, nd, nm, seed=7)
        row: dict = {"case": name, "dwells": len(data)}
        for label, warm in (("warm", True), ("cold", False)):
            times, result = [], None
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                result = fit([data], base, options=FitOptions(min_dwells=8), names=FITTED,
                             warm_start=warm)
                times.append(time.perf_counter() - t0)
            row[label] = {"median_s": float(np.median(times)), "times_s": times,
                          "evaluations": result.evaluations,
                          "residual_after_deg": result.after.orientation_rms_deg,
                          **errors(result)}
        row["speed_up"] = row["cold"]["median_s"] / row["warm"]["median_s"]
        rows.append(row)
        print(f"  {name}: warm {row['warm']['median_s']:.2f} s, cold "
              f"{row['cold']['median_s']:.2f} s", file=sys.stderr)
    print("| case | dwells | warm median s | cold median s | speed-up | evaluations | "
          "max rel. error % | capstan offset err ° | screw offset err mm | residual rms ° |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        w = r["warm"]
        print(f"| {r['case']} | {r['dwells']} | {w['median_s']:.2f} | {r['cold']['median_s']:.2f}"
              f" | {r['speed_up']:.1f}× | {w['evaluations']} | {w['max_rel_error_pct']:.3g} | "
              f"{w['capstan_offset_error_deg']:.2g} | {w['screw_offset_error_mm']:.2g} | "
              f"{w['residual_after_deg']:.3g} |")
    agree = all(abs(r["warm"]["max_rel_error_pct"] - r["cold"]["max_rel_error_pct"]) < 0.05
                for r in rows)
    print(f"warm and cold starts reach the same estimates: {agree}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"machine": platform.platform(), "python": sys.version,
                               "repeat": args.repeat, "rows": rows}, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
