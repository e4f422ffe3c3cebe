"""``wristctl statics``: solve the forward equilibrium and print it."""

from __future__ import annotations

import argparse
import math
import sys
from typing import TYPE_CHECKING

import numpy as np

from wristctl.cli.commands import command_help
from wristctl.cli.common import finite_float, print_json

if TYPE_CHECKING:
    from wristctl.statics import EquilibriumResult


def nonnegative_float(text: str) -> float:
    """argparse type: a finite number >= 0 (a tendon rest length may be 0)."""
    x = finite_float(text)
    if x < 0.0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return x


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``statics`` subcommand."""
    p = sub.add_parser(
        "statics",
        help=command_help("statics"),
        description=(
            "Solve the equilibrium of the tensegrity for tendon rest lengths (mm) or joint-"
            "side motor positions, with optional gravity (m/s^2) and an external wrench at "
            "the palm frame origin (N, N*m). Default: neutral rest lengths, upright mount."
        ),
    )
    src = p.add_mutually_exclusive_group()
    src.add_argument("--tendons", nargs=4, type=nonnegative_float,
                     metavar=("Q1", "Q2", "Q3", "Q4"),
                     help="tendon rest lengths q1..q4 in mm, >= 0 (default: neutral from config)")
    p.add_argument("--m1-deg", type=finite_float, metavar="A",
                   help="M1 capstan angle in degrees (positive tilts the palm about +x)")
    p.add_argument("--m2-deg", type=finite_float, metavar="B",
                   help="M2 capstan angle in degrees (positive tilts the palm about +y)")
    p.add_argument("--m3-mm", type=finite_float, metavar="C",
                   help="M3 nut travel in mm (positive shortens all tendons)")
    p.add_argument("--gravity", nargs=3, type=finite_float, metavar=("GX", "GY", "GZ"),
                   help="gravity in m/s^2, world frame (default from config: 0 0 -9.81)")
    p.add_argument("--wrench", nargs=6, type=finite_float,
                   metavar=("FX", "FY", "FZ", "TX", "TY", "TZ"),
                   help="external force (N) at the palm origin and torque (N*m), world frame")
    p.add_argument("--config", metavar="PATH", help="wrist configuration (default: built-in)")
    p.add_argument("--calibration", metavar="PATH", action="append", default=[],
                   help="calibration/plant overlay applied on top of the config (repeatable)")
    p.add_argument("--json", action="store_true", help="print the full result as JSON (SI)")
    p.add_argument("--plot", metavar="FILE",
                   help="draw the state in 3D (elements coloured by tension, active contacts "
                        "marked) into an image file (.png, .pdf, .svg …)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --plot FILE")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handle ``wristctl statics``."""
    from wristctl.cli import UsageError
    from wristctl.cli.common import require_plotting
    from wristctl.kinematics import ActuationMap
    from wristctl.outputs import IMAGE_SUFFIXES, check_output_file
    from wristctl.statics import WristModel

    if args.overwrite and not args.plot:
        raise UsageError("--overwrite replaces the --plot FILE: add --plot FILE")
    if args.plot:  # before any work, as every command that writes
        require_plotting()
        check_output_file(args.plot, overwrite=args.overwrite, suffixes=IMAGE_SUFFIXES,
                          inputs=[p for p in (args.config, *args.calibration) if p],
                          what="--plot")
    model = WristModel.from_config(args.config, tuple(args.calibration))
    motors_given = any(v is not None for v in (args.m1_deg, args.m2_deg, args.m3_mm))
    if motors_given and args.tendons is not None:
        raise UsageError("give either --tendons or --m1-deg/--m2-deg/--m3-mm, not both")
    if motors_given:
        amap = ActuationMap.from_config(model.config)
        if amap.motor_names != ("M1", "M2", "M3"):
            raise UsageError(
                f"--m1-deg/--m2-deg/--m3-mm need motors M1, M2 (capstans) and M3 (screw); "
                f"this configuration has {amap.motor_names}"
            )
        motors = np.array([
            math.radians(args.m1_deg or 0.0), math.radians(args.m2_deg or 0.0),
            (args.m3_mm or 0.0) * 1e-3,
        ])
        rest = amap.rest_lengths_from_motors(motors)
        if np.any(rest < 0.0):
            raise UsageError(
                f"these motor positions give negative tendon rest lengths "
                f"{np.round(rest * 1e3, 3).tolist()} mm; reduce |M1|, |M2| or M3"
            )
    else:
        rest = None if args.tendons is None else np.array(args.tendons) * 1e-3
    wrench = None if args.wrench is None else np.array(args.wrench)
    if model.geometry.contacts.friction_coefficient > 0.0:
        # Friction is path-dependent: it acts through a warm start's anchors, and one
        # solve from the assembly pose has none (statics.md, Friction).
        sys.stderr.write("wristctl statics: contact friction acts through a solve's history "
                         "(its warm start); this single solve from the assembly pose has "
                         "none, so it is the frictionless equilibrium (statics.md, "
                         "Friction)\n")
    result = model.equilibrium(rest, gravity=args.gravity, wrench=wrench)
    if args.json:
        print_json(result.to_json())
    else:
        _print_table(result)
    if args.plot:
        from wristctl.figures.equilibrium import plot_equilibrium
        from wristctl.outputs import writing

        with writing(args.plot):
            path = plot_equilibrium(result, args.plot, title=(
                "rest lengths " + ", ".join(f"{x * 1e3:.1f}" for x in result.tendon_rest_lengths)
                + " mm"))
        if not args.json:
            print(f"plot written to {path}")
    return 0


