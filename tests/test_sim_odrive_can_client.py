"""Interoperability with PyPI ``odrive-can``: its shipped official DBC against
``config/odrive_cansimple.dbc`` message by message, and its client driving the
virtual wrist over a python-can ``virtual`` bus (the cross-process run of the same
session is in ``tests/hil_cases.py``)."""

from __future__ import annotations

import asyncio
import sys
from collections.abc import Callable

import can
import cantools
import pytest

from wristctl.canbus.odrive import Command, layout
from wristctl.clock import RealClock
from wristctl.config.motors import load_motors_config
from wristctl.paths import default_config_file
from wristctl.sim import VirtualWrist

pytestmark = pytest.mark.skipif(sys.version_info < (3, 11),
                                reason="odrive-can needs Python >= 3.11")

NODES = {m.name: m.node_id for m in load_motors_config().motors}
# Where this DBC differs from the official one on purpose (each checked below).
CYCLE_TIME_FROM_MOTORS_YAML = {Command.GET_ENCODER_ESTIMATES}  # 200 Hz, not the 100 Hz default
# Streamed here (motors.yaml iq: 50 Hz, so that recordings hold Iq), on request upstream.
CYCLIC_HERE_ONLY = {Command.GET_IQ: 20}
NOT_CYCLIC_HERE = {Command.GET_VERSION}  # the 0.6.10 firmware's version message: not enabled


@pytest.fixture(scope="module")
def official() -> cantools.database.Database:
    from odrive_can.utils import get_dbc_path

    return cantools.database.load_file(str(get_dbc_path()), database_format="dbc")


@pytest.fixture(scope="module")
def ours() -> cantools.database.Database:
    return cantools.database.load_file(str(default_config_file("odrive_cansimple.dbc")),
                                       database_format="dbc")


def _cycle(m: cantools.database.Message) -> int | None:
    return m.cycle_time or None


@pytest.mark.parametrize("cmd", list(Command), ids=[c.name for c in Command])
def test_every_message_matches_the_official_dbc(official, ours, cmd: Command) -> None:
    theirs = official.get_message_by_frame_id(int(cmd))  # Axis0
    assert theirs.name == f"Axis0_{theirs.name.split('_', 1)[1]}"
    for motor, node in NODES.items():
        mine = ours.get_message_by_frame_id(layout.arbitration_id(node, cmd))
        assert mine.name.split("_", 1)[1] == theirs.name.split("_", 1)[1]
        assert mine.name.startswith(f"{motor}_")
        assert (mine.length, mine.is_extended_frame) == (theirs.length, theirs.is_extended_frame)
        assert mine.senders[0] == ("Host" if theirs.senders[0] == "Master" else motor)
        want = {s.name: s for s in theirs.signals}
        got = {s.name: s for s in mine.signals}
        assert set(got) == set(want)
        for name, s in want.items():
            g = got[name]
            assert (g.start, g.length, g.byte_order, g.scale, g.offset, g.is_float,
                    g.is_multiplexer) == (s.start, s.length, s.byte_order, s.scale,
                                          s.offset, s.is_float, s.is_multiplexer), name
            if not s.is_float:  # the official DBC marks floats unsigned; the bits agree
                assert g.is_signed == s.is_signed, name
            want_choices = {int(k): str(v) for k, v in (s.choices or {}).items()}
            got_choices = {int(k): str(v) for k, v in (g.choices or {}).items()}
            assert got_choices == want_choices, name
        if cmd in CYCLE_TIME_FROM_MOTORS_YAML:
            assert _cycle(theirs) and _cycle(mine) == 5
        elif cmd in NOT_CYCLIC_HERE:
            assert _cycle(theirs) and _cycle(mine) is None
        elif cmd in CYCLIC_HERE_ONLY:
            assert _cycle(theirs) is None and _cycle(mine) == CYCLIC_HERE_ONLY[cmd]
        else:
            assert _cycle(mine) == _cycle(theirs), cmd.name


def test_odrive_can_client_drives_the_virtual_wrist(
        virtual_bus: Callable[..., can.BusABC]) -> None:
    from tests.odrive_can_client import check, exercise

    with virtual_bus() as client, virtual_bus() as sdo, virtual_bus() as wbus, \
            VirtualWrist(wbus, clock=RealClock()) as wrist:
        seen = asyncio.run(exercise(client, sdo))
        wrist.check()
    check(seen)
    assert wrist.drive("M1").counters.watchdog_trips == 1
    assert wrist.drive("M1").counters.malformed == 0
