"""The driver against virtual MIT motors (real peers on a virtual bus): AK error codes and
temperatures in the fault text, DAMIAO recovery with clear-error, nudged commands."""

from __future__ import annotations

import copy
from collections.abc import Iterator
from dataclasses import dataclass, replace

import can
import pytest
import yaml

from conftest import FakeClock, PumpClock
from wristctl.canbus import mit
from wristctl.canbus.driver import MotorDriver
from wristctl.canbus.mit import CubeMarsError, DamiaoStatus, SpecialCommand
from wristctl.config import Where
from wristctl.config.motors import MotorsConfig, load_mit_models, parse_motors_config
from wristctl.errors import DriveFault
from wristctl.paths import default_config_file
from wristctl.sim.config import load_sim_config
from wristctl.sim.mit_motor import VirtualMitMotor

BASE = yaml.safe_load(default_config_file("motors.yaml").read_text())
SIM = load_sim_config()


def config(model: str, **changes: object) -> MotorsConfig:
    doc = copy.deepcopy(BASE)
    motor = {
        "name": "W", "protocol": "mit", "node_id": 5, "host_id": 0x15, "model": model,
        "transmission": "capstan", "gear_ratio": 1.0, "sign": 1,
        "position_limits_rad": [-1.0, 1.0], "velocity_limit_rad_s": 10.0,
        "kp_Nm_per_rad": 20.0, "kd_Nm_s_per_rad": 0.5, "feedback_timeout_s": 0.05,
    }
    motor.update(changes)
    doc["motors"] = [motor]
    return parse_motors_config(doc, Where("motors.yaml"), load_mit_models())


def answer(motor_bus: can.BusABC, motor: VirtualMitMotor, clock: FakeClock,
           seen: list[can.Message]) -> None:
    """The motor answers every frame the host sent (kept in ``seen``)."""
    for msg in iter(lambda: motor_bus.recv(timeout=0.0), None):
        seen.append(msg)
        for reply in motor.handle(msg, clock.now()):
            motor_bus.send(reply)


@dataclass
class Rig:
    driver: MotorDriver
    motor: VirtualMitMotor
    motor_bus: can.BusABC
    clock: object
    seen: list[can.Message]

    def exchange(self) -> None:
        """The motor answers every frame the host sent; the host takes in the answers."""
        answer(self.motor_bus, self.motor, self.clock, self.seen)
        self.driver.poll()

    def enable(self) -> None:
        self.driver.request_enable()
        self.exchange()
        assert self.driver.enable_status() == {"W": True}
        self.driver.start_streaming(500.0)

    def specials(self) -> list[SpecialCommand]:
        return [mit.decode_special(m) for m in self.seen
                if bytes(m.data[:7]) == mit.SPECIAL_PREFIX and m.data[7] != 0xFF]


@pytest.fixture
def make_rig(virtual_bus, fake_clock) -> Iterator:
    stack: list[can.BusABC] = []

    def make(model: str, timeout_s: float = 0.0, **changes: object) -> Rig:
        cfg = config(model, **changes)
        host, motor_bus = virtual_bus(), virtual_bus()
        stack.extend([host, motor_bus])
        vm = VirtualMitMotor(cfg.motors[0], replace(SIM.mit, timeout_s=timeout_s),
                             t0=fake_clock.now())
        seen: list[can.Message] = []
        # The driver's waits (its shut-down) let the motor answer.
        clock = PumpClock(fake_clock, lambda: answer(motor_bus, vm, fake_clock, seen))
        return Rig(MotorDriver(host, cfg, clock=clock), vm, motor_bus, fake_clock, seen)

    yield make
    for bus in stack:
        bus.shutdown()


def test_ak_error_code_and_temperature_reach_the_fault_text(make_rig):
    rig = make_rig("AK80-9")
    rig.enable()
    assert rig.specials() == [SpecialCommand.ENTER_MOTOR_MODE]  # no DAMIAO clear-error
    s = rig.driver.state("W")
    assert (s.mit_error, s.temperature_C, s.faulted, s.error_text) == (
        CubeMarsError.NONE, 25.0, False, "no error (driver 25 °C)")
    rig.motor.temperature_C = 92.0
    rig.motor.raise_fault(CubeMarsError.OVER_TEMPERATURE, rig.clock.now())
    rig.driver.send_setpoints([0.2])
    rig.exchange()
    s = rig.driver.state("W")
    assert s.faulted and s.mit_error is CubeMarsError.OVER_TEMPERATURE
    assert s.error_text == "error 1: over temperature (driver 92 °C)"
    # An enter frame re-arms a CubeMars motor.
    rig.enable()
    assert not rig.driver.state("W").faulted


