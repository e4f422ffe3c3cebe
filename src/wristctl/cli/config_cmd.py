"""``wristctl config path|show|init``: which configuration files are in use, and a
copy of the defaults to edit.

After ``pip install .`` the built-in files live inside the installed package, so
editing the clone's ``config/`` changes nothing; ``wristctl config init DIR`` copies
them to ``DIR``, and ``--config-dir DIR`` (any command) or ``WRISTCTL_CONFIG_DIR=DIR``
makes wristctl read them from there.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from wristctl.cli.commands import command_help
from wristctl.cli.common import print_json
from wristctl.errors import UsageError
from wristctl.paths import (
    CONFIG_FILES,
    config_files_in_use,
    default_config_dir,
    scene_dirs,
    user_config_dir,
)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``config`` subcommand."""
    p = sub.add_parser(
        "config",
        help=command_help("config"),
        description=(
            "path: the file each setting is read from; show: print the files in use; "
            "init DIR: copy the built-in configuration (and scenes) into DIR, then run any "
            "command with --config-dir DIR (or WRISTCTL_CONFIG_DIR=DIR)."
        ),
    )
    steps = p.add_subparsers(dest="step", metavar="STEP", required=True, parser_class=type(p))
    a = steps.add_parser("path", help="the path of every configuration file in use")
    a.add_argument("--json", action="store_true", help="print as JSON")
    a.set_defaults(handler=path)
    s = steps.add_parser("show", help="print the configuration files in use")
    s.add_argument("names", nargs="*", metavar="FILE",
                   help=f"which files (default all): {', '.join(CONFIG_FILES)}")
    s.set_defaults(handler=show)
    i = steps.add_parser("init", help="copy the built-in configuration into DIR to edit it")
    i.add_argument("directory", metavar="DIR", help="the folder to create or fill")
    i.add_argument("--overwrite", action="store_true",
                   help="replace files DIR already has")
    i.set_defaults(handler=init)


def describe_in_use() -> str:
    """One line naming where each configuration file comes from (printed at start)."""
    builtin = default_config_dir()
    files = config_files_in_use()
    own = [n for n, p in files.items() if p.parent != builtin]
    rest = [n for n in files if n not in own]
    parts = []
    if own:
        parts.append(f"{', '.join(own)} from {user_config_dir()}")
    if rest:
        parts.append(f"{', '.join(rest)} built-in ({builtin})")
    return "configuration: " + "; ".join(parts)


def announce(command: str) -> None:
    """Say on stderr which configuration files a command that moves the drives reads.

    Called once its arguments are checked, just before the work starts.
    """
    print(f"wristctl {command}: {describe_in_use()}", file=sys.stderr, flush=True)


def path(args: argparse.Namespace) -> int:
    """Handle ``wristctl config path``."""
    files = {n: str(p) for n, p in config_files_in_use().items()}
    scenes = [str(d) for d in scene_dirs() if d.is_dir()]
    if args.json:
        print_json({"config_dir": None if user_config_dir() is None else str(user_config_dir()),
                    "builtin_dir": str(default_config_dir()), "files": files,
                    "scene_dirs": scenes})
        return 0
    for name, where in files.items():
        print(f"{name:22s} {where}")
    print(f"{'scenes/':22s} {' + '.join(scenes)}")
    return 0


def show(args: argparse.Namespace) -> int:
    """Handle ``wristctl config show``."""

    unknown = [n for n in args.names if n not in CONFIG_FILES]
    if unknown:
        raise UsageError(f"unknown configuration file(s) {unknown}; choose from "
                         f"{', '.join(CONFIG_FILES)}")
    files = config_files_in_use()
    for name in args.names or CONFIG_FILES:
        sys.stdout.write(f"# ---- {name}: {files[name]}\n")
        sys.stdout.write(files[name].read_text(encoding="utf-8"))
    return 0


def init(args: argparse.Namespace) -> int:
    """Handle ``wristctl config init DIR``."""

    target = Path(args.directory)
    if target.exists() and not target.is_dir():
        raise UsageError(f"{target}: is a file; name a folder for the configuration")
    source = default_config_dir()
    wanted = [Path(n) for n in CONFIG_FILES]
    wanted += [p.relative_to(source) for p in sorted(source.glob("scenes/*.yaml"))]
    wanted += [p.relative_to(source) for p in sorted(source.glob("plants/*.yaml"))]
    wanted += [Path(p.name) for p in sorted(source.glob("*.dbc"))]
    clash = [str(target / rel) for rel in wanted if (target / rel).exists()]
    if clash and not args.overwrite:
        raise UsageError(f"{target} already has {len(clash)} of these files (e.g. {clash[0]}); "
                         "add --overwrite to replace them")
    try:
        for rel in wanted:
            (target / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source / rel, target / rel)
    except OSError as exc:
        raise UsageError(f"{target}: cannot write the configuration ({exc.strerror or exc})"
                         ) from None
    print(f"copied {len(wanted)} files from {source} into {target}")
    print(f"use them with: wristctl run square --config-dir {target}  (or "
          f"WRISTCTL_CONFIG_DIR={target})")
    print(f"for the real drives, replace {target / 'odrive_endpoints.json'} (the virtual "
          "ODrive's endpoint table) with the flat_endpoints.json of their firmware, from "
          "https://docs.odriverobotics.com/releases/firmware")
    return 0
