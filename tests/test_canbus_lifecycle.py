"""The drive watchdog verified, one endpoint table per firmware, the end of a run
confirmed, and the CAN log as one bus."""

from __future__ import annotations

import copy
import dataclasses
import json
from pathlib import Path

import can
import pytest
from tests.recording_contract import frames

from conftest import FakeClock, FakeODrive, PumpClock, pump
from wristctl.canbus.driver import (
    EndpointTableMismatch,
    MotorDriver,
    WatchdogNotArmed,
)
from wristctl.canbus.echo import EchoFilterBus, echoes_own_frames
from wristctl.canbus.odrive import AxisState, Command, commands, feedback, layout, sdo
from wristctl.canbus.odrive.endpoints import load_endpoints, parse_endpoints, virtual_endpoints
from wristctl.cli import main
from wristctl.cli.bus_options import endpoint_choice
from wristctl.config.motors import load_motors_config
from wristctl.control.recorder import RecordingBus, log_channel
from wristctl.errors import ConfigError, UsageError
from wristctl.paths import default_config_dir
from wristctl.schema import load_schema, validate_summary
from wristctl.session import prepare, run_scene
from wristctl.sim.config import load_sim_config

TABLE = json.loads((default_config_dir() / "odrive_endpoints.json").read_text())


def table_file(tmp_path: Path, **changes: object) -> Path:
    doc = copy.deepcopy(TABLE)
    doc.update(changes)
    path = tmp_path / "flat_endpoints.json"
    path.write_text(json.dumps(doc))
    return path


# ------------------------------------------------------------------ endpoint tables

def test_a_firmware_table_layout_is_accepted() -> None:
    # Entries wristctl never touches may have any type (uint64 serial numbers,
    # functions without access), as in ODrive's published flat_endpoints.json.
    doc = {"fw_version": "0.6.11-1", "hw_version": "4.4.58", "endpoints": {
        "serial_number": {"id": 1, "type": "uint64", "access": "r"},
        "reboot": {"id": 2, "type": "function", "inputs": [], "outputs": []},
        "axis0.config.enable_watchdog": {"id": 300, "type": "bool", "access": "rw"},
        "axis0.config.watchdog_timeout": {"id": 301, "type": "float", "access": "rw"},
    }}
    t = parse_endpoints(doc, "flat_endpoints.json")
    assert t.fw_tuple == (0, 6, 11) and t.hw_tuple == (4, 4, 58) and not t.virtual_drive
    assert t["reboot"].is_function and not t["serial_number"].sdo_value
    assert virtual_endpoints().virtual_drive and virtual_endpoints().hw_version == "0.0.0"


@pytest.mark.parametrize(("change", "key"), [
    ({"fw_version": "six"}, "fw_version"),
    ({"fw_version": None}, "fw_version"),
    ({"hw_version": 3}, "hw_version"),
    ({"endpoints": {"axis0.config.enable_watchdog": {"id": 1, "type": "bool", "access": "rw"}}},
     "endpoints.axis0.config.watchdog_timeout"),
    ({"endpoints": {"axis0.config.enable_watchdog": {"id": 1, "type": "bool", "access": "r"},
                    "axis0.config.watchdog_timeout": {"id": 2, "type": "float", "access": "rw"}}},
     "endpoints.axis0.config.enable_watchdog.access"),
    ({"endpoints": {"axis0.config.enable_watchdog": {"id": 1, "type": "uint8", "access": "rw"},
                    "axis0.config.watchdog_timeout": {"id": 2, "type": "float", "access": "rw"}}},
     "endpoints.axis0.config.enable_watchdog.type"),
    ({"endpoints": {"x": {"id": 70000, "type": "float"}}}, "endpoints.x.id"),
])
def test_a_bad_table_names_the_file_and_the_key(tmp_path, change, key) -> None:
    path = table_file(tmp_path, **change)
    with pytest.raises(ConfigError) as info:
        load_endpoints(path)
    assert info.value.source == str(path) and info.value.key == key


