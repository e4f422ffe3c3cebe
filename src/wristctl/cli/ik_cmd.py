"""``wristctl ik``: palm orientation + stiffness → motor positions (checked)."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence

import numpy as np

from wristctl.cli.commands import command_help
from wristctl.cli.common import finite_float, positive_float, print_json


def _level(text: str) -> float:
    x = finite_float(text)
    if not 0.0 <= x <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a level in [0, 1], got {text!r}")
    return x


SEARCH_BOUND_DEG = 90.0
"""Workspace searches stop below this tilt (as scenes do): the forearm plane."""


def tilt_limit_deg(text: str) -> float:
    """argparse type: a largest tilt to search, in (0, 90) degrees."""
    x = positive_float(text)
    if x >= SEARCH_BOUND_DEG:
        raise argparse.ArgumentTypeError(
            f"expected a tilt in (0, {SEARCH_BOUND_DEG:g}) deg, got {text!r}")
    return x


def check_tilt_deg(tilt_deg: Sequence[float]) -> None:
    """Refuse a ``--tilt-deg RX RY`` of 180 degrees or more (UsageError, exit 2)."""
    from wristctl.cli import UsageError

    size = math.hypot(*tilt_deg)
    if size >= 180.0:
        raise UsageError(f"--tilt-deg {tilt_deg[0]:g} {tilt_deg[1]:g} tilts by {size:g} deg; "
                         "allowed: below 180 deg (beyond, the tilt has no unique direction)")


def user_quaternion(values: Sequence[float], option: str) -> np.ndarray:
    """A quaternion ``(w, x, y, z)`` typed by a user, normalised (with a note on stderr).

    Raises
    ------
    UsageError
        Its norm is further than ``USER_QUATERNION_NORM_TOLERANCE`` from 1.
    """
    from wristctl.cli import UsageError
    from wristctl.statics.rotations import USER_QUATERNION_NORM_TOLERANCE

    q = np.array(values, dtype=float)
    n = float(np.linalg.norm(q))
    tol = USER_QUATERNION_NORM_TOLERANCE
    if not abs(n - 1.0) <= tol:
        raise UsageError(f"{option} {' '.join(f'{v:g}' for v in values)} has norm {n:.6g}; "
                         f"allowed: a unit quaternion (w, x, y, z), |norm - 1| <= {tol:g}")
    if abs(n - 1.0) > 1e-12:
        q /= n
        print(f"wristctl ik: note: {option} had norm {n:.9g}; normalised to (w, x, y, z) = "
              f"({', '.join(f'{v:.9g}' for v in q)})", file=sys.stderr)
    return q


def add_limit_options(p: argparse.ArgumentParser) -> None:
    """``--motors`` / ``--no-motor-limits`` / ``--config`` / ``--calibration``."""
    p.add_argument("--config", metavar="PATH", help="wrist configuration (default: built-in)")
    p.add_argument("--calibration", metavar="PATH", action="append", default=[],
                   help="calibration/plant overlay applied on top of the config (repeatable)")
    lim = p.add_mutually_exclusive_group()
    lim.add_argument("--motors", metavar="PATH",
                     help="motors.yaml whose joint-unit position limits bound the solution "
                          "(default: the built-in motors.yaml)")
    lim.add_argument("--no-motor-limits", action="store_true",
                     help="ignore motor ranges (tendon length and tension limits still hold)")


def make_ik(args: argparse.Namespace, **kwargs: object):
    """Build the :class:`InverseKinematics` the options describe."""
    from wristctl.errors import ConfigError
    from wristctl.kinematics import ActuationMap, InverseKinematics, load_motor_limits
    from wristctl.statics import WristModel

    model = WristModel.from_config(args.config, tuple(args.calibration))
    limits = None if args.no_motor_limits else load_motor_limits(args.motors)
    if limits is not None:
        needed = ActuationMap.from_config(model.config).motor_names
        missing = [n for n in needed if n not in limits]
        if missing:
            raise ConfigError(
                str(args.motors), "motors",
                f"no drive for {', '.join(missing)}: the wrist's transmission needs drives "
                f"named {list(needed)} to bound every motor (or pass --no-motor-limits)")
    return InverseKinematics(model, motor_limits=limits, **kwargs)  # type: ignore[arg-type]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``ik`` subcommand."""
    p = sub.add_parser(
        "ik",
        help=command_help("ik"),
        description=(
            "Find the capstan angles (M1, M2) and nut travel (M3) that put the palm at an "
            "orientation with a radial stiffness, and check every constraint (remaining "
            "tendon length, tension window, motor ranges) on the forward statics."
        ),
    )
    ori = p.add_mutually_exclusive_group(required=True)
    ori.add_argument("--quat", nargs=4, type=finite_float, metavar=("W", "X", "Y", "Z"),
                     help="unit quaternion, scalar first (twist about z must be ~0)")
    ori.add_argument("--tilt-deg", nargs=2, type=finite_float, metavar=("RX", "RY"),
                     help="tilt rotation vector about x and y, degrees")
    stiff = p.add_mutually_exclusive_group(required=True)
    stiff.add_argument("--stiffness", type=positive_float, metavar="N_PER_M",
                       help="radial stiffness at the palm origin, N/m")
    stiff.add_argument("--level", type=_level, metavar="L",
                       help="stiffness level in [0, 1] over the range reachable at this "
                            "orientation (geometric: 0 softest, 1 stiffest)")
    p.add_argument("--method", choices=("exact", "table", "linear"), default="exact",
                   help="solver (default exact)")
    p.add_argument("--project-twist", action="store_true",
                   help="drop the quaternion's twist instead of rejecting it")
    add_limit_options(p)
    p.add_argument("--json", action="store_true", help="print the result as JSON (SI units)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handle ``wristctl ik``."""
    from wristctl.cli import UsageError

    if args.tilt_deg is not None:
        check_tilt_deg(args.tilt_deg)
    ik = make_ik(args)
    orientation = (user_quaternion(args.quat, "--quat") if args.quat is not None
                   else np.radians(args.tilt_deg))
    try:
        target = ik.target(orientation, project_twist=args.project_twist)
    except ValueError as exc:  # malformed quaternion (TwistError is an UnreachableTarget)
        raise UsageError(str(exc)) from exc
    if args.method == "linear":  # fitted on the statics first: a few seconds, say so
        print("wristctl ik: fitting the linear method on the statics (a few seconds)",
              file=sys.stderr, flush=True)
    result = ik.solve(target, args.stiffness, level=args.level, method=args.method)
    if args.json:
        doc = result.to_json()
        doc["motor_limits"] = ik.limits.to_json()["motors"]
        print_json(doc)
        return 0
    m = result.motors
    print(f"method            {result.method}")
    if result.dropped_twist_rad:
        print(f"dropped twist     {math.degrees(result.dropped_twist_rad):.4f} deg")
    print(f"M1                {math.degrees(m[0]):10.4f} deg  ({m[0]:.6f} rad)")
    print(f"M2                {math.degrees(m[1]):10.4f} deg  ({m[1]:.6f} rad)")
    print(f"M3                {m[2] * 1e3:10.4f} mm")
    names = ", ".join(ik.actuation.tendon_names)
    print(f"rest lengths      {np.round(result.rest_lengths_m * 1e3, 4).tolist()} mm ({names})")
    print(f"tendon lengths    {np.round(result.tendon_lengths_m * 1e3, 4).tolist()} mm")
    print(f"tensions          {np.round(result.tensions_N, 4).tolist()} N")
    print(f"achieved tilt     {np.round(np.degrees(result.tilt_rad), 5).tolist()} deg, "
          f"twist {math.degrees(result.twist_rad):.5f} deg")
    print(f"achieved K        {result.radial_stiffness_N_per_m:.6g} N/m "
          f"(target {result.target_stiffness_N_per_m:.6g} N/m)")
    print(f"orientation error {result.orientation_error_deg:.3g} deg")
    print(f"stiffness error   {result.stiffness_error_pct:.3g} %")
    return 0
