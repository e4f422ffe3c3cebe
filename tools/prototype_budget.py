#!/usr/bin/env python3
"""Calibrate against the virtual prototype, one effect at a time: the residual budget.

For the full ``prototype`` preset and for variants that keep only one of its effects
(frame compliance, friction, element and node scatter, transmission gain and zero
scatter, sensor and motion-capture noise), run the
user's chain exactly as docs/prototype.md gives it, through the command line:

    wristctl calibrate zero  --plant prototype [--sim VARIANT] --out zero.yaml
    wristctl calibrate sweep --plant prototype [--sim VARIANT] --calibration zero.yaml \
        --record sweep
    wristctl calibrate fit sweep --calibration zero.yaml --node-offsets --out fit.yaml
    wristctl run square --plant prototype [--sim VARIANT]                       (uncalibrated)
    wristctl run square --plant prototype [--sim VARIANT] --calibration fit.yaml (calibrated)

with one change to ``calibration.yaml`` (``--settings``): the capstans' centring
tolerance ``zero.tilt_tolerance_rad`` is 0.002 rad (0.11°) instead of 0.0002, and
``zero.max_centring_steps`` 20, as when the budget in docs/performance.md was measured
(before homing measured the friction band itself; the defaults now calibrate the
prototype too: ``tools/bench_prototype_chain.py``); and report the square's tracking error
(RMS and worst dwell) before and after, the fit's pose residual, and the effective
friction band the fit's residual shows (:mod:`wristctl.calibration.hysteresis`).
Prints a Markdown table and writes JSON.

Usage: ``python tools/prototype_budget.py [--out DIR] [--only NAME ...]``
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import yaml

from wristctl.paths import default_config_file

WRISTCTL = [sys.executable, "-m", "wristctl"]

_OFF = {
    "compliance": {"rig": {"frame_compliance": {"tendon_fraction": 0.0, "shared_fraction": 0.0}}},
    "friction": {"rig": {"friction": {"coefficient": 0.0}}},
    "scatter": {"rig": {"scatter": {"spring_stiffness_fraction": 0.0,
                                    "tendon_stiffness_fraction": 0.0,
                                    "node_position_std_m": 0.0}}},
    "transmission": {"rig": {"scatter": {"gain_fraction": 0.0, "capstan_zero_std_rad": 0.0,
                                         "screw_zero_std_m": 0.0}}},
    "noise": {"sensors": {"encoder_counts_per_rev": 0, "iq_noise_std_A": 0.0},
              "mocap": {"latency_s": 0.0, "position_noise_std_m": 0.0,
                        "orientation_noise_std_rad": 0.0}},
}


def _merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(out.get(k, {}), v) if isinstance(v, dict) else v
    return out


def variants() -> dict[str, dict]:
    """Sim overlays on top of the preset: the full preset, and each effect alone."""
    out: dict[str, dict] = {"full": {}}
    for keep in _OFF:
        doc: dict = {}
        for name, off in _OFF.items():
            if name != keep:
                doc = _merge(doc, off)
        out[f"{keep} only"] = doc
    return out


def _run(args: list[str], cwd: Path) -> str:
    done = subprocess.run([*WRISTCTL, *args], cwd=cwd, capture_output=True, text=True,
                          check=False)
    if done.returncode != 0:
        raise RuntimeError(f"wristctl {' '.join(args)} failed:\n{done.stderr[-2000:]}")
    return done.stdout


def chain(name: str, overlay: dict, root: Path) -> dict:
    """The calibration chain on one variant; returns its numbers."""
    d = root / name.replace(" ", "_")
    d.mkdir(parents=True, exist_ok=True)
    settings = yaml.safe_load(default_config_file("calibration.yaml").read_text("utf-8"))
    settings["zero"].update(tilt_tolerance_rad=0.002, max_centring_steps=20)
    (d / "calibration.yaml").write_text(yaml.safe_dump(settings), encoding="utf-8")
    plant = ["--plant", "prototype"]
    st = ["--settings", "calibration.yaml"]
    if overlay:
        (d / "variant.yaml").write_text(yaml.safe_dump(overlay), encoding="utf-8")
        plant += ["--sim", "variant.yaml"]
    _run(["calibrate", "zero", *plant, *st, "--out", "zero.yaml", "--overwrite"], d)
    _run(["calibrate", "sweep", *plant, *st, "--calibration", "zero.yaml", "--record", "sweep",
          "--overwrite"], d)
    report = json.loads(_run(["calibrate", "fit", "sweep", "--calibration", "zero.yaml",
                              *st,
                              "--node-offsets", "--out", "fit.yaml", "--overwrite", "--json"],
                             d))
    runs = {}
    for label, cal in (("uncalibrated", []), ("calibrated", ["--calibration", "fit.yaml"])):
        s = json.loads(_run(["run", "square", *plant, *cal, "--json", "--record", label,
                             "--overwrite"], d))
        t = s["tracking_error_deg"]
        runs[label] = {"rms_deg": t["rms"], "max_at_dwell_deg": t["max_at_dwell"],
                       "at_dwell_deg": t["at_dwell"]}
    return {"variant": name, "overlay": overlay, **runs, "friction_band": bands(d),
            "fit_residual_before_deg": report["residual_before"]["orientation_rms_deg"],
            "fit_residual_after_deg": report["residual_after"]["orientation_rms_deg"],
            "fit_position_after_mm": report["residual_after"]["position_rms_mm"]}


def bands(d: Path) -> list[dict]:
    """The effective friction band of the sweep in ``d`` under its fit ``d/fit.yaml``."""
    from dataclasses import asdict

    from wristctl.calibration.dwells import extract_dwells
    from wristctl.calibration.hysteresis import friction_band
    from wristctl.config.wrist import load_wrist_config
    from wristctl.kinematics.actuation import ActuationMap

    config = load_wrist_config(None, (d / "fit.yaml",))
    amap = ActuationMap.from_config(config)
    dwells = extract_dwells(d / "sweep", amap.motor_names, amap.motor_kinds,
                            config.gravity_m_s2)
    return [asdict(b) for b in friction_band(dwells, config)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench-results/prototype_budget")
    ap.add_argument("--only", nargs="*", help="variant names to run (default: all)")
    args = ap.parse_args(argv)
    root = Path(args.out).resolve()
    rows = []
    for name, overlay in variants().items():
        if args.only and name not in args.only:
            continue
        rows.append(chain(name, overlay, root))
        r = rows[-1]
        print(f"  {name}: square rms {r['uncalibrated']['rms_deg']:.3f} -> "
              f"{r['calibrated']['rms_deg']:.3f} deg", file=sys.stderr, flush=True)
    print("| plant | square RMS uncal. ° | worst dwell uncal. ° | square RMS cal. ° | "
          "worst dwell cal. ° | fit residual before → after ° | friction band M1, M2 ° "
          "(share of residual) |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        u, c = r["uncalibrated"], r["calibrated"]
        print(f"| {r['variant']} | {u['rms_deg']:.3f} | {u['max_at_dwell_deg']:.3f} | "
              f"{c['rms_deg']:.3f} | {c['max_at_dwell_deg']:.3f} | "
              f"{r['fit_residual_before_deg']:.3f} → {r['fit_residual_after_deg']:.3f} | "
              + ", ".join(f"{b['half_width_deg']:.3f} ± {b['half_width_std_deg']:.3f} "
                          f"({b['explained']:.0%})" for b in r["friction_band"]) + " |")
    root.mkdir(parents=True, exist_ok=True)
    (root / "budget.json").write_text(json.dumps(rows, indent=2), encoding="utf-8")
    print(f"wrote {root / 'budget.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