def test_a_table_that_is_not_json_exits_2_naming_the_file(tmp_path, capsys) -> None:
    bad = tmp_path / "flat_endpoints.json"
    bad.write_text('{"fw_version": "0.6.10", "endpoints": {')
    assert main(["run", "stiffen", "--endpoints", str(bad)]) == 2
    assert f"{bad}: <file>: not valid JSON" in capsys.readouterr().err


# ------------------------------------------------------------------ version and watchdog

def test_a_mismatched_table_is_refused_with_nothing_armed(tmp_path) -> None:
    table = load_endpoints(table_file(tmp_path, fw_version="0.6.11", hw_version="3.6.56",
                                      virtual_drive=False))
    record = tmp_path / "rec"
    with pytest.raises(EndpointTableMismatch) as info:
        run_scene("stiffen", prepared=prepare("stiffen"), record_dir=record, endpoints=table,
                  handle_signals=False)
    text = str(info.value)
    assert str(table.source) in text and "firmware 0.6.11, hardware 3.6.56" in text
    assert "reports firmware 0.6.10, hardware 0.0.0" in text
    assert "docs.odriverobotics.com/releases/firmware" in text
    sent = [(layout.split_arbitration_id(m.arbitration_id), m) for m in frames(record)
            if not m.is_rx]
    # Get_Version, then only IDLE: no SDO, no closed loop, no setpoint.
    assert {cmd for (_n, cmd), _m in sent} == {Command.GET_VERSION, Command.SET_AXIS_STATE}
    assert {commands.decode_set_axis_state(m).state for (_n, cmd), m in sent
            if cmd == Command.SET_AXIS_STATE} == {AxisState.IDLE}
    summary = json.loads((record / "summary.json").read_text())
    validate_summary(summary)
    assert summary["final_state"] == "FAULT" and summary["faults"][0]["kind"] == "enable"
    assert summary["drive_watchdog"]["drives"]["M1"]["table_matches"] is False
    assert summary["disabled_confirmed"] == {"M1": True, "M2": True, "M3": True}


def test_firmware_0_6_11_confirms_writes_and_the_read_back_takes_the_answer_after(
        tmp_path) -> None:
    table = load_endpoints(table_file(tmp_path, fw_version="0.6.11"))
    sim = dataclasses.replace(load_sim_config(), odrive=dataclasses.replace(
        load_sim_config().odrive, firmware_version=(0, 6, 11)))
    record = tmp_path / "rec"
    summary = run_scene("stiffen", prepared=prepare("stiffen"), record_dir=record,
                        endpoints=table, sim=sim, handle_signals=False)
    assert summary["faults"] == []
    checks = summary["drive_watchdog"]["drives"]
    assert {n: (c["fw_version"], c["armed"]) for n, c in checks.items()} == {
        n: ("0.6.11", True) for n in ("M1", "M2", "M3")}
    # Two TxSdo per endpoint and drive: the write's confirmation, then the read's answer.
    tx_sdo = [m for m in frames(record) if m.is_rx
              and layout.split_arbitration_id(m.arbitration_id)[1] == Command.TX_SDO]
    assert len(tx_sdo) == 3 * 2 * 2


def _rig(virtual_bus, **fake: object):
    cfg = load_motors_config()
    host, drive_bus = virtual_bus(), virtual_bus()
    drives = [FakeODrive(drive_bus, m.node_id, **fake) for m in cfg.motors]
    clock = FakeClock()
    driver_clock = PumpClock(clock, lambda: pump(drive_bus, drives))  # its waits answer
    return host, drive_bus, drives, MotorDriver(host, cfg, clock=driver_clock), clock


def test_a_drive_that_does_not_answer_the_read_back_is_not_armed(virtual_bus) -> None:
    host, bus, drives, driver, _ = _rig(virtual_bus)
    drives[1].sdo_silent = True
    with host, bus, pytest.raises(WatchdogNotArmed, match=r"M2 \(odrive id 2\): no TxSdo"):
        driver.await_enabled(0.01, 0.2)
    assert not any(layout.split_arbitration_id(m.arbitration_id)[1] == Command.SET_AXIS_STATE
                   for d in drives for m in d.received)
    assert driver.drive_checks["M1"].armed and not driver.drive_checks["M2"].armed


