"""The virtual ODrive's velocity and torque control, as the firmware's cascade runs
them (a drive alone, no load), and its SDO answers by firmware version."""

from __future__ import annotations

import pytest

from wristctl.canbus.odrive import (
    AxisError,
    AxisState,
    ControlMode,
    InputMode,
    SdoOpcode,
    commands,
    sdo,
)
from wristctl.canbus.odrive.endpoints import virtual_endpoints
from wristctl.config.motors import load_motors_config
from wristctl.sim.config import load_sim_config
from wristctl.sim.odrive import VirtualODriveAxis

N = 1


def axis(firmware: tuple[int, int, int] = (0, 6, 10)) -> VirtualODriveAxis:
    import dataclasses

    model = dataclasses.replace(load_sim_config().odrive, firmware_version=firmware)
    return VirtualODriveAxis(load_motors_config().motor("M1"), model, 0.0, 0.0)


def closed_loop(ax: VirtualODriveAxis, control: ControlMode, inp: InputMode) -> None:
    ax.handle(commands.encode_set_controller_mode(N, control, inp), 0.0)
    ax.handle(commands.encode_set_axis_state(N, AxisState.CLOSED_LOOP_CONTROL), 0.0)
    assert ax.state is AxisState.CLOSED_LOOP_CONTROL, ax.axis_error


def test_vel_ramp_ramps_at_the_ramp_rate_and_holds_the_speed() -> None:
    ax = axis()
    closed_loop(ax, ControlMode.VELOCITY_CONTROL, InputMode.VEL_RAMP)
    ax.handle(commands.encode_set_input_vel(N, 2.0), 0.0)
    ax.advance(1.0)  # the firmware default ramp: 1 rev/s²
    assert ax.loop.vel_setpoint == pytest.approx(1.0, abs=2e-3)
    assert ax.velocity_turns_s == pytest.approx(1.0, abs=0.05)
    ax.advance(4.0)
    assert ax.velocity_turns_s == pytest.approx(2.0, abs=0.02)
    # The position keeps counting: 2 rev on the 2 s ramp, then 2 s at 2 rev/s.
    assert ax.position_estimate == pytest.approx(6.0, abs=0.1)


def test_velocity_passthrough_follows_the_setpoint_at_once() -> None:
    ax = axis()
    closed_loop(ax, ControlMode.VELOCITY_CONTROL, InputMode.PASSTHROUGH)
    ax.handle(commands.encode_set_input_vel(N, -3.0), 0.0)
    ax.advance(0.5)
    assert ax.velocity_turns_s == pytest.approx(-3.0, abs=0.03)


def test_torque_control_accelerates_until_the_velocity_limit_cuts_it() -> None:
    ax = axis()
    closed_loop(ax, ControlMode.TORQUE_CONTROL, InputMode.PASSTHROUGH)
    ax.handle(commands.encode_set_limits(N, 5.0, 10.0), 0.0)
    ax.handle(commands.encode_set_input_torque(N, 0.05), 0.0)
    ax.advance(0.01)
    assert ax.torque_Nm == pytest.approx(0.05, rel=1e-6)
    ax.advance(10.0)
    # The torque is cut back near +vel_limit: the speed settles at the limit.
    assert 4.5 < ax.velocity_turns_s <= 5.0 + 1e-6
    assert ax.axis_error == AxisError.NONE


def test_torque_ramp_ramps_at_the_ramp_rate() -> None:
    ax = axis()
    closed_loop(ax, ControlMode.TORQUE_CONTROL, InputMode.TORQUE_RAMP)
    ax.handle(commands.encode_set_input_torque(N, 0.05), 0.0)
    ax.advance(1.0)  # the firmware default ramp: 0.01 N·m/s
    assert ax.loop.torque_setpoint == pytest.approx(0.01, rel=1e-3)


def test_back_to_position_control_holds_where_the_rotor_is() -> None:
    ax = axis()
    closed_loop(ax, ControlMode.VELOCITY_CONTROL, InputMode.PASSTHROUGH)
    ax.handle(commands.encode_set_input_vel(N, 1.0), 0.0)
    ax.advance(1.0)
    ax.handle(commands.encode_set_controller_mode(N, ControlMode.POSITION_CONTROL,
                                                InputMode.PASSTHROUGH), 1.0)
    here = ax.position_estimate
    ax.advance(3.0)
    assert ax.position_estimate == pytest.approx(here, abs=0.05)
    assert ax.velocity_turns_s == pytest.approx(0.0, abs=1e-3)


def test_an_unsupported_mode_set_in_closed_loop_faults() -> None:
    ax = axis()
    closed_loop(ax, ControlMode.POSITION_CONTROL, InputMode.PASSTHROUGH)
    ax.handle(commands.encode_set_controller_mode(N, ControlMode.VELOCITY_CONTROL,
                                                InputMode.TRAP_TRAJ), 0.1)
    assert ax.state is AxisState.IDLE and ax.axis_error & AxisError.BAD_CONFIG


@pytest.mark.parametrize(("firmware", "answers"), [((0, 6, 10), 0), ((0, 6, 11), 1)])
def test_writes_are_confirmed_from_0_6_11(firmware, answers) -> None:
    ax = axis(firmware)
    ep = virtual_endpoints()["axis0.config.watchdog_timeout"]
    out = ax.handle(sdo.encode_rx_sdo(N, SdoOpcode.WRITE, ep.id,
                                         sdo.pack_sdo_value(0.25, "float")), 0.0)
    assert len(out) == answers
    if answers:
        reply = sdo.decode_tx_sdo(out[0])
        assert reply.endpoint_id == ep.id
        assert sdo.unpack_sdo_value(reply.value, "float") == pytest.approx(0.25)
    assert ax.config.watchdog_timeout == pytest.approx(0.25)
    # A call with return values is answered on every version.
    adc = virtual_endpoints()["get_adc_voltage"]
    out = ax.handle(sdo.encode_rx_sdo(N, SdoOpcode.WRITE, adc.id,
                                         sdo.pack_sdo_value(1, "uint32")), 0.0)
    assert len(out) == 1 and sdo.decode_tx_sdo(out[0]).endpoint_id == adc.id
