"""``wristctl paper``: the paper's section-4 experiments and the §5.2 sag on the model.

Prints, per reported number, the paper's value, the model's, their ratio and whether
the model is within the target; ``--json`` for machines, ``--plot DIR`` for Figure
5/6/7/9/10-style images.  Stiffness numbers of §4.3 are read as N/cm (see
:mod:`wristctl.paper`).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from wristctl.cli.commands import command_help
from wristctl.cli.common import print_json


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``paper`` subcommand."""
    p = sub.add_parser(
        "paper",
        help=command_help("paper"),
        description=(
            "Run the cone of eq. 9 (Table 1/2 drive parameters), the single and double "
            "antagonistic limits, the axial and radial stiffness over rest lengths 35 -> 10 mm "
            "(loaded at the palm centre), the range of motion against radial stiffness "
            "(Fig. 10) and the horizontal self-weight sag on the statics model, and print the "
            "paper's value, the model's, their ratio and the target side by side. Section "
            "4.3's stiffness labels are read as N/cm."
        ),
    )
    p.add_argument("--config", metavar="PATH",
                   help="wrist configuration (default: the built-in wrist.yaml, the identified "
                        "Table 2 model)")
    p.add_argument("--calibration", metavar="PATH", action="append", default=[],
                   help="overlay applied on top of the config (repeatable)")
    p.add_argument("--plot", metavar="DIR", help="write Fig. 5/6/7/9/10-style PNGs into DIR")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the PNGs an earlier --plot left in DIR")
    p.add_argument("--json", action="store_true", help="print the comparison as JSON (SI)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handle ``wristctl paper``; exit code 0 also when targets are missed (see table)."""
    from wristctl.paper import reproduce
    from wristctl.statics import WristModel

    if args.plot:  # before minutes of computing
        check_plot_dir(Path(args.plot), args.overwrite)
    # The default wrist.yaml is the identified Table 2 model (tools/identify_paper.py).
    model = WristModel.from_config(args.config, tuple(args.calibration))
    rep = reproduce(model, progress=None if args.json else _progress)
    rows = rep.rows()
    doc: dict[str, Any] = {"config": model.config.source, "rows": rows,
                           "stiffness_unit_note": "section 4.3 values read as N/cm",
                           "curves": curves(rep)}
    if args.plot:
        from wristctl.outputs import writing

        with writing(args.plot):
            doc["plots"] = [str(p) for p in plot(rep, Path(args.plot))]
    if args.json:
        print_json(doc)
        return 0
    print(f"configuration: {model.config.source}")
    print(f"{'quantity':44s} {'unit':>4s} {'paper':>10s} {'model':>10s} {'ratio':>7s} "
          f"{'target':>9s}  pass")
    for r in rows:
        ratio = "-" if r["ratio"] is None else f"{r['ratio']:.3f}"
        ok = {True: "yes", False: "NO", None: "-"}[r["pass"]]
        print(f"{r['label']:44s} {r['unit']:>4s} {_fmt(r['paper']):>10s} "
              f"{_fmt(r['model']):>10s} {ratio:>7s} {r['target']:>9s}  {ok}")
    judged = [r for r in rows if r["pass"] is not None]
    print(f"{sum(bool(r['pass']) for r in judged)} of {len(judged)} targets met; "
          "stiffness of section 4.3 read as N/cm (x100 N/m)")
    for p in doc.get("plots", []):
        print(f"plot written to {p}")
    return 0


def _progress(msg: str) -> None:
    print(f"... {msg}", file=sys.stderr, flush=True)


def _fmt(x: float | None) -> str:
    if x is None or not math.isfinite(x):
        return "n/a"
    return f"{x:.4g}" if abs(x) < 1e5 else f"{x:.3e}"


def curves(rep: Any) -> dict[str, Any]:
    """The experiments' curves as JSON-able lists (SI)."""
    return {
        "cone": {"time_s": rep.cone.time_s.tolist(),
                 "quaternion_wxyz": rep.cone.quaternions.tolist(),
                 "deflection_rad": rep.cone.deflection_rad.tolist(),
                 "palm_centre_m": rep.cone.centre_m.tolist()},
        "stiffness": {"rest_length_m": rep.sweep.rest_length_m.tolist(),
                      "axial_N_per_m": rep.sweep.axial_N_per_m.tolist(),
                      "radial_x_N_per_m": rep.sweep.radial_x_N_per_m.tolist(),
                      "radial_diag_N_per_m": rep.sweep.radial_diag_N_per_m.tolist(),
                      "active_contacts": [list(a) for a in rep.sweep.active_contacts]},
        "rom": {"rest_length_m": rep.rom.rest_length_m.tolist(),
                "radial_N_per_m": rep.rom.radial_N_per_m.tolist(),
                "rom_rad": rep.rom.rom_rad.tolist(), "binding": list(rep.rom.binding)},
        "limits": {"single_active_contacts": list(rep.single.active_contacts),
                   "double_active_contacts": list(rep.double.active_contacts)},
    }


PLOT_FILES = ("fig5_limits.png", "fig6_cone_trace.png", "fig7_quaternion.png",
              "fig9_stiffness.png", "fig10_rom_stiffness.png")
"""The images ``--plot DIR`` writes."""


def check_plot_dir(directory: Path, overwrite: bool) -> None:
    """Refuse, before the work, a ``--plot DIR`` that is a file, lies under a file or
    already holds the images (unless ``overwrite``).

    Raises
    ------
    UsageError
    """
    from wristctl.cli import UsageError
    from wristctl.outputs import check_output_file

    if directory.exists() and not directory.is_dir():
        raise UsageError(f"--plot {directory}: is a file; name a folder for the images "
                         f"({', '.join(PLOT_FILES)})")
    anchor = directory
    while not anchor.exists() and anchor != anchor.parent:
        anchor = anchor.parent
    if not anchor.is_dir():
        raise UsageError(f"--plot {directory}: {anchor} is a file, so the folder cannot be "
                         "created")
    if directory.is_dir():
        for name in PLOT_FILES:
            check_output_file(directory / name, overwrite=overwrite, suffixes=(".png",),
                              what="--plot")


def plot(rep: Any, directory: Path) -> list[Path]:
    """Fig. 5/6/7/9/10-style PNGs of a :class:`~wristctl.paper.Reproduction`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from wristctl.statics.picture import draw_equilibrium

    directory.mkdir(parents=True, exist_ok=True)
    out = []
    v = rep.values

    fig = plt.figure(figsize=(12, 5.6))
    tmax = max(float(rep.single.tensions.max()), float(rep.double.tensions.max()))
    for k, (eq, name) in enumerate(((rep.single, "single"), (rep.double, "double"))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        sm = draw_equilibrium(ax, eq, tension_max_N=tmax, title=(
            f"{name} antagonistic limit: {v[f'{name}_limit_deg']:.2f} deg "
            f"(paper {31.25 if name == 'single' else 33.65})"))
        ax.view_init(elev=12, azim=-60 if k == 0 else -15)
    fig.subplots_adjust(left=0.02, right=0.88, top=0.9, bottom=0.05, wspace=0.1)
    fig.colorbar(sm, cax=fig.add_axes((0.91, 0.2, 0.015, 0.6)), label="tension [N]")
    fig.savefig(directory / "fig5_limits.png", dpi=110)
    plt.close(fig)
    out.append(directory / "fig5_limits.png")

    c = rep.cone
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot(c.centre_m[:, 0] * 1e3, c.centre_m[:, 1] * 1e3, ".-")
    ax.set_aspect("equal")
    ax.set_xlabel("palm centre x [mm]")
    ax.set_ylabel("palm centre y [mm]")
    ax.set_title(f"cone of eq. 9: palm-centre trace (height std "
                 f"{v['cone_height_std_mm']:.3f} mm)", fontsize=9)
    ax.grid(True, alpha=0.3)
    out.append(_save(fig, directory / "fig6_cone_trace.png", plt))

    fig, ax = plt.subplots(figsize=(7, 4))
    for i, name in enumerate(("Q_w", "Q_x", "Q_y", "Q_z (twist)")):
        ax.plot(c.time_s, c.quaternions[:, i], label=name)
    ax.set_xlabel("time [s] (f = 2 rad/s, quasi-static)")
    ax.set_ylabel("palm quaternion")
    ax.set_title(f"cone: deflection {v['cone_deflection_deg']:.2f} ± "
                 f"{v['cone_deflection_std_deg']:.2f} deg (paper 32.54 ± 0.34)", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    out.append(_save(fig, directory / "fig7_quaternion.png", plt))

    s = rep.sweep
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    q = s.rest_length_m * 1e3
    a1.plot(q, s.axial_N_per_m, "o-", label="model")
    a1.plot([35, 10], [3677, 4647], "s--", label="paper (N/cm read)")
    a1.set_ylabel("axial stiffness [N/m]")
    a2.plot(q, s.radial_x_N_per_m, "o-", label="model, x")
    a2.plot(q, s.radial_diag_N_per_m, "^:", label="model, 45 deg")
    a2.plot([35, 10], [163, 1744], "s--", label="paper (N/cm read)")
    a2.set_ylabel("radial stiffness [N/m]")
    a2.set_yscale("log")
    for a in (a1, a2):
        a.set_xlabel("tendon rest length [mm]")
        a.invert_xaxis()
        a.legend(fontsize=8)
        a.grid(True, alpha=0.3)
    fig.suptitle("stiffness at the palm centre against rest length (Fig. 9)", fontsize=10)
    out.append(_save(fig, directory / "fig9_stiffness.png", plt))

    r = rep.rom
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(r.radial_N_per_m, np.degrees(r.rom_rad), "o-", label="model")
    for k, rom, b in zip(r.radial_N_per_m, np.degrees(r.rom_rad), r.binding, strict=True):
        ax.annotate(b, (k, rom), fontsize=6, xytext=(3, 3), textcoords="offset points")
    ax.plot([250, 1300], [30, 5], "s--", label="paper Fig. 10")
    ax.set_xscale("log")
    ax.set_xlabel("radial stiffness [N/m]")
    ax.set_ylabel("range of motion [deg]")
    ax.set_title("ROM against radial stiffness (Fig. 10)", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    out.append(_save(fig, directory / "fig10_rom_stiffness.png", plt))
    return out


def _save(fig: Any, path: Path, plt: Any) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