def test_a_drive_that_reads_back_another_value_is_not_armed(virtual_bus) -> None:
    host, bus, drives, driver, _ = _rig(virtual_bus)
    timeout_id = virtual_endpoints()["axis0.config.watchdog_timeout"].id
    real = drives[2].react

    def clamps(msg: can.Message) -> None:  # a drive that keeps its own timeout
        real(msg)
        drives[2].sdo[timeout_id] = sdo.pack_sdo_value(1.0, "float")

    drives[2].react = clamps
    with host, bus, pytest.raises(WatchdogNotArmed, match=r"M3 .*reads 1\.0, wrote 0\.2"):
        driver.await_enabled(0.01, 0.2)


def test_no_drive_watchdog_sends_no_check_and_is_recorded(tmp_path) -> None:
    summary = run_scene("stiffen", prepared=prepare("stiffen"), record_dir=tmp_path,
                        drive_watchdog=False, handle_signals=False)
    assert summary["drive_watchdog"]["checked"] is False
    assert "--no-drive-watchdog" in summary["drive_watchdog"]["reason"]
    validate_summary(summary)
    cmds = {layout.split_arbitration_id(m.arbitration_id)[1] for m in frames(tmp_path)
            if not m.is_rx}
    assert Command.RX_SDO not in cmds and Command.GET_VERSION not in cmds


def test_the_virtual_table_is_refused_on_a_real_bus(tmp_path, capsys) -> None:
    class Args:
        endpoints = None
        no_drive_watchdog = False

    with pytest.raises(UsageError, match=r"virtual ODrive: on a real bus .*--no-drive-watchdog"):
        endpoint_choice(Args(), True, "run")
    assert endpoint_choice(Args(), False, "run")[1] is True  # the built-in virtual wrist
    Args.no_drive_watchdog = True
    assert endpoint_choice(Args(), True, "run") == (None, False)
    assert "NOT armed" in capsys.readouterr().err
    Args.endpoints = str(table_file(tmp_path))
    with pytest.raises(UsageError, match="contradict"):
        endpoint_choice(Args(), True, "run")
    # From the command line: refused before any bus is opened (exit 2).
    assert main(["run", "stiffen", "--interface", "virtual", "--channel", "x"]) == 2
    assert "endpoint table of wristctl's virtual ODrive" in capsys.readouterr().err


# ------------------------------------------------------------------ the end of a run

def test_a_drive_that_never_confirms_idle_is_retried_then_estopped(virtual_bus) -> None:
    host, bus, drives, driver, _ = _rig(virtual_bus)
    for d in drives:
        d.state = AxisState.CLOSED_LOOP_CONTROL
    drives[1].silent = True  # M2 hears everything and answers nothing
    with host, bus:
        report = driver.shut_down(0.01)
    assert report.confirmed == {"M1": True, "M2": False, "M3": True}
    assert report.unconfirmed == ("M2",)
    assert report.retried == ("M2",) and report.estopped == ("M2",)
    sent_m2 = [layout.split_arbitration_id(m.arbitration_id)[1] for m in drives[1].received]
    assert sent_m2 == [Command.SET_AXIS_STATE, Command.SET_AXIS_STATE, Command.ESTOP]
    # The others got one IDLE each and confirmed it.
    assert [layout.split_arbitration_id(m.arbitration_id)[1]
            for m in drives[0].received] == [Command.SET_AXIS_STATE]


