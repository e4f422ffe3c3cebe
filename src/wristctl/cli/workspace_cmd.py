"""``wristctl workspace``: the reachable tilt at a stiffness, and the stiffness at a tilt.

The range-of-motion / stiffness trade-off of the paper's Figure 10, from the statics
model with every constraint (remaining tendon length, tension window, motor ranges).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from wristctl.cli.commands import command_help
from wristctl.cli.common import finite_float, positive_float, print_json, require_plotting
from wristctl.cli.ik_cmd import add_limit_options, check_tilt_deg, make_ik, tilt_limit_deg
from wristctl.outputs import IMAGE_SUFFIXES, check_output_file, writing
from wristctl.progress import ProgressLine

_DIRECTIONS_DEG = (0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0)

MAX_POINTS = 1000
"""The most tilt samples of the trade-off curve (--points)."""


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``workspace`` subcommand."""
    p = sub.add_parser(
        "workspace",
        help=command_help("workspace"),
        description=(
            "With --stiffness: the largest reachable tilt in eight directions at that "
            "radial stiffness. With --tilt-deg: the radial stiffness range reachable at that "
            "tilt and the constraints that bound it. With neither: the trade-off curve, the "
            "stiffness range against tilt about x and about the x-y diagonal."
        ),
    )
    what = p.add_mutually_exclusive_group()
    what.add_argument("--stiffness", type=positive_float, metavar="N_PER_M",
                      help="radial stiffness, N/m")
    what.add_argument("--tilt-deg", nargs=2, type=finite_float, metavar=("RX", "RY"),
                      help="tilt about x and y, degrees")
    p.add_argument("--method", choices=("exact", "table"), default="exact",
                   help="how ranges are found (default exact; table is faster once built)")
    p.add_argument("--max-tilt-deg", type=tilt_limit_deg, default=60.0, metavar="DEG",
                   help="largest tilt searched, degrees, below 90 (default 60)")
    p.add_argument("--points", type=int, default=13, metavar="N",
                   help="tilt samples of the trade-off curve (default 13)")
    p.add_argument("--plot", metavar="FILE",
                   help="draw the result into an image (matplotlib; .png, .pdf, .svg …)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --plot FILE")
    add_limit_options(p)
    p.add_argument("--json", action="store_true", help="print the result as JSON (SI units)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handle ``wristctl workspace``."""
    from wristctl.cli import UsageError

    if not 2 <= args.points <= MAX_POINTS:
        raise UsageError(f"--points must be between 2 and {MAX_POINTS} (a tilt sample costs "
                         f"two searches of the stiffness range), got {args.points}")
    if args.plot:
        require_plotting()
        check_output_file(args.plot, overwrite=args.overwrite, suffixes=IMAGE_SUFFIXES,
                          what="--plot")
    if args.tilt_deg is not None:
        check_tilt_deg(args.tilt_deg)
    ik = make_ik(args)
    limit = math.radians(args.max_tilt_deg)
    if args.stiffness is not None:
        with ProgressLine() as line:
            doc = tilt_range(ik, args.stiffness, limit, args.method, line.update)
        if not args.json:
            print(f"radial stiffness {args.stiffness:.6g} N/m ({args.method})")
            print("direction_deg  max_tilt_deg  bounded by")
            for row in doc["directions"]:
                t = row["max_tilt_rad"]
                print(f"{row['direction_deg']:13.1f}  "
                      f"{'unreachable' if t is None else f'{math.degrees(t):12.3f}'}  "
                      f"{row['bound_by'] or '-'}")
    elif args.tilt_deg is not None:
        doc = stiffness_at(ik, np.radians(args.tilt_deg), args.method)
        if not args.json:
            if doc["reachable"]:
                print(f"tilt {args.tilt_deg} deg: radial stiffness "
                      f"{doc['k_min_N_per_m']:.6g} .. {doc['k_max_N_per_m']:.6g} N/m "
                      f"(bounded by {doc['binding_min']} / {doc['binding_max']})")
            else:
                print(f"tilt {args.tilt_deg} deg is not reachable ({doc['binding_min']})")
    else:
        with ProgressLine() as line:
            doc = tradeoff(ik, limit, args.points, args.method, line.update)
        if not args.json:
            print(f"stiffness range against tilt ({args.method})")
            print("direction  tilt_deg    k_min_N_per_m   k_max_N_per_m")
            for name, rows in doc["curves"].items():
                for r in rows:
                    lo = "-" if r["k_min_N_per_m"] is None else f"{r['k_min_N_per_m']:.6g}"
                    hi = "-" if r["k_max_N_per_m"] is None else f"{r['k_max_N_per_m']:.6g}"
                    print(f"{name:9s}  {math.degrees(r['tilt_rad']):8.2f}  {lo:>15s} {hi:>15s}")
    if args.plot:
        from wristctl.figures.workspace import workspace_figure

        with writing(args.plot):
            workspace_figure(doc, Path(args.plot))
        if not args.json:
            print(f"plot written to {args.plot}")
    if args.json:
        print_json(doc)
    return 0


def _num(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def tilt_range(ik: Any, stiffness: float, limit_rad: float, method: str,
               progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Largest reachable tilt per direction at a radial stiffness [N/m], and what bounds
    it (``progress(text)`` before each direction)."""
    rows = []
    for i, d in enumerate(_DIRECTIONS_DEG):
        if progress is not None:
            progress(f"largest tilt at {stiffness:g} N/m: direction {d:g} deg "
                     f"({i + 1}/{len(_DIRECTIONS_DEG)})")
        t = ik.max_tilt(math.radians(d), stiffness, method=method, limit_rad=limit_rad)
        rows.append({"direction_deg": d, "max_tilt_rad": _num(t),
                     "bound_by": bound_by(ik, math.radians(d), t, stiffness, limit_rad,
                                           method)})
    return {"kind": "tilt_range", "method": method, "radial_stiffness_N_per_m": stiffness,
            "search_limit_rad": limit_rad, "directions": rows,
            "motor_limits": ik.limits.to_json()["motors"]}


def bound_by(ik: Any, direction_rad: float, tilt: float, stiffness: float,
              limit_rad: float, method: str) -> str | None:
    """The constraint that excludes ``stiffness`` just beyond the largest tilt.

    ``"search limit"`` when the search limit itself is reachable; None when nothing is.
    """
    if not math.isfinite(tilt):
        return None
    if tilt >= limit_rad:
        return "search limit"
    beyond = (tilt + math.radians(0.05)) * np.array([math.cos(direction_rad),
                                                     math.sin(direction_rad)])
    r = ik.stiffness_range(beyond, method=method)
    if r.empty or stiffness < r.k_min_N_per_m:
        return r.binding_min
    return r.binding_max


def stiffness_at(ik: Any, tilt: np.ndarray, method: str) -> dict[str, Any]:
    """Radial stiffness range at a tilt [rad]."""
    r = ik.stiffness_range(tilt, method=method)
    return {"kind": "stiffness_range", "method": method, "tilt_rad": tilt.tolist(),
            "reachable": not r.empty, "k_min_N_per_m": _num(r.k_min_N_per_m),
            "k_max_N_per_m": _num(r.k_max_N_per_m), "binding_min": r.binding_min,
            "binding_max": r.binding_max, "motor_limits": ik.limits.to_json()["motors"]}


def tradeoff(ik: Any, limit_rad: float, points: int, method: str,
             progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Stiffness range against tilt magnitude about x and about the diagonal
    (``progress(text)`` before each point)."""
    curves: dict[str, list[dict[str, Any]]] = {}
    for name, ang in (("x", 0.0), ("diagonal", math.pi / 4)):
        u = np.array([math.cos(ang), math.sin(ang)])
        rows = []
        for s in np.linspace(0.0, limit_rad, points):
            if progress is not None:
                progress(f"stiffness range about {name}: tilt {math.degrees(s):.1f} deg "
                         f"({len(rows) + 1}/{points})")
            r = ik.stiffness_range(s * u, method=method)
            rows.append({"tilt_rad": float(s), "k_min_N_per_m": _num(r.k_min_N_per_m),
                         "k_max_N_per_m": _num(r.k_max_N_per_m),
                         "binding_min": r.binding_min, "binding_max": r.binding_max})
        curves[name] = rows
    return {"kind": "tradeoff", "method": method, "curves": curves,
            "motor_limits": ik.limits.to_json()["motors"]}
