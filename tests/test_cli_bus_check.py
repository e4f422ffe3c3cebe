"""Shared bus options and ``wristctl bus-check`` over the virtual bus."""

from __future__ import annotations

import argparse
import json
import uuid

import can
import pytest

from conftest import DriveThread, FakeODrive
from wristctl.canbus.odrive import AxisError, AxisState
from wristctl.cli import UsageError, main
from wristctl.cli.bus_check_cmd import bus_check
from wristctl.cli.bus_options import add_bus_options, bus_config, open_bus
from wristctl.config.motors import load_motors_config


def parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_bus_options(p)
    return p.parse_args(argv)


@pytest.fixture
def no_can_config(monkeypatch, tmp_path):
    """Hide any python-can configuration of the machine running the tests."""
    for var in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG", "CAN_BUSTYPE"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(can, "rc", {})
    monkeypatch.setattr(can.util, "CONFIG_FILES", [str(tmp_path / "none.ini")])
    monkeypatch.chdir(tmp_path)


def test_options_open_the_named_bus(no_can_config):
    args = parse(["--interface", "virtual", "--channel", f"t-{uuid.uuid4().hex}",
                  "--bitrate", "500000"])
    assert bus_config(args)["bitrate"] == 500000
    with open_bus(args) as bus:
        assert isinstance(bus, can.BusABC)
        assert bus.channel_info.startswith("Virtual bus channel")
    assert bus._is_shutdown


def test_environment_fills_what_the_options_leave_out(no_can_config, monkeypatch):
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "from-env")
    cfg = bus_config(parse([]))
    assert (cfg["interface"], cfg["channel"]) == ("virtual", "from-env")
    assert bus_config(parse(["--channel", "cli"]))["channel"] == "cli"


def test_no_bus_anywhere_uses_the_default_or_says_how_to_name_one(no_can_config, virtual_bus):
    args = parse([])
    assert bus_config(args) is None
    with pytest.raises(UsageError, match="no CAN bus given: pass --interface"):
        open_bus(args)
    made = virtual_bus()
    with open_bus(args, default=lambda: made) as bus:
        assert bus is made
    with pytest.raises(UsageError, match="no interface"):
        open_bus(parse(["--channel", "can0"]))


def test_unknown_interface_is_a_usage_error(no_can_config):
    with pytest.raises(UsageError, match=r"Unknown interface type.*python-can knows: .*virtual"):
        open_bus(parse(["--interface", "nosuchcan", "--channel", "x"]))


def run_bus_check(channel: str, capsys, *extra: str) -> tuple[int, str]:
    code = main(["bus-check", "--interface", "virtual", "--channel", channel,
                 "--listen-s", "0.3", *extra])
    return code, capsys.readouterr().out


def test_bus_check_reports_answering_drives_state_errors_and_rates(capsys, no_can_config):
    channel = f"wristctl-test-{uuid.uuid4().hex}"
    cfg = load_motors_config()
    with can.Bus(interface="virtual", channel=channel) as drive_bus:
        drives = [FakeODrive(drive_bus, 1, state=AxisState.CLOSED_LOOP_CONTROL),
                  FakeODrive(drive_bus, 3, error=AxisError.MOTOR_OVER_TEMP)]
        with DriveThread(drive_bus, drives, period_s=0.01):
            code, out = run_bus_check(channel, capsys, "--json")
    assert code == 1  # M2 is missing and M3 reports an error
    report = {m["name"]: m for m in json.loads(out)["motors"]}
    assert report["M1"]["answered"] is True
    assert report["M1"]["axis_state"] == "CLOSED_LOOP_CONTROL"
    assert report["M1"]["errors"] == "no error"
    assert report["M1"]["ok"] is True
    assert report["M1"]["heartbeat_rate_hz"] > 5.0
    assert report["M1"]["encoder_rate_hz"] > 5.0
    assert report["M1"]["expected_encoder_rate_hz"] == cfg.motors[0].cyclic_rates_hz[
        "encoder_estimates"]
    assert report["M2"]["answered"] is False
    assert report["M2"]["errors"] == "no answer"
    assert report["M3"]["errors"].startswith("MOTOR_OVER_TEMP")
    assert report["M3"]["ok"] is False
    # The check asked every drive for its errors (one RTR Get_Error each).
    assert all(any(m.is_remote_frame for m in d.received) for d in drives)


def test_bus_check_table_and_success(capsys, no_can_config):
    channel = f"wristctl-test-{uuid.uuid4().hex}"
    with can.Bus(interface="virtual", channel=channel) as drive_bus:
        drives = [FakeODrive(drive_bus, n) for n in (1, 2, 3)]
        with DriveThread(drive_bus, drives, period_s=0.01):
            code, out = run_bus_check(channel, capsys)
    assert code == 0
    lines = out.splitlines()
    assert lines[0].startswith("listened 0.3 s; endpoint table ")
    assert lines[0].endswith("(the virtual ODrive's): firmware 0.6.10, hardware 0.0.0")
    assert "heartbeat Hz" in lines[1]
    for name in ("M1", "M2", "M3"):
        row = next(line for line in lines if line.startswith(name))
        assert " yes " in row
        assert "IDLE" in row
        # Get_Version of the table's firmware; the watchdog read back: off, as shipped.
        assert row.split()[7:11] == ["0.6.10", "0.0.0", "ok", "off"]
        assert row.endswith("no error")


def test_bus_check_direct_call_with_nobody_on_the_bus(virtual_bus):
    with virtual_bus() as bus:
        reports = bus_check(bus, load_motors_config(), 0.05)
    assert [r.answered for r in reports] == [False, False, False]
    assert not any(r.ok for r in reports)
