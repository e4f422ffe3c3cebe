"""The LAWICEL / slcan line format of a CAN frame, both ways.

A CAN–USB adapter speaking slcan carries frames as ASCII lines ended by ``\\r``:
``tiiildd…`` (standard), ``Tiiiiiiiildd…`` (extended), ``riiil`` / ``Riiiiiiiil``
(remote), with ``iii`` the identifier in hex, ``l`` the DLC (a digit 0–8) and ``dd``
the data bytes in hex, optionally followed by a 4-hex-digit timestamp [ms] when the
host turned timestamps on (``Z1``).  The adapter answers ``\\r`` (done), ``z\\r`` /
``Z\\r`` (frame queued) or BELL (``\\a``, refused).  One codec for the host
(:mod:`wristctl.canbus.slcan_host`) and the emulated adapter (:mod:`wristctl.sim.slcan`).
"""

from __future__ import annotations

import can

BELL = b"\a"
CR = b"\r"


def parse_frame(line: str, *, timestamp: bool | None = False) -> can.Message:
    """``tiiildd…``, ``Tiiiiiiiildd…``, ``riiil`` or ``Riiiiiiiil`` → a message.

    Parameters
    ----------
    line : str
        One line without its ``\\r``.
    timestamp : bool or None
        Whether the line ends with a 4-hex-digit timestamp [ms] (not returned); None
        accepts a line with or without one (the host does not know what the
        adapter was told before it opened).

    Raises
    ------
    ValueError
        Wrong length for the DLC, an identifier out of range, a non-hex digit.
    """
    kind = line[:1]
    if kind not in ("t", "T", "r", "R"):
        raise ValueError(f"not a frame line (t, T, r or R): {line!r}")
    extended = kind in "TR"
    remote = kind in "rR"
    n_id = 8 if extended else 3
    if len(line) < 1 + n_id + 1:
        raise ValueError(f"frame too short: {line!r}")
    try:
        can_id = int(line[1:1 + n_id], 16)
        dlc = int(line[1 + n_id], 10)
    except ValueError:
        raise ValueError(f"identifier and DLC must be hex and a digit 0-8: {line!r}") from None
    if can_id > (0x1FFFFFFF if extended else 0x7FF):
        raise ValueError(f"identifier 0x{can_id:X} out of range for a "
                         f"{'29' if extended else '11'}-bit frame")
    if not 0 <= dlc <= 8:
        raise ValueError(f"DLC must be 0..8, got {dlc}")
    body = line[2 + n_id:]
    n_data = 0 if remote else 2 * dlc
    if timestamp or (timestamp is None and len(body) == n_data + 4):
        if len(body) != n_data + 4:
            raise ValueError(f"a time-stamped frame ends with 4 hex digits: {line!r}")
        body = body[:-4]
    if remote:
        if body:
            raise ValueError(f"a remote frame carries no data: {line!r}")
        data = b""
    else:
        if len(body) != n_data:
            raise ValueError(f"DLC {dlc} needs {n_data} hex digits, got {len(body)}")
        try:
            data = bytes.fromhex(body)
        except ValueError:
            raise ValueError(f"data must be hex digits: {body!r}") from None
    return can.Message(arbitration_id=can_id, is_extended_id=extended, is_remote_frame=remote,
                       dlc=dlc, data=data)


def format_frame(msg: can.Message, timestamp_ms: int | None = None) -> str:
    """The slcan line of a classical frame (without the CR), optionally time-stamped."""
    if msg.is_fd:
        raise ValueError("an slcan adapter carries classical CAN frames only, not CAN FD")
    if msg.is_remote_frame:
        text = (f"R{msg.arbitration_id:08X}{msg.dlc}" if msg.is_extended_id
                else f"r{msg.arbitration_id:03X}{msg.dlc}")
    else:
        text = (f"T{msg.arbitration_id:08X}{msg.dlc}" if msg.is_extended_id
                else f"t{msg.arbitration_id:03X}{msg.dlc}") + bytes(msg.data).hex().upper()
    if timestamp_ms is not None:
        text += f"{timestamp_ms:04X}"
    return text
