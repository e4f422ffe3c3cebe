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
    p.add_argument("--friction", metavar="MU", type=float, default=None,
                   help="run the experiments with Coulomb friction MU >= 0 at the contacts "
                        "(contact.friction_coefficient; solved on the numpy reference, "
                        "slower)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handle ``wristctl paper``; exit code 0 also when targets are missed (see table)."""
    from wristctl.paper import reproduce
    from wristctl.statics import WristModel

    if args.plot:  # before minutes of computing
        check_plot_dir(Path(args.plot), args.overwrite)
    # The default wrist.yaml is the identified Table 2 model (tools/identify_paper.py).
    model = WristModel.from_config(args.config, tuple(args.calibration))
    if args.friction is not None:
        model = WristModel.from_wrist_config(with_friction(model.config, args.friction))
    rep = reproduce(model, progress=None if args.json else _progress)
    rows = rep.rows()
    contact = model.config.contact
    doc: dict[str, Any] = {"config": model.config.source, "rows": rows,
                           "friction_coefficient": contact.friction_coefficient
                           if contact is not None else None,
                           "stiffness_unit_note": "section 4.3 values read as N/cm",
                           "curves": curves(rep)}
    if args.plot:
        from wristctl.figures.paper import paper_figures
        from wristctl.outputs import writing

        with writing(args.plot):
            doc["plots"] = [str(p) for p in paper_figures(rep, Path(args.plot))]
    if args.json:
        print_json(doc)
        return 0
    print(f"configuration: {model.config.source}")
    if contact is not None and contact.friction_coefficient > 0.0:
        print(f"contact friction: mu = {contact.friction_coefficient:g}, full slip at "
              f"{contact.friction_slip_m * 1e3:g} mm")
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


def with_friction(config: Any, mu: float) -> Any:
    """``config`` (a :class:`~wristctl.config.wrist.WristConfig`) with
    ``contact.friction_coefficient = mu``, validated as the file would be.

    Raises
    ------
    UsageError
        The configuration has no ``contact`` section.
    ConfigError
        ``mu`` is not allowed (negative, not finite), naming the key.
    """
    import copy

    from wristctl.cli import UsageError
    from wristctl.config import Where
    from wristctl.config.wrist import parse_wrist_config

    doc = copy.deepcopy(dict(config.raw))
    if "contact" not in doc:
        raise UsageError(f"--friction {mu:g}: {config.source} has no contact section, so "
                         "there is no contact to carry friction")
    doc["contact"] = {**doc["contact"], "friction_coefficient": mu}
    return parse_wrist_config(doc, Where(f"{config.source} with --friction {mu:g}"))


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
