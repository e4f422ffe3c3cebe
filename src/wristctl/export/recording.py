"""Reading a recording folder for export: telemetry, CAN log and summary, checked.

Every problem is an :class:`~wristctl.errors.InputError` naming the file and, where
there is one, the line: a folder that is not a recording, a truncated or malformed
``telemetry.csv`` (:func:`wristctl.recordings.read_telemetry`), a truncated or
malformed ``can.asc`` (:func:`read_asc`), an unreadable ``summary.json``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wristctl.errors import InputError
from wristctl.outputs import read_summary
from wristctl.recordings import read_telemetry

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Frame:
    """One CAN frame of ``can.asc``.

    Attributes
    ----------
    t_s : float
        Time on the log's clock [s] (python-can writes it relative to the first frame).
    channel : int
    arbitration_id : int
    extended : bool
    remote : bool
        An RTR (remote) frame: ``dlc`` is the requested length and ``data`` is empty.
    dlc : int
    data : bytes
    rx : bool
        Received by the controller (True) or sent by it (False).
    error : bool
        An error frame (python-can's ``ErrorFrame`` line: no id, no data, no direction;
        ``rx`` is True, ``arbitration_id`` and ``dlc`` 0).
    line : int
        Line number in ``can.asc`` (1-based).
    """

    t_s: float
    channel: int
    arbitration_id: int
    extended: bool
    remote: bool
    dlc: int
    data: bytes
    rx: bool
    line: int
    error: bool = False


# python-can's ASC frame line: "<t> <channel>  <id>[x]  Rx|Tx  d|r <dlc hex> [bytes]".
_FRAME = re.compile(
    r"^\s*(?P<t>\d+\.\d+)\s+(?P<ch>\d+)\s+(?P<id>[0-9A-Fa-f]+)(?P<x>x?)\s+(?P<dir>Rx|Tx)\s+"
    r"(?P<kind>[dr])\s+(?P<dlc>[0-9A-Fa-f]+)(?P<data>(?:\s+[0-9A-Fa-f]{2})*)\s*$")
_ERROR_FRAME = re.compile(r"^\s*(?P<t>\d+\.\d+)\s+(?P<ch>\d+)\s+ErrorFrame\s*$")
_EVENT = re.compile(r"^\s*\d+\.\d+\s+\S")
_HEADERS = ("date ", "base ", "internal events logged", "no internal events logged",
            "Begin Triggerblock", "// ")
_END = "End TriggerBlock"


def read_asc(path: Path) -> list[Frame]:
    """The CAN frames of a python-can ASC log (``can.asc``), with their line numbers.

    Event lines (``Start of measurement``) and the header lines are skipped; error
    frames (a real bus reports them) are frames with ``error`` set.

    Raises
    ------
    InputError
        The file is missing or unreadable; a line is not a frame line of python-can's
        ASC format (named by its number, e.g. a line cut short); the bytes on a line
        do not match its DLC; the times go backwards; the file does not end with
        ``End TriggerBlock`` (a truncated log).
    """
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read {path}: {getattr(exc, 'strerror', None) or exc}"
                         ) from None
    frames: list[Frame] = []
    ended = False
    last_t = -np.inf
    lines = text.splitlines()
    for number, line in enumerate(lines, start=1):
        if ended and line.strip():
            raise InputError(f"{path}, line {number}: text after '{_END}'")
        if not line.strip() or line.startswith(_HEADERS):
            continue
        if line.strip() == _END:
            ended = True
            continue
        m = _FRAME.match(line)
        if m is None and (e := _ERROR_FRAME.match(line)) is not None:
            t = float(e["t"])
            if t < last_t:
                raise InputError(f"{path}, line {number}: time {t} s before the previous "
                                 f"frame's {last_t} s")
            last_t = t
            frames.append(Frame(t, int(e["ch"]), 0, False, False, 0, b"", True, number,
                                error=True))
            continue
        if m is None:
            if _EVENT.match(line) and not re.match(r"^\s*\d+\.\d+\s+\d+(\s|$)", line):
                continue  # an event line ("Start of measurement")
            raise InputError(
                f"{path}, line {number}: not a CAN frame line of python-can's ASC format "
                f"({line.strip()[:60]!r}; a truncated or edited file?)")
        t = float(m["t"])
        if t < last_t:
            raise InputError(f"{path}, line {number}: time {t} s before the previous "
                             f"frame's {last_t} s")
        last_t = t
        dlc = int(m["dlc"], 16)
        data = bytes.fromhex(m["data"]) if m["data"] else b""
        remote = m["kind"] == "r"
        if (not remote and len(data) != dlc) or (remote and data) or dlc > 8:
            raise InputError(
                f"{path}, line {number}: DLC {dlc} with {len(data)} data bytes "
                "(a truncated or edited file?)")
        frames.append(Frame(t, int(m["ch"]), int(m["id"], 16), bool(m["x"]), remote, dlc,
                            data, m["dir"] == "Rx", number))
    if not ended:
        raise InputError(f"{path}, line {len(lines)}: the log ends without '{_END}' "
                         "(a truncated file: the run did not close it)")
    return frames


@dataclass(frozen=True)
class Recording:
    """A recording folder, read and checked.

    Attributes
    ----------
    directory : Path
    telemetry : dict of str to ndarray
        ``telemetry.csv``'s columns (floats, NaN for empty cells; ``state`` as text).
    frames : list of Frame
        ``can.asc`` (empty when the recording has none).
    summary : dict or None
        ``summary.json``.
    """

    directory: Path
    telemetry: dict[str, Any]
    frames: list[Frame]
    summary: dict[str, Any] | None

    @property
    def rows(self) -> int:
        """Number of telemetry rows."""
        return len(self.telemetry["t_s"])


_NEEDED = ("t_s", "state", "fb_m1_rad", "fb_m2_rad", "fb_m3_m", "sp_m1_rad", "sp_m2_rad",
           "sp_m3_m", "cmd_px_m", "cmd_qw", "pose_t_s", "palm_px_m", "palm_qw")


def read_recording(directory: str | Path) -> Recording:
    """Read and check a folder written by ``wristctl run --record``.

    Raises
    ------
    InputError
        Not a folder, no ``telemetry.csv`` in it (not a recording), or any of its
        files truncated or malformed (named with the line).
    """
    d = Path(directory)
    if not d.is_dir():
        raise InputError(f"{d}: no such folder (name a folder written by "
                         "'wristctl run --record')")
    csv_path = d / "telemetry.csv"
    if not csv_path.is_file():
        raise InputError(f"{d}: not a recording (no telemetry.csv; a folder written by "
                         "'wristctl run --record' holds telemetry.csv, can.asc and "
                         "summary.json)")
    telemetry = read_telemetry(csv_path)
    missing = [c for c in _NEEDED if c not in telemetry]
    if missing:
        raise InputError(f"{csv_path}: lacks the columns {missing} (not written by "
                         "'wristctl run --record'?)")
    t = telemetry["t_s"]
    if not np.all(np.isfinite(t)):
        line = int(np.flatnonzero(~np.isfinite(t))[0]) + 2
        raise InputError(f"{csv_path}, line {line}: t_s is empty (every row needs a time)")
    back = np.flatnonzero(np.diff(t) < 0.0)
    if back.size:
        raise InputError(f"{csv_path}, line {int(back[0]) + 3}: t_s goes backwards "
                         f"({t[back[0] + 1]} s after {t[back[0]]} s)")
    asc = d / "can.asc"
    frames = read_asc(asc) if asc.exists() else []
    return Recording(d, telemetry, frames, read_summary(d))
