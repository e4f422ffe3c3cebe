"""MotorDriver over python-can's virtual bus against scripted fake drives.

Inline tests pump the fakes by hand (``pump``) so every step is deterministic; the
blocking ``enable`` runs against fakes in a thread paced by bounded ``recv`` waits.
Nothing sleeps.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterator
from dataclasses import dataclass

import can
import pytest
import yaml

from conftest import DriveThread, FakeClock, FakeODrive, PumpClock, pump
from wristctl.canbus import mit, odrive
from wristctl.canbus.driver import BusLoadError, MotorDriver
from wristctl.canbus.odrive import AxisError, AxisState, Command, commands, feedback, layout, sdo
from wristctl.canbus.odrive.endpoints import load_endpoints
from wristctl.config import Where
from wristctl.config.motors import MotorsConfig, load_mit_models, parse_motors_config
from wristctl.errors import CommunicationError, DriveFault
from wristctl.paths import default_config_file

BASE = yaml.safe_load(default_config_file("motors.yaml").read_text())


def config(doc: dict | None = None) -> MotorsConfig:
    return parse_motors_config(doc or BASE, Where("motors.yaml"), load_mit_models())


@dataclass
class Rig:
    host: can.BusABC
    drive_bus: can.BusABC
    drives: list[FakeODrive]
    driver: MotorDriver
    clock: FakeClock

    def exchange(self) -> None:
        """Drives answer what the host sent; the host takes in the answers."""
        pump(self.drive_bus, self.drives)
        self.driver.poll()


@pytest.fixture
def rig(virtual_bus, fake_clock) -> Iterator[Rig]:
    cfg = config()
    with virtual_bus() as host, virtual_bus() as drive_bus:
        drives = [FakeODrive(drive_bus, m.node_id) for m in cfg.motors]
        # The driver's waits let the fake drives answer.
        clock = PumpClock(fake_clock, lambda: pump(drive_bus, drives))
        yield Rig(host, drive_bus, drives, MotorDriver(host, cfg, clock=clock), fake_clock)


def sent_commands(drive: FakeODrive) -> list[Command]:
    return [Command(layout.split_arbitration_id(m.arbitration_id)[1]) for m in drive.received]


# ----------------------------------------------------------------------------- enable


def test_enable_sequence_and_confirmation_by_heartbeat(rig: Rig):
    eps = load_endpoints()
    rig.driver.verify_drives(0.01, 1.0)
    for d in rig.drives:
        # Firmware checked, then the watchdog (off as ODrive ships it) written over SDO
        # (timeout, then enable) and read back, before anything else.
        assert sent_commands(d) == [Command.GET_VERSION] + [Command.RX_SDO] * 4
        reqs = [sdo.decode_rx_sdo(m) for m in d.received[1:5]]
        assert [s.endpoint_id for s in reqs] == [eps["axis0.config.watchdog_timeout"].id,
                                                eps["axis0.config.enable_watchdog"].id] * 2
        assert [s.opcode for s in reqs] == ([odrive.SdoOpcode.WRITE] * 2
                                            + [odrive.SdoOpcode.READ] * 2)
        assert sdo.unpack_sdo_value(reqs[0].value, "float") == pytest.approx(0.2)
        assert sdo.unpack_sdo_value(reqs[1].value, "bool") is True
        d.received.clear()
    check = rig.driver.drive_checks["M1"]
    assert check.armed and check.table_matches and check.watchdog_enabled is True
    assert check.watchdog_timeout_s == pytest.approx(0.2)
    assert (check.fw_version, check.hw_version) == ("0.6.10", "0.0.0")
    rig.driver.request_enable()
    assert rig.driver.enable_status() == {"M1": False, "M2": False, "M3": False}
    rig.exchange()
    assert rig.driver.enable_status() == {"M1": True, "M2": True, "M3": True}
    for d in rig.drives:
        assert sent_commands(d) == [Command.CLEAR_ERRORS, Command.SET_CONTROLLER_MODE,
                                    Command.SET_LIMITS, Command.SET_AXIS_STATE]
        assert d.modes == (3, 1)
        assert d.state is AxisState.CLOSED_LOOP_CONTROL
    # Set_Limits carries the joint velocity limit in motor turns/s.
    assert rig.drives[0].limits == pytest.approx((12.0 / (2 * math.pi), 10.0), rel=1e-6)
    assert rig.drives[2].limits == pytest.approx((10.0, 10.0), rel=1e-6)
    assert rig.driver.state("M1").axis_state is AxisState.CLOSED_LOOP_CONTROL


def test_heartbeat_from_before_the_request_does_not_confirm(rig: Rig):
    for d in rig.drives:
        d.state = AxisState.CLOSED_LOOP_CONTROL
        d.heartbeat()
    rig.driver.poll()
    rig.driver.request_enable()
    assert not any(rig.driver.enable_status().values())


def test_blocking_enable_against_drives_in_a_thread(virtual_bus):
    cfg = config()
    with virtual_bus() as host, virtual_bus() as drive_bus:
        drives = [FakeODrive(drive_bus, m.node_id) for m in cfg.motors]
        with DriveThread(drive_bus, drives, cyclic=False):
            MotorDriver(host, cfg).enable(timeout_s=5.0)
        assert all(d.state is AxisState.CLOSED_LOOP_CONTROL for d in drives)


def test_enable_times_out_naming_the_silent_drive(virtual_bus):
    cfg = config()
    with virtual_bus() as host, virtual_bus() as drive_bus:
        drives = [FakeODrive(drive_bus, m.node_id, silent=(m.name == "M2"))
                  for m in cfg.motors]
        with DriveThread(drive_bus, drives, cyclic=False), \
                pytest.raises(CommunicationError,
                              match=r"no Get_Version answer within 0.5 s") as err:
            MotorDriver(host, cfg).enable(timeout_s=0.5)
        # Refused before anything was armed: no SDO write, no closed-loop request.
        assert all(layout.split_arbitration_id(m.arbitration_id)[1] == Command.GET_VERSION
                   for d in drives for m in d.received)
    assert "M2 (odrive id 2)" in str(err.value)
    assert "M1" not in str(err.value)


def test_enable_without_any_drive_times_out(virtual_bus):
    with virtual_bus() as host, pytest.raises(CommunicationError, match=r"M1.*M2.*M3"):
        MotorDriver(host, config()).enable(timeout_s=0.05)


def test_enable_reports_a_drive_fault_with_decoded_text(rig: Rig):
    rig.drives[2].closed_loop_error = AxisError.DRV_FAULT
    rig.drives[2].heartbeats_per_request = 2
    rig.driver.request_enable()
    rig.exchange()
    with pytest.raises(DriveFault, match=r"M3 \(odrive id 3\).*DRV_FAULT \(the gate driver"):
        rig.driver.enable_status()


def test_blocking_enable_reports_a_drive_stuck_in_idle(virtual_bus):
    cfg = config()
    with virtual_bus() as host, virtual_bus() as drive_bus:
        drives = [FakeODrive(drive_bus, m.node_id) for m in cfg.motors]
        drives[0].closed_loop_error = AxisError.BAD_CONFIG  # one heartbeat only: no fast verdict
        with DriveThread(drive_bus, drives, cyclic=False), \
                pytest.raises(DriveFault, match=r"M1 .* in state IDLE, BAD_CONFIG"):
            MotorDriver(host, cfg).enable(timeout_s=0.5)


# ----------------------------------------------------------------------------- feedback


def test_feedback_is_parsed_into_joint_units_with_clock_timestamps(rig: Rig):
    m1, _, m3 = rig.drives
    m1.position_rev, m1.velocity_rev_s = 0.125, -0.5
    m3.position_rev, m3.velocity_rev_s = 3.0, 2.0
    m1.encoder()
    m3.encoder()
    m3.heartbeat()
    rig.driver.poll()
    s1, s3 = rig.driver.state("M1"), rig.driver.state("M3")
    assert s1.position == pytest.approx(0.125 * 2 * math.pi)
    assert s1.velocity == pytest.approx(-0.5 * 2 * math.pi)
    assert s1.position_turns == 0.125
    assert s3.position == pytest.approx(0.006)
    assert s3.velocity == pytest.approx(0.004)
    assert s3.t_position == s3.t_heartbeat == rig.clock.t
    assert s3.axis_state is AxisState.IDLE
    assert (s1.heartbeats, s3.heartbeats, s3.position_updates) == (0, 1, 1)


def test_requested_iq_torques_and_errors_are_parsed(rig: Rig):
    rig.drives[2].error = AxisError.MOTOR_OVER_TEMP
    rig.driver.request_feedback(("iq", "torques", "error"), names=["M3"])
    rig.exchange()
    s = rig.driver.state("M3")
    assert (s.iq_setpoint_A, s.iq_measured_A) == (1.25, 1.0)
    assert (s.torque_target_Nm, s.torque_estimate_Nm) == (0.5, 0.25)
    # 0.25 N·m at the motor through a 2 mm lead pushes the nut with 2π·0.25/0.002 N.
    assert s.effort == pytest.approx(0.25 * 2 * math.pi / 0.002)
    assert s.active_errors == AxisError.MOTOR_OVER_TEMP
    assert "active: MOTOR_OVER_TEMP (motor temperature" in s.error_text
    assert s.t_iq == s.t_torques == s.t_error == rig.clock.t
    with pytest.raises(ValueError, match="unknown feedback 'temperature'"):
        rig.driver.request_feedback(("temperature",))


def test_staleness_follows_the_injected_clock(rig: Rig):
    assert rig.driver.stale() == ("M1", "M2", "M3")  # nothing received yet
    for d in rig.drives:
        d.encoder()
    rig.driver.poll()
    assert rig.driver.stale() == ()
    rig.clock.advance(0.1)  # exactly the timeout: still fresh
    assert rig.driver.stale() == ()
    rig.drives[1].encoder()
    rig.driver.poll()
    rig.clock.advance(0.001)
    assert rig.driver.stale() == ("M1", "M3")
    assert rig.driver.state("M3").stale
    assert not rig.driver.state("M2").stale
    assert rig.driver.stale(now=rig.clock.t + 1.0) == ("M1", "M2", "M3")


def test_heartbeat_errors_are_decoded_into_the_state(rig: Rig):
    assert not any(s.faulted for s in rig.driver.states().values())  # nothing reported yet
    rig.drives[1].error = AxisError.DC_BUS_UNDER_VOLTAGE | AxisError.WATCHDOG_TIMER_EXPIRED
    rig.drives[1].heartbeat()
    rig.driver.poll()
    s = rig.driver.state("M2")
    assert s.faulted
    assert "DC_BUS_UNDER_VOLTAGE (DC bus voltage below" in s.error_text
    assert "WATCHDOG_TIMER_EXPIRED" in s.error_text
    assert [n for n, st in rig.driver.states().items() if st.faulted] == ["M2"]


def test_malformed_and_unexpected_frames_are_counted_and_ignored(rig: Rig):
    bad = [
        can.Message(arbitration_id=(9 << 5) | 0x01, data=bytes(8), is_extended_id=False),
        can.Message(arbitration_id=0x21, data=bytes(8), is_extended_id=True),
        can.Message(arbitration_id=0x21, data=bytes(7), is_extended_id=False),
        can.Message(arbitration_id=0x29, data=bytes(3), is_extended_id=False),
        can.Message(arbitration_id=0x29, is_remote_frame=True, dlc=8, is_extended_id=False),
        commands.encode_set_input_pos(1, 5.0),  # another host commanding M1
        can.Message(arbitration_id=0x35, data=bytes(8), is_extended_id=False),  # Get_Temperature
        can.Message(arbitration_id=0x3E, data=bytes(8), is_extended_id=False),  # cmd 0x1E
        can.Message(is_error_frame=True),
    ]
    for msg in bad:
        rig.drive_bus.send(msg)
    rig.drives[0].position_rev = 0.5
    rig.drives[0].encoder()
    assert rig.driver.poll() == len(bad) + 1
    c = rig.driver.counters
    assert (c.unknown_id, c.wrong_dlc, c.unrequested_rtr, c.foreign_commands, c.unhandled,
            c.error_frames) == (3, 2, 1, 1, 1, 1)
    assert c.ignored == len(bad)
    assert c.frames_received == len(bad) + 1
    s = rig.driver.state("M1")
    assert s.position_turns == 0.5
    assert s.frames == 1


# ----------------------------------------------------------------------------- sending


class FlakyBus(can.BusABC):
    """Wraps a bus; the first ``failures`` sends raise ``CanOperationError``."""

    def __init__(self, inner: can.BusABC, failures: int) -> None:
        self.inner = inner
        self.failures = failures
        self.timeouts: list[float | None] = []
        super().__init__(channel="flaky")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.timeouts.append(timeout)
        if self.failures > 0:
            self.failures -= 1
            raise can.CanOperationError("Transmit buffer full")
        self.inner.send(msg, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self.inner.recv(timeout), False


def test_failed_sends_are_retried_within_the_budget(virtual_bus):
    cfg = config()
    with virtual_bus() as host, virtual_bus() as drive_bus, FlakyBus(host, 2) as flaky:
        drv = MotorDriver(flaky, cfg)
        drv.request_feedback(("error",), names=["M1"])
        assert drv.counters.send_retries == 2
        assert drv.counters.send_failures == 0
        assert flaky.timeouts == [cfg.send_timeout_s] * 3
        got = drive_bus.recv(timeout=1.0)
        assert got is not None
        assert got.is_remote_frame


def test_send_failure_beyond_the_budget_is_a_communication_error(virtual_bus):
    cfg = config()
    with virtual_bus() as host, FlakyBus(host, 10) as flaky:
        drv = MotorDriver(flaky, cfg)
        msg = r"after 3 attempt\(s\).*Transmit buffer full"
        with pytest.raises(CommunicationError, match=msg) as err:
            drv.request_feedback(("error",), names=["M2"])
        assert isinstance(err.value.__cause__, can.CanOperationError)
        assert drv.counters.send_failures == 1
        assert drv.counters.send_retries == 2


def test_a_full_virtual_queue_becomes_a_communication_error(virtual_bus):
    # The receiving side holds one frame and is never drained: the bus refuses the
    # second frame after the bounded send timeout, as a full transmit buffer would.
    with virtual_bus() as host, virtual_bus(rx_queue_size=1):
        drv = MotorDriver(host, config())
        drv.request_feedback(("error",), names=["M1"])
        with pytest.raises(CommunicationError, match="CanOperationError") as err:
            drv.request_feedback(("error",), names=["M1"])
        assert isinstance(err.value.__cause__, can.CanOperationError)


def test_an_estop_shutdown_tries_every_motor_and_reports_what_failed(virtual_bus):
    with virtual_bus() as host, FlakyBus(host, 1000) as flaky:
        drv = MotorDriver(flaky, config(), clock=FakeClock())
        report = drv.shut_down(0.01, estop=True)
        assert report.unconfirmed == ("M1", "M2", "M3")
        assert report.estopped == ("M1", "M2", "M3")
        for n in ("M1", "M2", "M3"):
            assert any(f"e-stop to {n}" in e for e in report.errors)


def test_estop_and_disable_shutdowns_reach_the_drives(rig: Rig):
    rig.driver.request_enable()
    rig.exchange()
    report = rig.driver.shut_down(0.01, estop=True)
    assert report.unconfirmed == ()
    for name in rig.driver.names:
        s = rig.driver.state(name)
        assert s.axis_state is AxisState.IDLE
        assert s.axis_error & AxisError.ESTOP_REQUESTED
    rig.driver.request_enable()  # Clear_Errors first
    rig.exchange()
    assert rig.driver.shut_down(0.01).unconfirmed == ()
    assert rig.drives[0].state is AxisState.IDLE
    assert Command.ESTOP not in sent_commands(rig.drives[0])[-3:]


# ----------------------------------------------------------------------------- streaming


def test_setpoints_go_out_in_motor_units(rig: Rig):
    rig.driver.start_streaming(200.0)
    clamps = rig.driver.send_setpoints([0.5, -0.25, 0.004], [1.0, 0.0, 0.01], [0.2, 0.0, 50.0])
    assert clamps == {}
    pump(rig.drive_bus, rig.drives)
    m1, m2, m3 = (commands.decode_set_input_pos(d.received[-1]) for d in rig.drives)
    assert m1.position_rev == pytest.approx(0.5 / (2 * math.pi), rel=1e-6)
    assert m1.velocity_ff_rev_s == pytest.approx(1.0 / (2 * math.pi), abs=5e-4)
    assert m1.torque_ff_Nm == pytest.approx(0.2, abs=5e-4)
    assert m2.position_rev == pytest.approx(-0.25 / (2 * math.pi), rel=1e-6)
    assert m3.position_rev == pytest.approx(2.0, rel=1e-6)
    assert m3.velocity_ff_rev_s == pytest.approx(5.0, abs=5e-4)
    assert m3.torque_ff_Nm == pytest.approx(50.0 * 0.002 / (2 * math.pi), abs=5e-4)
    # A mapping works too, and the sign and offset of the config apply.
    rig.driver.send_setpoints({"M1": 0.0, "M2": 0.0, "M3": -0.006})
    pump(rig.drive_bus, rig.drives)
    last = commands.decode_set_input_pos(rig.drives[2].received[-1])
    assert last.position_rev == pytest.approx(-3.0)


def test_sign_and_zero_offset_reach_the_wire(virtual_bus):
    doc = copy.deepcopy(BASE)
    doc["motors"][0].update(sign=-1, zero_offset_turns=0.75, gear_ratio=4.0)
    with virtual_bus() as host, virtual_bus() as drive_bus:
        drv = MotorDriver(host, config(doc))
        drv.start_streaming(100.0)
        drv.send_setpoints([math.pi / 4, 0.0, 0.0])
        sp = commands.decode_set_input_pos(drive_bus.recv(timeout=1.0))
        # turns = sign · gear · θ / 2π + offset = −4 · (1/8) + 0.75
        assert sp.position_rev == pytest.approx(0.25)
        # The estimate of that position maps back to the commanded joint angle.
        drive_bus.send(feedback.encode_encoder_estimates(1, 0.25, 0.0))
        assert drv.handle(host.recv(timeout=1.0)) == "M1"
        assert drv.state("M1").position == pytest.approx(math.pi / 4)


def test_out_of_limit_setpoints_raise_and_send_nothing(rig: Rig):
    rig.driver.start_streaming(100.0)
    with pytest.raises(ValueError, match=r"position of M3 = 0.02 m is outside its limits"):
        rig.driver.send_setpoints([0.0, 0.0, 0.02])
    with pytest.raises(ValueError, match=r"velocity of M1 = 13.0 rad/s exceeds"):
        rig.driver.send_setpoints([0.0, 0.0, 0.0], [13.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="finite"):
        rig.driver.send_setpoints([math.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match="overflows the int16"):
        rig.driver.send_setpoints([0.0, 0.0, 0.0], efforts=[0.0, 0.0, 1e6])
    with pytest.raises(ValueError, match=r"missing \['M3'\]"):
        rig.driver.send_setpoints({"M1": 0.0, "M2": 0.0})
    assert pump(rig.drive_bus, rig.drives) == 0


def test_streaming_needs_an_accepted_rate(rig: Rig):
    with pytest.raises(RuntimeError, match="start_streaming"):
        rig.driver.send_setpoints([0.0, 0.0, 0.0])
    rig.driver.start_streaming(100.0)
    rig.driver.send_setpoints([0.0, 0.0, 0.0])
    rig.driver.shut_down(0.01)  # the end of a run ends the stream
    with pytest.raises(RuntimeError):
        rig.driver.send_setpoints([0.0, 0.0, 0.0])


def test_bus_load_refusal_states_the_load_and_the_rate_that_fits(rig: Rig):
    # Default: 3 Set_Input_Pos per cycle, 3 × (200 + 10 + 50) Hz cyclic frames (encoder,
    # heartbeat, Iq), 135 bits each.
    background = 3 * 260 * 135
    assert rig.driver.bus_load(1000.0) == pytest.approx((1000 * 405 + background) / 1e6)
    assert rig.driver.max_rate_hz() == pytest.approx((0.8e6 - background) / 405)
    assert rig.driver.start_streaming(1000.0) == pytest.approx(0.5103)
    with pytest.raises(BusLoadError) as err:
        rig.driver.start_streaming(2000.0)
    e = err.value
    assert isinstance(e, CommunicationError)
    assert e.load == pytest.approx((2000 * 405 + background) / 1e6)
    assert "91.5%" in str(e)
    assert "limit 80%" in str(e)
    assert "at most 1715 Hz fits" in str(e)
    rig.driver.send_setpoints([0.0, 0.0, 0.0])  # the refused rate did not end the stream


# ----------------------------------------------------------------------------- MIT


class FakeMit:
    """A DAMIAO-layout MIT motor: replies to enter and to every command."""

    def __init__(self, bus: can.BusABC, motor_id: int, host_id: int, ranges: mit.MitRanges):
        self.bus, self.motor_id, self.host_id, self.ranges = bus, motor_id, host_id, ranges
        self.status = mit.DamiaoStatus.DISABLED
        self.command: mit.MitCommand | None = None

    def react(self, msg: can.Message) -> None:
        if msg.arbitration_id != self.motor_id:
            return
        try:
            special = mit.decode_special(msg)
        except ValueError:
            self.command = mit.decode_command(msg, self.ranges)
        else:
            self.status = (mit.DamiaoStatus.ENABLED
                           if special is mit.SpecialCommand.ENTER_MOTOR_MODE
                           else mit.DamiaoStatus.DISABLED)
        p = self.command.position_rad if self.command else 0.0
        self.bus.send(mit.encode_reply(self.host_id, self.motor_id, self.ranges, p, 0.0, 0.5,
                                       status=self.status).message)


def test_mit_motor_enable_stream_clamp_and_feedback(virtual_bus, fake_clock):
    doc = copy.deepcopy(BASE)
    doc["motors"] = [{
        "name": "W", "protocol": "mit", "node_id": 5, "host_id": 0x7F0, "model": "DM4310",
        "transmission": "capstan", "gear_ratio": 2.0, "sign": 1,
        "position_limits_rad": [-1.0, 1.0], "velocity_limit_rad_s": 10.0,
        "kp_Nm_per_rad": 20.0, "kd_Nm_s_per_rad": 0.5, "feedback_timeout_s": 0.05,
    }]
    cfg = config(doc)
    with virtual_bus() as host, virtual_bus() as motor_bus:
        fake = FakeMit(motor_bus, 5, 0x7F0, cfg.motors[0].mit_model)
        drv = MotorDriver(host, cfg, clock=fake_clock)
        drv.request_enable()
        for msg in iter(lambda: motor_bus.recv(timeout=0.0), None):
            fake.react(msg)
        drv.poll()
        assert drv.enable_status() == {"W": True}
        # 2·1 + 2·1 frames per cycle: command and reply.
        assert drv.bus_load(1000.0) == pytest.approx(2 * 135 * 1000 / 1e6)
        drv.start_streaming(500.0)
        clamps = drv.send_setpoints([0.5], efforts=[30.0])  # 15 N·m > T_MAX 10 N·m
        assert clamps == {"W": ("torque",)}
        assert drv.counters.mit_clamps == {("W", "torque"): 1}
        for msg in iter(lambda: motor_bus.recv(timeout=0.0), None):
            fake.react(msg)
        assert fake.command is not None
        assert fake.command.position_rad == pytest.approx(1.0, abs=DM_STEP)  # gear 2
        assert fake.command.kp_Nm_per_rad == pytest.approx(20.0, abs=0.1)
        assert fake.command.torque_ff_Nm == pytest.approx(10.0)
        drv.poll()
        s = drv.state("W")
        assert s.position == pytest.approx(0.5, abs=DM_STEP)
        assert s.torque_estimate_Nm == pytest.approx(0.5, abs=0.005)
        assert s.effort == pytest.approx(1.0, abs=0.01)
        assert s.mit_status is mit.DamiaoStatus.ENABLED
        assert not s.stale
        fake_clock.advance(0.06)
        assert drv.stale() == ("W",)


DM_STEP = 25.0 / 65535