def test_ak_fault_during_enable_is_a_drive_fault(make_rig):
    rig = make_rig("AK80-9")
    rig.driver.request_enable()
    # The motor answers the enter frame with an error code (a fault enter cannot clear).
    (enter,) = list(iter(lambda: rig.motor_bus.recv(timeout=0.0), None))
    assert mit.decode_special(enter) is SpecialCommand.ENTER_MOTOR_MODE
    reply = mit.encode_reply(0x15, 5, rig.motor.ranges, 0.0, 0.0, 0.0, temperature_C=40,
                             error=CubeMarsError.ENCODER_FAULT).message
    rig.motor_bus.send(reply)
    rig.driver.poll()
    with pytest.raises(DriveFault, match="did not enable: error 5: encoder fault"):
        rig.driver.enable_status()


@pytest.mark.parametrize("dlc", [6, 7])
def test_older_ak_firmware_without_error_code(make_rig, dlc):
    rig = make_rig("AK80-9")
    rig.motor.reply_dlc = dlc
    rig.enable()
    s = rig.driver.state("W")
    assert not s.faulted and s.mit_error is None
    assert s.error_text.startswith("no error code (a 6- or 7-byte reply: older firmware)")


def test_damiao_lost_communication_is_recovered_by_clear_error(make_rig):
    rig = make_rig("DM4310", timeout_s=0.05)
    rig.enable()
    # Enable clears a latched fault first, as ODrive's Clear_Errors does.
    assert rig.specials() == [SpecialCommand.CLEAR_ERROR, SpecialCommand.ENTER_MOTOR_MODE]
    rig.driver.send_setpoints([0.3])
    rig.exchange()
    rig.clock.advance(0.2)  # the host goes quiet past the motor's CAN timeout
    rig.driver.send_setpoints([0.3])
    rig.exchange()
    s = rig.driver.state("W")
    assert s.faulted and s.mit_status is DamiaoStatus.COMMUNICATION_LOST
    assert "COMMUNICATION_LOST (communication lost" in s.error_text
    assert "MOS 25 °C, rotor 25 °C" in s.error_text
    rig.seen.clear()
    rig.enable()
    assert rig.specials() == [SpecialCommand.CLEAR_ERROR, SpecialCommand.ENTER_MOTOR_MODE]
    assert rig.driver.state("W").mit_status is DamiaoStatus.ENABLED
    assert not rig.driver.state("W").faulted


def test_command_that_would_alias_a_special_frame_is_nudged_and_counted(make_rig):
    rig = make_rig("AK80-9", position_limits_rad=[-12.5, 12.5], velocity_limit_rad_s=50.0,
                   kp_Nm_per_rad=500.0, kd_Nm_s_per_rad=5.0)
    rig.enable()
    # Everything at its maximum and a torque that packs to 0xFFE: FF×7 FE, set zero.
    torque = -18.0 + 0xFFE * 36.0 / 4095
    rig.driver.send_setpoints([12.5], [50.0], [torque])
    rig.exchange()
    assert rig.driver.counters.mit_nudges == {("W", "position"): 1}
    cmd = rig.seen[-1]
    assert bytes(cmd.data) == bytes.fromhex("FF FE FF FF FF FF FF FE")
    assert rig.motor.zeroes_ignored == 0 and rig.motor._cmd is not None


@pytest.mark.parametrize("model", ["AK80-9", "DM4310"])
def test_the_end_is_confirmed_by_the_exit_frames_reply(make_rig, model) -> None:
    rig = make_rig(model)
    rig.enable()
    report = rig.driver.shut_down(0.002)
    assert report.confirmed == {"W": True} and not report.retried
    assert rig.specials()[-1] is SpecialCommand.EXIT_MOTOR_MODE
    assert not rig.motor.enabled


def test_a_motor_that_never_replies_to_exit_is_retried_and_reported(make_rig) -> None:
    rig = make_rig("DM4310")
    rig.enable()
    rig.motor.silent = True
    report = rig.driver.shut_down(0.002)
    assert report.unconfirmed == ("W",) and report.retried == ("W",)
    assert report.estopped == ("W",)
    assert rig.specials()[-3:] == [SpecialCommand.EXIT_MOTOR_MODE] * 3
