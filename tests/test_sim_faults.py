"""Every fault hook produces the fault it claims."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import can
import pytest

from wristctl.canbus import odrive
from wristctl.canbus.odrive import AxisError, AxisState, commands, feedback, sdo
from wristctl.canbus.odrive.endpoints import load_endpoints
from wristctl.clock import SimClock
from wristctl.sim import FaultInjector, FaultyBus, VirtualWrist

HB1, ENC1, ENC2 = 0x21, 0x29, 0x49


@pytest.fixture
def rig(virtual_bus: Callable[..., can.BusABC]) -> Iterator[tuple[can.BusABC, VirtualWrist,
                                                                  SimClock]]:
    clock = SimClock()
    with virtual_bus() as host, virtual_bus() as wbus, VirtualWrist(wbus, clock=clock) as w:
        yield host, w, clock


def collect(host: can.BusABC, clock: SimClock, seconds: float, dt: float = 0.001,
            command: Callable[[], None] | None = None) -> list[tuple[float, can.Message]]:
    out = []
    end = clock.now() + seconds
    while clock.now() < end - 1e-12:
        if command is not None:
            command()
        clock.advance(dt)
        msg = host.recv(0)
        while msg is not None:
            out.append((clock.now(), msg))
            msg = host.recv(0)
    return out


def enable_all(host: can.BusABC) -> None:
    """Enable the watchdog (0.2 s, over SDO, as a client does) and closed loop."""
    eps = load_endpoints()
    for n in (1, 2, 3):
        for path, value in (("axis0.config.watchdog_timeout", 0.2),
                            ("axis0.config.enable_watchdog", True)):
            ep = eps[path]
            host.send(sdo.encode_rx_sdo(n, odrive.SdoOpcode.WRITE, ep.id,
                                           sdo.pack_sdo_value(value, ep.type)))
        host.send(commands.encode_set_axis_state(n, AxisState.CLOSED_LOOP_CONTROL))


def keep_alive(host: can.BusABC) -> Callable[[], None]:
    def send() -> None:
        for n in (1, 2, 3):
            host.send(commands.encode_set_input_pos(n, 0.0, 0.0, 0.0))
    return send


def test_drop_by_id_in_the_rx_direction(rig: tuple[can.BusABC, VirtualWrist, SimClock]) -> None:
    host, wrist, clock = rig
    rule = wrist.faults.drop(ids=0x27, direction="rx")  # Set_Axis_State of node 1
    enable_all(host)
    collect(host, clock, 0.2, command=keep_alive(host))
    assert rule.hits == 1
    assert wrist.drive("M1").state is AxisState.IDLE
    assert wrist.drive("M2").state is AxisState.CLOSED_LOOP_CONTROL


def test_drop_at_a_rate_is_seeded_and_counted(rig: tuple[can.BusABC, VirtualWrist,
                                                          SimClock]) -> None:
    host, wrist, clock = rig
    rule = wrist.faults.drop(ids=[ENC1], rate=0.3, direction="tx")
    got = [m for _, m in collect(host, clock, 1.0)]
    n = sum(1 for m in got if m.arbitration_id == ENC1)
    sent = 201  # 200 Hz for 1 s, starting at 0
    assert n + rule.hits == sent
    assert 0.2 < rule.hits / sent < 0.4
    assert sum(1 for m in got if m.arbitration_id == ENC2) == sent  # other ids untouched


def test_delay_makes_frames_late(rig: tuple[can.BusABC, VirtualWrist, SimClock]) -> None:
    host, wrist, clock = rig
    rule = wrist.faults.delay(0.03, ids=HB1, direction="tx", count=3)
    got = collect(host, clock, 0.55)
    arrivals = [t for t, m in got if m.arbitration_id == HB1]
    # Heartbeats are due every 0.1 s from 0; the first three arrive 30 ms late.
    assert arrivals[:3] == pytest.approx([0.03, 0.13, 0.23])
    assert arrivals[3:6] == pytest.approx([0.3, 0.4, 0.5])
    assert rule.hits == 3


def test_delayed_commands_reach_the_drive_late(rig: tuple[can.BusABC, VirtualWrist,
                                                          SimClock]) -> None:
    host, wrist, clock = rig
    wrist.faults.delay(0.05, ids=0x27, direction="rx")
    host.send(commands.encode_set_axis_state(1, AxisState.CLOSED_LOOP_CONTROL))
    clock.advance(0.049)
    assert wrist.drive("M1").state is AxisState.IDLE
    clock.advance(0.002)
    assert wrist.drive("M1").state is AxisState.CLOSED_LOOP_CONTROL


def test_corrupt_flips_exactly_one_payload_bit(rig: tuple[can.BusABC, VirtualWrist,
                                                          SimClock]) -> None:
    host, wrist, clock = rig
    rule = wrist.faults.corrupt(ids=ENC1, direction="tx")
    got = [m for _, m in collect(host, clock, 0.1) if m.arbitration_id == ENC1]
    # At rest the estimates are (0.0, 0.0): all-zero payloads with one bit set.
    assert got and all(sum(bin(b).count("1") for b in m.data) == 1 for m in got)
    assert len({bytes(m.data) for m in got}) > 1  # a random bit, not always the same one
    assert rule.hits == len(got)


def test_rules_respect_their_time_window() -> None:
    inj = FaultInjector(seed=1)
    rule = inj.drop(start_s=1.0, stop_s=2.0)
    msg = feedback.encode_heartbeat(1, 0, AxisState.IDLE)
    assert inj.process(msg, 0.5, "tx") is not None
    assert inj.process(msg, 1.5, "rx") is None
    assert inj.process(msg, 2.0, "tx") is not None
    assert rule.hits == 1
    with pytest.raises(ValueError, match="rate"):
        inj.drop(rate=1.5)


def test_silent_drive_sends_nothing_and_its_watchdog_trips(
        rig: tuple[can.BusABC, VirtualWrist, SimClock]) -> None:
    host, wrist, clock = rig
    enable_all(host)
    collect(host, clock, 0.1, command=keep_alive(host))
    wrist.silence("M2")
    got = collect(host, clock, 0.5, command=keep_alive(host))
    assert not [m for _, m in got if m.arbitration_id >> 5 == 2]
    assert [m for _, m in got if m.arbitration_id >> 5 == 1]
    wrist.unsilence("M2")
    got = collect(host, clock, 0.2, command=keep_alive(host))
    hb = [feedback.decode_heartbeat(m) for _, m in got if m.arbitration_id == 0x41]
    assert hb and hb[-1].axis_error & AxisError.WATCHDOG_TIMER_EXPIRED


def test_drive_error_shows_in_heartbeat_and_disarms(
        rig: tuple[can.BusABC, VirtualWrist, SimClock]) -> None:
    host, wrist, clock = rig
    enable_all(host)
    collect(host, clock, 0.1, command=keep_alive(host))
    wrist.raise_error("M3", AxisError.DC_BUS_OVER_CURRENT)
    got = collect(host, clock, 0.15, command=keep_alive(host))
    hb = [feedback.decode_heartbeat(m) for _, m in got if m.arbitration_id == 0x61]
    assert hb[-1].axis_state is AxisState.IDLE
    assert hb[-1].axis_error == AxisError.DC_BUS_OVER_CURRENT
    assert "too much current" in odrive.describe_errors(int(hb[-1].axis_error))


def test_reboot_goes_silent_then_idle_and_re_zeroes(
        rig: tuple[can.BusABC, VirtualWrist, SimClock]) -> None:
    host, wrist, clock = rig
    enable_all(host)
    collect(host, clock, 1.0, command=lambda: host.send(
        commands.encode_set_input_pos(1, 0.02, 0.0, 0.0)))
    t_reboot = clock.now()
    wrist.reboot("M1")
    got = collect(host, clock, 0.7)
    node1 = [(t, m) for t, m in got if m.arbitration_id >> 5 == 1]
    first = node1[0][0]
    assert first == pytest.approx(t_reboot + 0.5, abs=1e-3)  # boot_time_s
    hb = feedback.decode_heartbeat(next(m for _, m in node1 if m.arbitration_id == HB1))
    assert hb.axis_state is AxisState.IDLE and hb.axis_error == 0
    enc = feedback.decode_encoder_estimates(next(m for _, m in node1 if m.arbitration_id == ENC1))
    assert enc.position_rev == 0.0  # an incremental encoder starts from zero
    assert wrist.joint_positions()["M1"] == pytest.approx(0.02 * 6.283185307, abs=1e-4)


def test_faulty_bus_send_raises_on_command(virtual_bus: Callable[..., can.BusABC]) -> None:
    with virtual_bus() as inner, virtual_bus() as peer, FaultyBus(inner) as bus:
        msg = commands.encode_estop(1)
        bus.fail_sends(2)
        for _ in range(2):
            with pytest.raises(can.CanOperationError, match="injected"):
                bus.send(msg)
        bus.send(msg)
        assert peer.recv(timeout=0.1) is not None
        bus.fail_sends(None)
        with pytest.raises(can.CanOperationError):
            bus.send(msg)
        bus.heal()
        bus.send(msg)
        assert bus.send_failures == 3
        peer.send(feedback.encode_heartbeat(1, 0, AxisState.IDLE))
        assert bus.recv(timeout=0.1) is not None  # receiving is untouched


def test_wrist_counts_sends_the_bus_refuses(virtual_bus: Callable[..., can.BusABC]) -> None:
    clock = SimClock()
    with virtual_bus() as host, virtual_bus() as inner, FaultyBus(inner) as wbus, \
            VirtualWrist(wbus, clock=clock) as wrist:
        wbus.fail_sends(5)
        clock.advance(0.05)
        assert wrist.counters.tx_failed == 5
        assert "injected" in wrist.counters.last_tx_error
        assert host.recv(0) is not None
