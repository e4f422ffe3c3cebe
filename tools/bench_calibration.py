#!/usr/bin/env python3
"""Benchmark ``calibrate fit``: run time against identification error.

Dwells are made by the statics of a perturbed "true" mechanism
(``config/plants/perturbed.yaml``, the acceptance test's: screw gain −15 %, capstan
gains −8 % / +5 %, offsets 2.9°, −2.0°, 0.5 mm, springs +10 %, tendons −20 %) on
the sweep's motor grid, exact or with seeded Gaussian motion-capture noise.  Each
case is fitted with the tool's path (the model arrays patched from the parameters,
all dwells of a recording solved in one compiled kernel call, the Jacobian through
the equilibria) and, as the baseline in the same run, with the previous path: the
configuration re-parsed for every evaluation and a forward-difference Jacobian, one
batch solve per parameter (the fit's fallback for overlays the patch does not read,
forced here by a subclass that overrides the private ``PoseModel._arrays`` and is
swapped into ``wristctl.calibration.fit`` for the previous path's fits: the fallback
has no public switch, and none is added for a benchmark).
Reported: median wall and CPU time over the repeats, model evaluations, the largest
error of the identified parameters (gains and stiffnesses in %, capstan offsets in
deg, the screw offset in mm), and the largest difference between the two paths'
values (relative to each parameter's scale) and uncertainties (relative).

Usage: ``python tools/bench_calibration.py [--repeat N] [--cases N] [--out FILE]``
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from wristctl.calibration import fit as fit_module
from wristctl.calibration.dwells import Dwells
from wristctl.calibration.fit import FitOptions, FitResult, PoseModel, fit
from wristctl.calibration.parameters import catalogue, select
from wristctl.config.wrist import load_wrist_config
from wristctl.paths import default_config_dir
from wristctl.testing.dwells import synthetic_dwells

PLANT = default_config_dir() / "plants" / "perturbed.yaml"
FITTED = ["M1.gain", "M2.gain", "M3.gain", "M1.zero_offset", "M2.zero_offset",
          "M3.zero_offset", "springs.stiffness", "tendons.stiffness", "springs.free_length"]
#: The true values: the plant's own configured values of the fitted parameters.
TRUTH = {p.name: p.nominal for p in select(catalogue(load_wrist_config(None, (PLANT,))),
                                           FITTED)}


class ParsingPoseModel(PoseModel):
    """The previous path: every evaluation parses the overlaid configuration (no
    patched arrays), so the Jacobian is the forward difference of the residual."""

    def _arrays(self, values):
        return None


def run_fit(data: Dwells, base, previous: bool) -> FitResult:
    """One fit, on the tool's path or (``previous``) the previous one."""
    saved = fit_module.PoseModel
    if previous:
        fit_module.PoseModel = ParsingPoseModel
    try:
        return fit([data], base, options=FitOptions(min_dwells=8), names=FITTED)
    finally:
        fit_module.PoseModel = saved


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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="fits per case and path (default 3)")
    ap.add_argument("--cases", type=int, default=None,
                    help="run only the first N cases (smallest first; default all 4)")
    ap.add_argument("--out", default="bench-results/bench_calibration.json")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error(f"--repeat must be at least 1, got {args.repeat}")
    if args.cases is not None and not 1 <= args.cases <= 4:
        ap.error(f"--cases must be 1 to 4, got {args.cases}")
    base = load_wrist_config()
    cases = [
        ("3x3x2 exact", 3, (-0.002, 0.004), 0.0, 0.0),
        ("3x3x2 noise 0.05", 3, (-0.002, 0.004), 0.05, 0.05),
        ("5x5x3 exact", 5, (-0.002, 0.002, 0.006), 0.0, 0.0),
        ("5x5x3 noise 0.05", 5, (-0.002, 0.002, 0.006), 0.05, 0.05),
    ]
    rows = []
    for name, n, levels, nd, nm in cases[:args.cases]:
        data = make_dwells(n, levels, nd, nm, seed=7)
        row: dict = {"case": name, "dwells": len(data)}
        times_of: dict[str, list[float]] = {"new": [], "old": []}
        cpu_of: dict[str, list[float]] = {"new": [], "old": []}
        results: dict[str, FitResult] = {}
        for _ in range(args.repeat):  # alternating, so load changes hit both alike
            for label, previous in (("new", False), ("old", True)):
                t0, c0 = time.perf_counter(), time.process_time()
                results[label] = run_fit(data, base, previous)
                times_of[label].append(time.perf_counter() - t0)
                cpu_of[label].append(time.process_time() - c0)
        for label in ("new", "old"):
            times, result = times_of[label], results[label]
            row[label] = {"median_s": float(np.median(times)), "times_s": times,
                          "median_cpu_s": float(np.median(cpu_of[label])),
                          "evaluations": result.evaluations,
                          "residual_after_deg": result.after.orientation_rms_deg,
                          **errors(result)}
        row["speed_up"] = row["old"]["median_s"] / row["new"]["median_s"]
        new, old = results["new"], results["old"]
        pairs = list(zip(new.parameters, old.parameters, strict=True))
        scale = {p.name: p.scale for p in select(catalogue(base), FITTED)}
        row["same_verdicts"] = all(a.status == b.status for a, b in pairs)
        row["max_value_difference_per_scale"] = max(
            abs(a.value - b.value) / scale[a.name] for a, b in pairs)
        row["max_std_difference_rel"] = max(
            (abs(a.std - b.std) / b.std for a, b in pairs if a.std and b.std), default=0.0)
        rows.append(row)
        print(f"  {name}: new {row['new']['median_s']:.3f} s, previous "
              f"{row['old']['median_s']:.3f} s", file=sys.stderr)
    print("| case | dwells | new median s (CPU) | previous median s (CPU) | speed-up | "
          "evaluations new / previous | max rel. error % | capstan offset err ° | "
          "screw offset err mm | residual rms ° | new − previous: value / scale, "
          "σ (rel.), verdicts |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        w, o = r["new"], r["old"]
        print(f"| {r['case']} | {r['dwells']} | {w['median_s']:.3f} ({w['median_cpu_s']:.3f}) | "
              f"{o['median_s']:.3f} ({o['median_cpu_s']:.3f}) | {r['speed_up']:.1f}× | "
              f"{w['evaluations']} / {o['evaluations']} | "
              f"{w['max_rel_error_pct']:.3g} | {w['capstan_offset_error_deg']:.2g} | "
              f"{w['screw_offset_error_mm']:.2g} | {w['residual_after_deg']:.3g} | "
              f"{r['max_value_difference_per_scale']:.1e}, {r['max_std_difference_rel']:.1e}, "
              f"{'same' if r['same_verdicts'] else 'DIFFERENT'} |")
    print(f"target: default fit (5x5x3) ≤ 0.5 s; load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"machine": platform.platform(), "python": sys.version,
                               "repeat": args.repeat, "rows": rows}, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
