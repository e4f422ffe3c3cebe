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

    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise UsageError("plotting needs matplotlib: pip install 'wristctl[plot]' (or "
                         "'.[plot]' in a clone)") from None
