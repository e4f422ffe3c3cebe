"""What a recording's CAN log says about the drives at the end of a run.

The fault campaign's closing rule, read from ``can.asc`` alone (not from what the
controller believes it did): every drive the host asked for closed loop was asked for
IDLE afterwards and confirmed it with an IDLE heartbeat, or was never armed at all.
``tests/recording_contract.py`` and the campaign read the log through these helpers.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import can

from wristctl.canbus.odrive import AxisState, Command

PathLike = str | Path


def frames(directory: PathLike) -> list[can.Message]:
    """Every frame of ``directory/can.asc``, in order."""
    return list(can.LogReader(str(Path(directory) / "can.asc")))


def axis_states_sent(directory: PathLike) -> list[tuple[int, int]]:
    """(node id, requested state) of every Set_Axis_State in the recording's CAN log."""
    out = []
    for msg in frames(directory):
        if msg.is_rx or msg.arbitration_id & 0x1F != Command.SET_AXIS_STATE:
            continue
        out.append((msg.arbitration_id >> 5, struct.unpack("<I", bytes(msg.data[:4]))[0]))
    return out


@dataclass(frozen=True)
class DisarmCheck:
    """The drives' end of a run as its CAN log shows it (ODrive node ids).

    Attributes
    ----------
    armed : frozenset of int
        Nodes the host asked for closed loop.
    idle_sent : frozenset of int
        Of those, the nodes asked for IDLE after their last closed-loop request.
    idle_confirmed : frozenset of int
        Of those armed, the nodes whose heartbeats read IDLE after their last
        closed-loop request (and after the IDLE request, when there is one), up to the
        last heartbeat in the log.  A drive the host could not reach (its sends fail)
        confirms through its own watchdog's disarm.
    frames : int
        Frames in the log.
    """

    armed: frozenset[int]
    idle_sent: frozenset[int]
    idle_confirmed: frozenset[int]
    frames: int

    @property
    def unconfirmed(self) -> frozenset[int]:
        """Armed nodes whose last heartbeat does not confirm IDLE."""
        return self.armed - self.idle_confirmed

    @property
    def ok(self) -> bool:
        """The closing rule: nothing armed, or every armed node asked for IDLE and its
        IDLE confirmed."""
        return self.armed <= (self.idle_sent & self.idle_confirmed)

    def describe(self) -> str:
        """One line for a report, e.g. ``armed 1 2 3; IDLE sent and confirmed``."""
        if not self.armed:
            return f"nothing armed ({self.frames} frames)"
        ids = " ".join(str(n) for n in sorted(self.armed))
        if self.ok:
            return f"armed {ids}; IDLE sent and confirmed"
        missing = []
        not_sent = sorted(self.armed - self.idle_sent)
        if not_sent:
            missing.append("no IDLE sent to " + " ".join(map(str, not_sent)))
        if self.unconfirmed:
            missing.append("IDLE not confirmed by " + " ".join(map(str, sorted(self.unconfirmed))))
        else:
            missing.append("IDLE confirmed")
        return f"armed {ids}; " + ", ".join(missing)


def check_disarmed(directory: PathLike) -> DisarmCheck:
    """Read ``directory/can.asc`` for the closing rule (see :class:`DisarmCheck`)."""
    log = frames(directory)
    last_armed: dict[int, int] = {}
    last_idle: dict[int, int] = {}
    for i, msg in enumerate(log):
        if msg.is_rx or msg.arbitration_id & 0x1F != Command.SET_AXIS_STATE:
            continue
        node = msg.arbitration_id >> 5
        state = struct.unpack("<I", bytes(msg.data[:4]))[0]
        if state == AxisState.CLOSED_LOOP_CONTROL:
            last_armed[node] = i
        elif state == AxisState.IDLE:
            last_idle[node] = i
    idle_sent = {n for n, i in last_armed.items() if last_idle.get(n, -1) > i}
    confirmed = set()
    for node, armed_at in last_armed.items():
        since = max(armed_at, last_idle.get(node, -1))
        beats = [msg.data[4] for msg in log[since + 1:]
                 if msg.is_rx and not msg.is_remote_frame
                 and msg.arbitration_id == (node << 5 | Command.HEARTBEAT)]
        if beats and beats[-1] == AxisState.IDLE:
            confirmed.add(node)
    return DisarmCheck(frozenset(last_armed), frozenset(idle_sent), frozenset(confirmed),
                       len(log))
