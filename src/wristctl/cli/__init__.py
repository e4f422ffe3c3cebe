"""The ``wristctl`` command line.

Each subcommand lives in its own module exposing ``register(subparsers)``
(:data:`~wristctl.cli.commands.COMMANDS` names them); this module assembles them and
maps errors to exit codes (README *Exit status*):

* 0 success,
* 1 a wristctl error at run time (no equilibrium, drive fault, communication, a
  fault that ended a run, an output that could not be written),
* 2 bad input (argument, path, configuration, scene, recording), one-line message,
* 128 + signal when SIGINT (130), SIGTERM (143), SIGHUP (129) or SIGQUIT (131)
  stopped the work, after a controlled stop.

Numbers may be negative and in exponent form wherever a number is read
(``--wrench 0 0 0 0 -3.5e-05 0``, ``--fault -1:silence:M1``): what the JSON outputs
print can be pasted back.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from wristctl import __version__
from wristctl.cli.commands import COMMANDS
from wristctl.errors import ConfigError, InputError, Interrupted, UsageError, WristError

__all__ = ["UsageError", "build_parser", "main"]

#: ``build_parser(only=ALL)`` registers every subcommand.
ALL = "*"


#: What argparse must read as a value, not as an option: a negative number in any form
#: Python prints (``-3.5e-05``, ``-1e-3``, ``-inf``) and a fault spec that starts with
#: one (``-1:silence:M1``).  argparse's own pattern knows only ``-3`` and ``-.5``.
_NEGATIVE_VALUE = re.compile(
    r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?(:.*)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (``prog: error: …``), exit code 2,
    and which reads every negative number as a value."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self._negative_number_matcher = _NEGATIVE_VALUE

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser(only: str | None = ALL) -> argparse.ArgumentParser:
    """Return the top-level parser.

    Parameters
    ----------
    only : str or None
        :data:`ALL` registers every subcommand; a command name registers that one and
        lists the others by name and help only (their modules are not imported); None
        lists them all (``wristctl --help``, a missing or mistyped command).
    """
    parser = _Parser(
        prog="wristctl",
        description="Control the 3-motor tensegrity wrist (statics, kinematics, CAN drives).",
    )
    parser.add_argument("--version", action="version", version=f"wristctl {__version__}")
    sub = parser.add_subparsers(
        dest="command", metavar="COMMAND", required=True, parser_class=_Parser
    )
    for name, (module, help_text) in COMMANDS.items():
        if only in (ALL, name):
            importlib.import_module(module).register(sub)
        else:
            sub.add_parser(name, help=help_text, add_help=False)
    for command in _leaf_parsers(sub):
        command.add_argument(
            "--config-dir", metavar="DIR",
            help="read configuration files (wrist.yaml, motors.yaml, controller.yaml, "
                 "sim.yaml, calibration.yaml, odrive_endpoints.json, scenes/) from DIR "
                 "first; the rest stay "
                 "built-in (also: WRISTCTL_CONFIG_DIR; `wristctl config init DIR`)")
    return parser


def _leaf_parsers(sub: argparse._SubParsersAction) -> list[argparse.ArgumentParser]:
    """Every parser that runs a command (the steps of `calibrate` and `config` included)."""
    out = []
    for parser in dict.fromkeys(sub.choices.values()):
        nested = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        out.extend(_leaf_parsers(nested[0]) if nested else [parser])
    return out


def _use_config_dir(args: argparse.Namespace) -> None:
    """Apply ``--config-dir`` for this process (as WRISTCTL_CONFIG_DIR would)."""
    from wristctl.paths import CONFIG_DIR_ENV

    if args.config_dir is None:
        return
    folder = Path(args.config_dir)
    if not folder.is_dir():
        raise UsageError(f"--config-dir {folder}: no such folder (create one with "
                         f"`wristctl config init {folder}`)")
    os.environ[CONFIG_DIR_ENV] = str(folder.resolve())


def _show_warning(message: Warning | str, category: type[Warning], *_: object,
                  **__: object) -> None:
    """Configuration warnings as one ``warning:`` line on stderr."""
    print(f"wristctl: warning: {message}", file=sys.stderr)


def _command_in(argv: Sequence[str]) -> str | None:
    """The subcommand ``argv`` names (its first word that is not an option), or None."""
    word = next((a for a in argv if not a.startswith("-")), None)
    return word if word in COMMANDS else None


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``wristctl``; returns the process exit code."""
    from wristctl.config._schema import ImplausibleValue
    from wristctl.interrupts import SignalInterrupt, signals_interrupt

    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_command_in(argv))
    args = parser.parse_args(argv)
    try:
        with warnings.catch_warnings(), signals_interrupt():
            warnings.simplefilter("default", ImplausibleValue)
            warnings.showwarning = _show_warning
            _use_config_dir(args)
            return int(args.handler(args) or 0)
    except (InputError, ConfigError) as exc:
        print(f"wristctl {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except Interrupted as exc:
        print(f"wristctl {args.command}: interrupted: {exc}", file=sys.stderr)
        return exc.exit_code
    except WristError as exc:
        print(f"wristctl {args.command}: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    except SignalInterrupt as exc:
        print(f"wristctl {args.command}: interrupted by {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"wristctl {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader (e.g. `head`) went away; nothing is left to report to it.
        sys.stderr.close()
        return 0
