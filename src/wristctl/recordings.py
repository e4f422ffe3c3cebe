"""Reading a recording written by ``wristctl run --record`` (``docs/running.md``,
*Recording and plotting*): ``telemetry.csv`` as float columns and the run's label
from ``summary.json``.  Used by the figures, the MCAP export and the observations.
"""

from __future__ import annotations

import csv
import json
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from wristctl.errors import InputError


class RecordingFormatError(InputError, ValueError):
    """The recording itself is bad input: missing, unreadable, truncated or malformed."""


_TEXT_COLUMNS = ("state",)


def read_telemetry(path: Path) -> dict[str, np.ndarray]:
    """Read ``telemetry.csv`` into float columns (empty cells are NaN; ``state`` kept as text).

    Raises
    ------
    RecordingFormatError
        The file is missing or unreadable, has no rows, a row with another number of
        cells than the header (a truncated file), or a cell that is not a number
        (named by line and column).
    """
    try:
        with path.open(newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise RecordingFormatError(f"cannot read {path}: {getattr(exc, 'strerror', None) or exc}"
                                   ) from exc
    if len(rows) < 2:
        raise RecordingFormatError(f"{path} has no telemetry rows (a header and data expected)")
    header, body = rows[0], rows[1:]
    for line, row in enumerate(body, start=2):
        if len(row) != len(header):
            raise RecordingFormatError(
                f"{path}, line {line}: {len(row)} cells where the header has {len(header)} "
                "(a truncated or edited file?)")
    out: dict[str, np.ndarray] = {}
    for j, name in enumerate(header):
        col = [r[j] for r in body]
        if name in _TEXT_COLUMNS:
            out[name] = np.array(col)
            continue
        values = np.full(len(col), np.nan)
        for i, v in enumerate(col):
            if v:
                try:
                    values[i] = float(v)
                except ValueError:
                    raise RecordingFormatError(
                        f"{path}, line {i + 2}, column {name!r}: {v!r} is not a number "
                        "(allowed: a number, or an empty cell)") from None
        out[name] = values
    return out


def run_label(directory: Path) -> str:
    """``scene · date · calibration`` of a recording, for figure titles.

    From ``summary.json`` (``scene``, ``started_utc``, ``calibration``) when present;
    the date falls back to the modification time of ``telemetry.csv``.

    Raises
    ------
    RecordingFormatError
        ``summary.json`` exists but is not a JSON object.
    """
    summary: dict = {}
    path = directory / "summary.json"
    if path.is_file():
        try:
            summary = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise RecordingFormatError(f"cannot read {path}: {exc}") from exc
        if not isinstance(summary, dict):
            raise RecordingFormatError(f"{path}: expected a JSON object, got {summary!r:.40}")
    scene = summary.get("scene") or "scene not recorded"
    started = summary.get("started_utc")
    if isinstance(started, str) and started:
        date = started.replace("T", " ")[:16] + " UTC"
    else:
        mtime = (directory / "telemetry.csv").stat().st_mtime
        date = datetime.fromtimestamp(mtime, timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
        date += " (file time)"
    cal = summary.get("calibration")
    if cal is None:
        calibration = "calibration not recorded"
    elif not cal:
        calibration = "nominal model (no calibration)"
    else:
        calibration = "calibration " + ", ".join(Path(str(c)).name for c in cal)
    return f"{scene} · {date} · {calibration}"
