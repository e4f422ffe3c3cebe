"""``wristctl schema summary|telemetry``: print the JSON Schema of a recording's files."""

from __future__ import annotations

import argparse
import sys

from wristctl.cli.commands import command_help
from wristctl.schema import SCHEMAS, schema_text


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``schema`` subcommand."""
    p = sub.add_parser(
        "schema",
        help=command_help("schema"),
        description=(
            "Print a JSON Schema (draft 2020-12) shipped with wristctl: summary (the "
            "summary.json of run and calibrate sweep, whose schema_version it describes) "
            "or telemetry (the columns of telemetry.csv, in order, with their units)."
        ),
    )
    p.add_argument("name", choices=SCHEMAS, help="which schema")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handle ``wristctl schema``."""
    text = schema_text(args.name)
    sys.stdout.write(text if text.endswith("\n") else text + "\n")
    return 0
