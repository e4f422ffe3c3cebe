"""``wristctl sim`` as a process-like server on a real-time bus (bounded waits only)."""

from __future__ import annotations

import struct
import threading
import uuid
from pathlib import Path

import can
import pytest

from wristctl.cli import main
from wristctl.pose import CsvPoseSource

HAS_VCAN = Path("/sys/class/net/vcan0").exists()

INTERFACES = [
    pytest.param("virtual", id="virtual"),
    pytest.param("socketcan", id="vcan0", marks=[
        pytest.mark.vcan,
        pytest.mark.skipif(not HAS_VCAN, reason="no SocketCAN vcan0 on this kernel"),
    ]),
]


@pytest.mark.parametrize("interface", INTERFACES)
def test_sim_serves_a_doc_client_in_real_time(interface: str, tmp_path: Path) -> None:
    channel = "vcan0" if interface == "socketcan" else f"wristctl-cli-{uuid.uuid4().hex}"
    csv_path = tmp_path / "poses.csv"
    result: list[int] = []
    with can.Bus(interface=interface, channel=channel) as host:
        server = threading.Thread(target=lambda: result.append(main([
            "sim", "--interface", interface, "--channel", channel, "--duration", "1.5",
            "--pose-csv", str(csv_path)])))
        server.start()
        try:
            state = None
            for _ in range(300):  # at most 300 × 5 ms of waiting
                host.send(can.Message(arbitration_id=1 << 5 | 0x07,
                                      data=struct.pack("<I", 8), is_extended_id=False))
                msg = host.recv(timeout=0.005)
                while msg is not None:
                    if msg.arbitration_id == 1 << 5 | 0x01:
                        state = struct.unpack("<IB", bytes(msg.data)[:5])
                    msg = host.recv(timeout=0.0)
                if state == (0, 8):
                    break
            assert state == (0, 8)  # no error, CLOSED_LOOP_CONTROL
        finally:
            server.join(timeout=10.0)
    assert not server.is_alive() and result == [0]
    poses = CsvPoseSource(csv_path)
    assert len(poses) > 30  # 60 Hz for 1.5 s, flushed as it ran


def test_sim_bad_plant_overlay_is_a_usage_error(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "plant.yaml"
    bad.write_text("elements:\n  - {name: q99, stiffness_N_per_m: 1.0}\n", encoding="utf-8")
    rc = main(["sim", "--interface", "virtual", "--channel", f"x-{uuid.uuid4().hex}",
               "--plant", str(bad), "--duration", "0.1"])
    assert rc == 2
    assert "q99" in capsys.readouterr().err


def test_sim_without_a_bus_says_how_to_name_one(capsys: pytest.CaptureFixture[str],
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    for var in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(can, "rc", {})
    monkeypatch.setattr(can.util, "load_file_config", lambda *a, **k: {})
    rc = main(["sim", "--duration", "0.1"])
    assert rc == 2
    assert "--interface" in capsys.readouterr().err


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT", "SIGHUP"])
def test_a_stop_signal_ends_the_sim_with_its_report(sig: str) -> None:
    """Any stop signal ends ``wristctl sim`` through its serving loop: exit 0 with the
    closing report, which the HIL cases read.  The handler only sets a flag (a lock
    taken in a handler, as ``threading.Event.set`` takes one, can deadlock)."""
    import signal

    from wristctl.sim.process import SimProcess

    sim = SimProcess(["--interface", "virtual", "--channel",
                      f"wristctl-signal-{uuid.uuid4().hex}", "--duration", "60"])
    sim.proc.send_signal(getattr(signal, sig))
    try:
        sim.proc.wait(timeout=15.0)
    finally:
        log = sim.stop()
    assert sim.proc.returncode == 0, log
    assert "wristctl sim: stopped after" in log and "killed" not in log, log


def test_stop_flag_is_polled_as_an_event() -> None:
    from wristctl.interrupts import StopFlag

    flag = StopFlag()
    assert not flag.is_set() and not flag.wait(0.0)
    flag(15)
    flag(2)  # a later signal does not replace the first
    assert flag.is_set() and flag.wait(10.0) and flag.signum == 15  # no sleep once set
