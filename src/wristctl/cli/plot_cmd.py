"""``wristctl plot DIR``: the paper's Figure 13/14-style panels of a recorded run."""

from __future__ import annotations

import argparse

from wristctl.cli.commands import command_help
from wristctl.errors import UsageError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``plot`` subcommand."""
    p = sub.add_parser("plot", help=command_help("plot"),
                       description="Draw Figure 13/14-style PNGs (commanded dashed, measured "
                                   "solid) from DIR/telemetry.csv into DIR.")
    p.add_argument("directory", metavar="DIR", help="a folder written by 'wristctl run --record'")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handle ``wristctl plot``."""
    from wristctl.figures.run import plot_recording
    from wristctl.recordings import RecordingFormatError

    try:
        paths = plot_recording(args.directory)
    except RecordingFormatError as exc:  # DIR is this command's input: exit 2
        raise UsageError(str(exc)) from exc
    for path in paths:
        print(f"wrote {path}")
    return 0
