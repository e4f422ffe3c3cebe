"""``wristctl bus-check``: which configured motors answer, their state, errors and rates.

What it does, and its exit status, is the command's help text (``_DESCRIPTION``).
It arms nothing, so it ends nothing: each drive's ``disabled_confirmed`` is whether
its last heartbeat read IDLE.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import can

from wristctl.canbus.driver import MotorDriver, ODriveState
from wristctl.canbus.odrive import AxisState
from wristctl.canbus.odrive.endpoints import (
    REQUIRED_ENDPOINTS,
    EndpointTable,
    load_endpoints,
    version_text,
)
from wristctl.cli.bus_options import VIRTUAL_HINT, add_bus_options, bus_config, open_bus
from wristctl.cli.commands import command_help
from wristctl.cli.common import positive_float, print_json
from wristctl.config.motors import MotorsConfig, load_motors_config

# Plain text: argparse prints it as it is, so no reStructuredText markup here.
_DESCRIPTION = (
    "Listen on the bus and report, per motor of motors.yaml, whether any frame came "
    "from it, its axis state (idle or not), its decoded errors, and the measured "
    "heartbeat and encoder-estimate rates next to the rates motors.yaml expects; per "
    "ODrive also its firmware and hardware version (Get_Version), whether the endpoint "
    "table (--endpoints, else odrive_endpoints.json in use) is for that firmware, and "
    "the drive watchdog's settings read back over SDO. The check is passive apart from "
    "RTR Get_Error and Get_Version requests and two SDO reads per ODrive: it does not "
    "enable, move or reconfigure anything. MIT motors answer only when commanded, so "
    "they are listed as not probed. Exit status: 0 when every ODrive answered without "
    "errors, with the table's firmware; 1 otherwise."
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
    fw_version: str | None = None
    hw_version: str | None = None
    table_matches: bool | None = None
    watchdog_enabled: bool | None = None
    watchdog_timeout_s: float | None = None
    disabled_confirmed: bool | None = None

    @property
    def ok(self) -> bool:
        """Answered, reports no error and runs the table's firmware (unprobed motors
        are not judged)."""
        return not self.probed or (self.answered and self.errors == "no error"
                                   and self.table_matches is True)


def bus_check(bus: can.BusABC, config: MotorsConfig, listen_s: float,
              endpoints: EndpointTable | None = None) -> list[MotorReport]:
    """Listen on ``bus`` for ``listen_s`` seconds and report on every configured motor.

    ``endpoints`` is the table the versions are compared with and the watchdog is
    read by (``odrive_endpoints.json`` in use when None).
    """
    driver = MotorDriver(bus, config, endpoints=endpoints)
    table = driver.endpoints
    driver.request_feedback(("error",))
    driver.request_versions()
    if table is not None:
        for path in REQUIRED_ENDPOINTS:
            driver.request_sdo_read(path)
    driver.listen(listen_s)
    reports = []
    for spec in config.motors:
        s = driver.state(spec.name)
        probed = spec.protocol == "odrive"
        axis_state = s.axis_state if isinstance(s, ODriveState) else None  # ODrive only
        state_name = None if axis_state is None else getattr(axis_state, "name",
                                                             str(axis_state))
        fw = hw = None
        matches = enabled = timeout = None
        if isinstance(s, ODriveState) and s.fw_version is not None and table is not None:
            assert s.hw_version is not None
            fw, hw = version_text(s.fw_version), version_text(s.hw_version)
            matches = s.fw_version == table.fw_tuple and (
                table.hw_tuple is None or s.hw_version == table.hw_tuple)
            if matches:  # another firmware's ids would name other endpoints
                e = driver.sdo_value(spec.name, "axis0.config.enable_watchdog")
                w = driver.sdo_value(spec.name, "axis0.config.watchdog_timeout")
                enabled = None if e is None else bool(e)
                timeout = None if w is None else float(w)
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
            fw_version=fw, hw_version=hw, table_matches=matches,
            watchdog_enabled=enabled, watchdog_timeout_s=timeout,
            disabled_confirmed=None if axis_state is None else axis_state == AxisState.IDLE,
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
    p.add_argument("--endpoints", metavar="FILE",
                   help="the flat_endpoints.json of the drives' firmware (default: "
                        "odrive_endpoints.json in --config-dir, else the virtual ODrive's)")
    p.add_argument("--listen-s", type=positive_float, default=1.0, metavar="S",
                   help="how long to listen [s] (default 1.0)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handler of ``wristctl bus-check``."""
    config = load_motors_config(args.motors)
    table = load_endpoints(args.endpoints)
    with open_bus(args) as bus:
        reports = bus_check(bus, config, args.listen_s, table)
    if args.json:
        print_json({
            "listen_s": args.listen_s,
            "endpoints": {"table": table.source, "fw_version": table.fw_version,
                          "hw_version": table.hw_version, "virtual_table": table.virtual_drive},
            "motors": [{**asdict(r), "ok": r.ok} for r in reports],
        })
    else:
        hw = "" if table.hw_version is None else f", hardware {table.hw_version}"
        virtual = " (the virtual ODrive's)" if table.virtual_drive else ""
        print(f"listened {args.listen_s:g} s; endpoint table {table.source}{virtual}: "
              f"firmware {table.fw_version}{hw}")
        print(f"{'motor':<6} {'proto':<6} {'id':>3}  {'answer':<7} {'state':<22} "
              f"{'heartbeat Hz':>13} {'encoder Hz':>11}  {'firmware':<9} {'hardware':<9} "
              f"{'table':<6} {'watchdog':<14} errors")
        for r in reports:
            answer = ("yes" if r.answered else "NO") if r.probed else "-"
            hb = f"{r.heartbeat_rate_hz:.1f}/{r.expected_heartbeat_rate_hz:g}"
            enc = f"{r.encoder_rate_hz:.1f}/{r.expected_encoder_rate_hz:g}"
            errors = r.errors if r.probed else "not probed (MIT answers only to commands)"
            table_ok = "-" if r.table_matches is None else ("ok" if r.table_matches else "NO")
            print(f"{r.name:<6} {r.protocol:<6} {r.node_id:>3}  {answer:<7} "
                  f"{r.axis_state or '-':<22} {hb:>13} {enc:>11}  {r.fw_version or '-':<9} "
                  f"{r.hw_version or '-':<9} {table_ok:<6} {_watchdog(r):<14} {errors}")
        print("rates: measured/expected; watchdog: as read back over SDO")
    if not any(r.answered for r in reports) and _is_virtual(args):
        print(f"wristctl bus-check: nothing answered: {VIRTUAL_HINT}", file=sys.stderr)
    return 0 if all(r.ok for r in reports) else 1


def _is_virtual(args: argparse.Namespace) -> bool:
    config = bus_config(args) or {}
    return config.get("interface") == "virtual"


def _watchdog(r: MotorReport) -> str:
    if r.watchdog_enabled is None:
        return "-" if not r.table_matches else "no answer"
    if not r.watchdog_enabled:
        return "off"
    return f"on, {r.watchdog_timeout_s:g} s"