def test_an_unconfirmed_disable_ends_the_run_with_exit_1_naming_the_drive(tmp_path) -> None:
    from wristctl.cli.run_cmd import summary_exit_code
    from wristctl.session import open_scene

    with open_scene("stiffen", prepared=prepare("stiffen"), record_dir=tmp_path) as run:
        wrist, controller = run.rig.wrist, run.controller
        # M3 goes silent just as the scene ends: its feedback goes stale, and it can
        # confirm nothing.
        t_end = controller.total_s
        controller.clock.call_at(t_end, lambda: wrist.silence("M3"))
        summary = run.run(handle_signals=False)
    assert summary["disabled_confirmed"]["M3"] is False
    assert summary["disabled_confirmed"]["M1"] is True
    assert any(f["kind"] == "disable" and "M3" in f["detail"] for f in summary["faults"])
    assert summary["shutdown"]["estopped"] == ["M3"]
    assert summary_exit_code(summary) == 1
    validate_summary(summary)


# ------------------------------------------------------------------ one bus in can.asc

class _Echoing(can.BusABC):
    """A medium that delivers every frame sent back to the sender, channel kept (as
    udp_multicast does), plus the frames a peer sends."""

    def __init__(self) -> None:
        self.queue: list[can.Message] = []
        super().__init__(channel=None)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.queue.append(copy.copy(msg))

    def _recv_internal(self, timeout):
        return (self.queue.pop(0) if self.queue else None), False


def test_echo_filter_drops_own_frames_and_keeps_the_peers() -> None:
    inner = _Echoing()
    with EchoFilterBus(inner) as bus:
        sent = commands.encode_set_input_pos(1, 0.5)
        bus.send(sent)
        inner.queue.append(feedback.encode_heartbeat(1, 0, AxisState.IDLE))
        bus.send(commands.encode_set_axis_state(1, AxisState.IDLE))
        got = [bus.recv(timeout=0.0) for _ in range(2)]
        assert sent.channel is None  # the caller's frame is not changed
    assert [layout.split_arbitration_id(m.arbitration_id)[1] if m else None
            for m in got] == [Command.HEARTBEAT, None]
    assert bus.echoes == 2
    assert not echoes_own_frames(inner)


class _Named:
    def __init__(self, channel: object) -> None:
        self.channel = channel


@pytest.mark.parametrize(("channel", "number"), [
    ("can0", 0), ("can1", 1), ("vcan0", 0), ("vcan12", 12), ("239.74.163.2", 0),
    ("wristctl-run-1a2b3c", 0), (None, 0), (3, 0)])
def test_log_channel(channel, number) -> None:
    assert log_channel(_Named(channel)) == number


def test_sent_and_received_frames_are_one_channel_in_every_format(tmp_path) -> None:
    path = tmp_path / "can.asc"
    inner = _Echoing()
    writer = can.ASCWriter(str(path))
    with RecordingBus(inner, writer, lambda: 1.0, channel=log_channel(_Named("can1"))) as bus:
        bus.send(commands.encode_set_axis_state(1, AxisState.IDLE))
        rx = feedback.encode_heartbeat(1, 0, AxisState.IDLE)
        rx.channel = "can1"  # as SocketCAN stamps a received frame
        inner.queue[:] = [rx]
        assert bus.recv(timeout=0.0) is not None
    writer.stop()
    columns = [line.split()[1] for line in path.read_text().splitlines()
               if line.strip() and line.split()[0][0].isdigit() and "Start" not in line]
    assert columns == ["2", "2"]  # can1 -> ASC channel 2: python-can's numbering
    log = list(can.LogReader(str(path)))
    assert {m.channel for m in log} == {1} and [m.is_rx for m in log] == [False, True]
    # can-utils' candump log and python-can's CSV, converted from it: one interface.
    candump = tmp_path / "can.log"
    with can.CanutilsLogWriter(str(candump)) as out:
        for m in log:
            out.on_message_received(m)
    assert {line.split()[1] for line in candump.read_text().splitlines()} == {"can1"}


def test_the_schemas_are_valid_draft_2020_12(capsys) -> None:
    import jsonschema

    from wristctl.control.recorder import TELEMETRY_COLUMNS

    for name in ("summary", "telemetry"):
        assert main(["schema", name]) == 0
        printed = json.loads(capsys.readouterr().out)
        assert printed == load_schema(name)
        jsonschema.Draft202012Validator.check_schema(printed)
    assert tuple(load_schema("telemetry")["x-order"]) == TELEMETRY_COLUMNS
