"""``wristctl bus-check``: which configured motors answer, their state, errors and rates.

What it does, and its exit status, is the command's help text (``_DESCRIPTION``).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import can

from wristctl.canbus.driver import MotorDriver, ODriveState
from wristctl.cli.bus_options import VIRTUAL_HINT, add_bus_options, bus_config, open_bus
from wristctl.cli.commands import command_help
from wristctl.cli.common import positive_float, print_json
from wristctl.config.motors import MotorsConfig, load_motors_config

# Plain text: argparse prints it as it is, so no reStructuredText markup here.
_DESCRIPTION = (
    "Listen on the bus and report, per motor of motors.yaml, whether any frame came "
    "from it, its axis state, its decoded errors, and the measured heartbeat and "
    "encoder-estimate rates next to the rates motors.yaml expects. The check is passive "
    "apart from one RTR Get_Error request per ODrive: it does not enable, move or "
    "reconfigure anything. MIT motors answer only when commanded, so they are listed as "
    "not probed. Exit status: 0 when every ODrive answered without errors, 1 otherwise."
)


@dataclass(frozen=True)
class MotorReport:
    """What bus-check found out about one motor."""

    name: str
    protocol: str
    node_id: int
    probed: bool
    answered: bool
    axis_state: str | None
    errors: str
    heartbeat_rate_hz: float
    encoder_rate_hz: float
    expected_heartbeat_rate_hz: float
    expected_encoder_rate_hz: float

    @property
    def ok(self) -> bool:
        """Answered and reports no error (unprobed motors are not judged)."""
        return not self.probed or (self.answered and self.errors == "no error")


def bus_check(bus: can.BusABC, config: MotorsConfig, listen_s: float) -> list[MotorReport]:
    """Listen on ``bus`` for ``listen_s`` seconds and report on every configured motor."""
    driver = MotorDriver(bus, config)
    driver.request_feedback(("error",))
    driver.listen(listen_s)
    reports = []
    for spec in config.motors:
        s = driver.state(spec.name)
        probed = spec.protocol == "odrive"
        axis_state = s.axis_state if isinstance(s, ODriveState) else None  # ODrive only
        state_name = None if axis_state is None else getattr(axis_state, "name",
                                                             str(axis_state))
        reports.append(MotorReport(
            name=spec.name,
            protocol=spec.protocol,
            node_id=spec.node_id,
            probed=probed,
            answered=s.frames > 0,
            axis_state=state_name,
            errors=s.error_text if s.frames else "no answer",
            heartbeat_rate_hz=(s.heartbeats if isinstance(s, ODriveState) else 0) / listen_s,
            encoder_rate_hz=s.position_updates / listen_s,
            expected_heartbeat_rate_hz=spec.cyclic_rates_hz.get("heartbeat", 0.0),
            expected_encoder_rate_hz=spec.cyclic_rates_hz.get("encoder_estimates", 0.0),
        ))
    return reports


def register(subparsers: Any) -> None:
    """Add the ``bus-check`` subcommand."""
    p = subparsers.add_parser(
        "bus-check",
        help=command_help("bus-check"),
        description=_DESCRIPTION,
    )
    add_bus_options(p)
    p.add_argument("--motors", type=Path, metavar="FILE",
                   help="motors configuration (default: the built-in config/motors.yaml)")
    p.add_argument("--listen-s", type=positive_float, default=1.0, metavar="S",
                   help="how long to listen [s] (default 1.0)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handler of ``wristctl bus-check``."""
    config = load_motors_config(args.motors)
    with open_bus(args) as bus:
        reports = bus_check(bus, config, args.listen_s)
    if args.json:
        print_json({
            "listen_s": args.listen_s,
            "motors": [{**asdict(r), "ok": r.ok} for r in reports],
        })
    else:
        print(f"listened {args.listen_s:g} s")
        print(f"{'motor':<6} {'proto':<6} {'id':>3}  {'answer':<7} {'state':<22} "
              f"{'heartbeat Hz':>13} {'encoder Hz':>11}  errors")
        for r in reports:
            answer = ("yes" if r.answered else "NO") if r.probed else "-"
            hb = f"{r.heartbeat_rate_hz:.1f}/{r.expected_heartbeat_rate_hz:g}"
            enc = f"{r.encoder_rate_hz:.1f}/{r.expected_encoder_rate_hz:g}"
            errors = r.errors if r.probed else "not probed (MIT answers only to commands)"
            print(f"{r.name:<6} {r.protocol:<6} {r.node_id:>3}  {answer:<7} "
                  f"{r.axis_state or '-':<22} {hb:>13} {enc:>11}  {errors}")
        print("rates: measured/expected")
    if not any(r.answered for r in reports) and _is_virtual(args):
        print(f"wristctl bus-check: nothing answered: {VIRTUAL_HINT}", file=sys.stderr)
    return 0 if all(r.ok for r in reports) else 1


def _is_virtual(args: argparse.Namespace) -> bool:
    config = bus_config(args) or {}
    return config.get("interface") == "virtual"