def _print_table(result: EquilibriumResult) -> None:
    doc = result.to_json()
    tilt, twist = result.palm_tilt_twist
    pos = np.array(doc["palm"]["position_m"]) * 1e3
    s = doc["stiffness"]
    print(f"converged in {doc['iterations']} iterations: residual force "
          f"{doc['residual_force_N']:.2e} N, moment {doc['residual_moment_Nm']:.2e} N*m; "
          f"{'stable' if doc['stable'] else 'NOT STABLE'} "
          f"(min Hessian eigenvalue {doc['min_hessian_eigenvalue']:.4g})")
    print(f"palm position      [mm]   x {pos[0]:9.4f}  y {pos[1]:9.4f}  z {pos[2]:9.4f}")
    print(f"palm tilt          [deg]  rx {math.degrees(tilt[0]):8.4f}  "
          f"ry {math.degrees(tilt[1]):8.4f}  twist {math.degrees(twist):8.4f}")
    q = doc["palm"]["quaternion_wxyz"]
    print(f"palm quaternion    (w, x, y, z) = ({q[0]:.6f}, {q[1]:.6f}, {q[2]:.6f}, {q[3]:.6f})")
    print(f"palm stiffness     [N/m]  axial {s['axial_N_per_m']:.1f}  radial x "
          f"{s['radial_x_N_per_m']:.2f}  y {s['radial_y_N_per_m']:.2f}  "
          f"45deg {s['radial_diag_N_per_m']:.2f}")
    if doc["contacts"]["active"]:
        forces = ", ".join(f"{k} {f:.3f} N" for k, f in doc["contacts"]["pair_force_N"].items()
                           if f > 0.0)
        print(f"active contacts           {forces}")
    print(f"{'element':8s} {'kind':6s} {'length mm':>10s} {'rest mm':>9s} {'tension N':>10s}")
    for el in doc["elements"]:
        flag = "  slack" if el["slack"] else ""
        print(f"{el['name']:8s} {el['kind']:6s} {el['length_m'] * 1e3:10.4f} "
              f"{el['rest_length_m'] * 1e3:9.4f} {el['tension_N']:10.4f}{flag}")
