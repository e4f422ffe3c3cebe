"""Argument types and output helpers shared by the subcommands."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from wristctl.errors import UsageError


def finite_float(text: str) -> float:
    """argparse type: a finite real number (NaN and infinities are rejected)."""
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return x


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    x = finite_float(text)
    if x <= 0.0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return x


def positive_int(text: str) -> int:
    """argparse type: an integer > 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected an integer > 0, got {text!r}")
    return value


def print_json(payload: Any) -> None:
    """Write ``payload`` as indented JSON to standard output."""
    json.dump(payload, sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write("\n")


def require_plotting() -> None:
    """Refuse a plot option up front when matplotlib is missing (before any work).

    Raises
    ------
    UsageError
        Saying how to install the plotting extra.
    """

    from wristctl.figures import PLOT_EXTRA_HINT

    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise UsageError(f"plotting needs matplotlib: {PLOT_EXTRA_HINT}") from None


def _cpu_list(text: str) -> frozenset[int]:
    from wristctl.control.realtime import parse_cpu_list

    try:
        return parse_cpu_list(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_realtime_options(parser: argparse.ArgumentParser) -> None:
    """``--rt-priority N`` and ``--cpu LIST`` for a command that runs the control loop."""
    parser.add_argument(
        "--rt-priority", type=int, metavar="N",
        help="run SCHED_FIFO at priority N (Linux, 1..99; needs root, CAP_SYS_NICE or an "
             "rtprio limit) and lock memory in RAM where permitted")
    parser.add_argument(
        "--cpu", type=_cpu_list, metavar="LIST",
        help="run on these CPUs only, in taskset's notation (e.g. 1 or 2-3)")


def apply_realtime_options(args: argparse.Namespace, command: str, *, real_time: bool) -> None:
    """Apply ``--cpu`` and ``--rt-priority`` before any drive is enabled, and say so
    on stderr; a request the system refuses is a usage error naming what to change.

    ``real_time`` is False for a run on the simulated clock, where a real-time priority
    means nothing (and a busy SCHED_FIFO process would only starve the machine)."""
    from wristctl.control.realtime import lock_memory, set_cpu_affinity, set_realtime_priority

    if getattr(args, "rt_priority", None) is not None and not real_time:
        how = ("a real bus, or the virtual wrist with --realtime" if hasattr(args, "realtime")
               else "a real bus")
        raise UsageError(f"--rt-priority is for a loop on the real clock ({how}); the "
                         "virtual wrist's simulated clock keeps no time")
    done = []
    if getattr(args, "cpu", None) is not None:
        set_cpu_affinity(args.cpu)
        done.append(f"CPUs {','.join(map(str, sorted(args.cpu)))}")
    if getattr(args, "rt_priority", None) is not None:
        set_realtime_priority(args.rt_priority)
        done.append(f"SCHED_FIFO priority {args.rt_priority}")
        why_not = lock_memory()
        done.append("memory locked" if why_not is None else f"memory not locked: {why_not}")
    if done:
        print(f"wristctl {command}: real time: {'; '.join(done)}", file=sys.stderr, flush=True)
