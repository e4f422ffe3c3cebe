#!/usr/bin/env python3
"""The default calibration chain on the virtual prototype, over scatter seeds.

For each seed the preset's scatter, sensor and motion-capture seeds are replaced by
it (a ``--plant`` overlay), and the user's chain runs with the DEFAULT settings
through the command line, as the README gives it:

    wristctl calibrate zero  --plant prototype --plant seed.yaml --record zero --out zero.yaml
    wristctl calibrate sweep --plant prototype --plant seed.yaml --calibration zero.yaml \
        --record sweep
    wristctl calibrate fit sweep --calibration zero.yaml --node-offsets --out fit.yaml --json
    wristctl run square --plant prototype --plant seed.yaml                    (before)
    wristctl run square --plant prototype --plant seed.yaml --calibration fit.yaml (after)

Per seed it reports the square's tracking error before and after (RMS and worst dwell
[deg]), the friction band homing measured per capstan (``zero.json``; "–" where the
secant centred within the tolerance), the fit's model evaluations, its pose residual
after the fit, the tilt correction's residual → cross-validated residual [deg] ("none"
where the fit wrote none), and a step that failed or a run that ended in a fault,
with its message.  Prints a Markdown table and
writes ``chain.json`` into ``--out``.  ``--settings FILE`` passes a settings overlay
to every step (e.g. a smaller sweep for a smoke test); the figures in
docs/performance.md use none.

Usage: ``python tools/bench_prototype_chain.py --seeds 1 2 3 [--out DIR] [--jobs N]``
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

WRISTCTL = [sys.executable, "-m", "wristctl"]


class StepFailed(RuntimeError):
    """A step of the chain exited non-zero (its last stderr line is the message)."""

    def __init__(self, step: str, message: str) -> None:
        super().__init__(f"{step}: {message}")
        self.step = step
        self.message = message


def _run(step: str, args: list[str], cwd: Path, check: bool = True) -> str:
    done = subprocess.run([*WRISTCTL, *args], cwd=cwd, capture_output=True, text=True,
                          check=False)
    (cwd / f"{step}.err").write_text(done.stderr, encoding="utf-8")
    if check and done.returncode != 0:
        lines = [ln for ln in done.stderr.splitlines() if ln.strip()]
        raise StepFailed(step, lines[-1] if lines else f"exit {done.returncode}")
    return done.stdout


def _tracking(summary: dict[str, Any]) -> dict[str, Any]:
    t = summary.get("tracking_error_deg") or {}
    return {"rms_deg": t.get("rms"), "max_at_dwell_deg": t.get("max_at_dwell"),
            "dwells": len(t.get("at_dwell", [])), "final_state": summary["final_state"],
            "faults": [f"at {f['t_s']:.3f} s: {f['detail']}" for f in summary["faults"]]}


def chain(seed: int, root: Path, settings: Path | None = None) -> dict[str, Any]:
    """Run the chain for one scatter seed in ``root/s<seed>``; its numbers."""
    d = root / f"s{seed}"
    d.mkdir(parents=True, exist_ok=True)
    (d / "seed.yaml").write_text(
        f"rig:\n  scatter:\n    seed: {seed}\nsensors:\n  seed: {seed}\n"
        f"mocap:\n  seed: {seed}\n", encoding="utf-8")
    plant = ["--plant", "prototype", "--plant", "seed.yaml"]
    st = [] if settings is None else ["--settings", str(settings.resolve())]
    row: dict[str, Any] = {"seed": seed, "failed": None}
    # Before calibration first: it needs nothing from the chain.
    row["before"] = _tracking(json.loads(_run("before", ["run", "square", *plant, "--json"],
                                              d, check=False)))
    try:
        _run("zero", ["calibrate", "zero", *plant, *st, "--record", "zero", "--out",
                      "zero.yaml", "--overwrite"], d)
        centres = json.loads((d / "zero" / "zero.json").read_text("utf-8"))["centres"]
        row["homing_band_rad"] = {n: c.get("friction_band_rad") for n, c in centres.items()}
        row["homing_moves"] = {n: c["moves"] for n, c in centres.items()}
        _run("sweep", ["calibrate", "sweep", *plant, *st, "--calibration", "zero.yaml",
                       "--record", "sweep", "--overwrite"], d)
        report = json.loads(_run("fit", ["calibrate", "fit", "sweep", *st, "--calibration",
                                         "zero.yaml", "--node-offsets", "--out", "fit.yaml",
                                         "--overwrite", "--json"], d))
        row["fit_evaluations"] = report["evaluations"]
        row["fit_residual_after_deg"] = report["residual_after"]["orientation_rms_deg"]
        row["fit_parameters"] = {p["name"]: p["value"] for p in report["parameters"]
                                 if p["status"] == "identified"}
        row["tilt_correction"] = report.get("tilt_correction")
        row["after"] = _tracking(json.loads(_run(
            "after", ["run", "square", *plant, "--calibration", "fit.yaml", "--json"], d,
            check=False)))
    except StepFailed as exc:
        row["failed"] = {"step": exc.step, "message": exc.message}
    return row


def _deg(v: float | None) -> str:
    return "–" if v is None else f"{v:.3f}"


def _run_text(r: dict[str, Any] | None) -> str:
    if r is None:
        return "–"
    text = f"{_deg(r['rms_deg'])} / {_deg(r['max_at_dwell_deg'])}"
    if r["faults"]:
        text += f" (FAULT: {r['faults'][0]})"
    return text


def _correction_text(c: dict[str, Any] | None) -> str:
    """Tilt correction: residual → cross-validated residual [deg], or none."""
    if not c or not c.get("fitted"):
        return "–"
    section = c.get("section")
    if section is None:
        return f"none ({math.degrees(c['residual_rms_rad']):.3f})"
    return (f"{math.degrees(section['residual_rms_rad']):.3f} → "
            f"{math.degrees(section['cv_rms_rad']):.3f}")


def table(rows: list[dict[str, Any]]) -> str:
    """The Markdown table of :func:`chain` rows."""
    out = ["| seed | before rms / worst dwell [deg] | after rms / worst dwell [deg] | "
           "homing band M1, M2 [deg] | fit evaluations | fit residual after [deg] | "
           "tilt correction: residual → CV [deg] |",
           "|---|---|---|---|---|---|---|"]
    for r in rows:
        bands = r.get("homing_band_rad")
        band = "–" if bands is None else ", ".join(
            "–" if v is None else f"{math.degrees(v):.3f}" for v in bands.values())
        after = _run_text(r.get("after"))
        if r["failed"]:
            after = f"{r['failed']['step']} failed: {r['failed']['message']}"
        res = r.get("fit_residual_after_deg")
        out.append(f"| {r['seed']} | {_run_text(r['before'])} | {after} | {band} | "
                   f"{r.get('fit_evaluations', '–')} | {_deg(res)} | "
                   f"{_correction_text(r.get('tilt_correction'))} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", required=True,
                    help="scatter / sensor / motion-capture seeds of the prototype")
    ap.add_argument("--out", type=Path, default=Path("bench-results/prototype_chain"),
                    help="working folder; chain.json goes here")
    ap.add_argument("--settings", type=Path, default=None,
                    help="a calibration.yaml overlay for every step (default: none)")
    ap.add_argument("--jobs", type=int, default=1, help="seeds run at once (default 1)")
    args = ap.parse_args(argv)
    if args.jobs < 1:
        ap.error(f"--jobs must be >= 1, got {args.jobs}")
    if any(s < 0 for s in args.seeds):
        ap.error(f"--seeds must be >= 0, got {args.seeds}")
    if args.settings is not None and not args.settings.is_file():
        ap.error(f"--settings {args.settings}: no such file")
    args.out.mkdir(parents=True, exist_ok=True)
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(lambda s: chain(s, args.out, args.settings), args.seeds))
    print(table(rows))
    (args.out / "chain.json").write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {args.out / 'chain.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
