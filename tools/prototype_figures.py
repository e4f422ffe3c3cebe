#!/usr/bin/env python3
"""Figures of the paper's three prototype observations on the ``prototype`` preset.

Homes the virtual prototype (``calibrate zero``: a user always does, and the power-on
zero offsets would otherwise hide everything else), then runs ``stiffen``, ``wave``
and ``square`` on it with that zero calibration (recording each),
draws them with ``wristctl plot`` (commanded dashed, measured solid, the model at
the measured motors dotted, as Fig. 13 sets prototype against simulation) and copies
the three panels that show the observations into ``--out``:

* ``stiffen_displacement.png`` — each stiffening step falls short of the model, more
  with every contraction (Fig. 13 a);
* ``wave_rotation.png`` — the wave's amplitude is smaller than commanded and reverses
  late at the limits (Fig. 13 g);
* ``square_rotation.png`` — where one tilt holds while the other moves, it drifts:
  tilted plateaus (Fig. 13 c).

It also prints the numbers of :mod:`wristctl.observations` for each.

Usage: ``python tools/prototype_figures.py [--out docs/prototype] [--work DIR]``
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

from wristctl import observations as ob
from wristctl.calibration.overlay import write_overlay
from wristctl.calibration.settings import load_calibration_settings
from wristctl.calibration.zero import zero_session
from wristctl.figures.run import plot_recording
from wristctl.recordings import read_telemetry
from wristctl.session import run_scene
from wristctl.sim.presets import split_plant, virtual_sim_config

PANELS = {"stiffen": "displacement", "wave": "rotation", "square": "rotation"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/prototype")
    ap.add_argument("--work", help="keep the recordings here (default: a temporary folder)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="prototype-"))
    wrist, sims = split_plant(["prototype"])
    sim = virtual_sim_config(sims)
    # Centring within 0.002 rad: the default 0.0002 is narrower than the friction band.
    zero = zero_session(sim=sim, settings=dataclasses.replace(
        load_calibration_settings().zero, tilt_tolerance_rad=0.002, max_centring_steps=20))
    zero_file = write_overlay(work / "zero.yaml", zero.overlay(),
                              ["zero offsets of the virtual prototype"])
    for scene, panel in PANELS.items():
        d = work / scene
        shutil.rmtree(d, ignore_errors=True)
        summary = run_scene(scene, record_dir=d, plant=wrist, sim=sim, handle_signals=False,
                            calibration=[zero_file])
        plot_recording(d)
        shutil.copy(d / f"{panel}.png", out / f"{scene}_{panel}.png")
        model, actuation = ob.model_for_recording(d)
        tr = ob.traces(read_telemetry(d / "telemetry.csv"), model, actuation)
        t = summary["tracking_error_deg"]
        print(f"{scene}: tracking rms {t['rms']:.3f} deg, worst dwell {t['max_at_dwell']:.3f} deg")
        if scene == "stiffen":
            r = ob.stiffen_shortfall(tr, 4)
            print(f"  steps measured {np.round(r.measured_steps_mm, 3)} mm, model "
                  f"{np.round(r.model_steps_mm, 3)} mm, accumulated gap {np.round(r.gap_mm, 3)} mm")
        elif scene == "wave":
            r = ob.wave_response(tr, axis=1)
            p2p = np.abs(np.diff(r.measured_deg)) / np.abs(np.diff(r.commanded_deg))
            print(f"  peak-to-peak measured/commanded {np.round(p2p, 3)}; lag at the limits "
                  f"{np.round(r.limit_lag_s, 3)} s")
        else:
            print(f"  plateau drift {np.round(ob.plateau_tilt(tr), 4)} deg/deg")
        print(f"  wrote {out / f'{scene}_{panel}.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
