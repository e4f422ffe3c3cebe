"""What every recording must show, whatever the scene (used by the scene tests).

* ``summary.json`` validates against the shipped JSON Schema;
* ``can.asc`` is one bus: every frame, sent or received, on one channel;
* every ODrive's watchdog was read back (TxSdo answers of both endpoints, with the
  values written) before the host asked it for closed loop, and the last heartbeat
  of every ODrive reads IDLE;
* ``telemetry.csv`` writes ``segment`` and ``dwell`` as integers.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import can

from wristctl.canbus.odrive import AxisState, Command, commands, feedback, layout, sdo
from wristctl.canbus.odrive.endpoints import virtual_endpoints
from wristctl.config.motors import load_motors_config
from wristctl.schema import validate_summary
from wristctl.testing.canlog import axis_states_sent, frames

__all__ = ["assert_every_odrive_idle_at_the_end", "assert_recording_contract",
           "assert_watchdog_read_back_before_closed_loop", "axis_states_sent", "frames"]


def assert_watchdog_read_back_before_closed_loop(log: list[can.Message]) -> None:
    eps = virtual_endpoints()
    want = {eps["axis0.config.watchdog_timeout"].id: "float",
            eps["axis0.config.enable_watchdog"].id: "bool"}
    motors = {m.node_id: m for m in load_motors_config().motors if m.protocol == "odrive"}
    for node, spec in motors.items():
        read_back: dict[int, object] = {}
        armed_at = None
        for i, m in enumerate(log):
            n, cmd = layout.split_arbitration_id(m.arbitration_id)
            if n != node:
                continue
            if m.is_rx and cmd == Command.TX_SDO:
                answer = sdo.decode_tx_sdo(m)
                if answer.endpoint_id in want:
                    read_back[answer.endpoint_id] = sdo.unpack_sdo_value(
                        answer.value, want[answer.endpoint_id])
            if (not m.is_rx and cmd == Command.SET_AXIS_STATE
                    and commands.decode_set_axis_state(m).state == AxisState.CLOSED_LOOP_CONTROL):
                armed_at = i
                break
        assert armed_at is not None, f"node {node}: closed loop never requested"
        assert set(read_back) == set(want), f"node {node}: watchdog not read back before {armed_at}"
        timeout_id, enable_id = want
        assert read_back[enable_id] is True
        assert abs(read_back[timeout_id] - spec.watchdog_timeout_s) < 1e-6  # float32 of it


def assert_every_odrive_idle_at_the_end(log: list[can.Message]) -> None:
    last: dict[int, AxisState] = {}
    for m in log:
        n, cmd = layout.split_arbitration_id(m.arbitration_id)
        if m.is_rx and cmd == Command.HEARTBEAT and not m.is_remote_frame:
            last[n] = feedback.decode_heartbeat(m).axis_state
    nodes = {m.node_id for m in load_motors_config().motors if m.protocol == "odrive"}
    assert {n: last.get(n) for n in nodes} == dict.fromkeys(nodes, AxisState.IDLE)


def assert_recording_contract(directory: Path) -> dict:
    """Check a recording of the built-in virtual wrist; returns its summary."""
    summary = json.loads((directory / "summary.json").read_text())
    validate_summary(summary)
    log = frames(directory)
    assert {m.channel for m in log} == {0}, "can.asc must read as one bus (ASC channel 1)"
    assert_watchdog_read_back_before_closed_loop(log)
    assert_every_odrive_idle_at_the_end(log)
    assert summary["disabled_confirmed"] == {n: True for n in summary["following_error"]}
    with (directory / "telemetry.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        int(r["segment"]), int(r["dwell"])  # ValueError on "3.0"
    return summary
