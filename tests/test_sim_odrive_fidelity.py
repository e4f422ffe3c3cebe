"""The virtual ODrive against ODrive's 0.6 CANSimple documentation, frame by frame.

Requests, feed-forwards, gains, trajectory limits, absolute position, discovery,
SDO access and the watchdog as the firmware ships it; and no frame, however bad,
stops the virtual wrist from serving.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from collections.abc import Callable

import can
import numpy as np
import pytest

from wristctl.canbus import odrive
from wristctl.canbus.odrive import (
    AxisError,
    AxisState,
    Command,
    ControlMode,
    InputMode,
    ProcedureResult,
    SdoOpcode,
    SdoStatus,
    commands,
    feedback,
    layout,
    sdo,
)
from wristctl.canbus.odrive.endpoints import load_endpoints
from wristctl.clock import SimClock
from wristctl.config.motors import load_motors_config
from wristctl.sim import VirtualWrist
from wristctl.sim.config import load_sim_config
from wristctl.sim.odrive import VirtualODriveAxis

SIM = load_sim_config()
M1 = load_motors_config().motor("M1")
EPS = load_endpoints()


def axis(**model_changes: object) -> VirtualODriveAxis:
    return VirtualODriveAxis(M1, dataclasses.replace(SIM.odrive, **model_changes), t0=0.0)


def enable(ax: VirtualODriveAxis, t: float = 0.0) -> None:
    ax.handle(commands.encode_set_axis_state(1, AxisState.CLOSED_LOOP_CONTROL), t)
    assert ax.state is AxisState.CLOSED_LOOP_CONTROL


def run(ax: VirtualODriveAxis, t0: float, t1: float, frame: Callable[[], can.Message] | None,
        dt: float = 0.002) -> float:
    t = t0
    while t < t1 - 1e-12:
        if frame is not None:
            ax.handle(frame(), t)
        t += dt
        ax.advance(t)
    return t


REQUESTS = [c for c in layout.REQUESTABLE if c is not Command.ADDRESS]


@pytest.mark.parametrize("cmd", REQUESTS, ids=[c.name for c in REQUESTS])
@pytest.mark.parametrize("how", ["rtr", "empty-data"])
def test_every_get_message_answers_rtr_and_an_empty_data_frame(cmd: Command, how: str) -> None:
    ax = axis()
    aid = layout.arbitration_id(1, cmd)
    req = (commands.encode_request(1, cmd) if how == "rtr"
           else can.Message(arbitration_id=aid, is_extended_id=False, dlc=0, data=b""))
    (answer,) = ax.handle(req, 0.25)
    assert answer.arbitration_id == aid and not answer.is_remote_frame
    assert answer.dlc == layout.DLC[cmd] and answer.timestamp == 0.25
    assert ax.counters.rtr_answered == 1 and ax.counters.malformed == 0


def test_version_bus_power_and_temperature_answers_hold_their_physics() -> None:
    ax = axis()
    ver = feedback.decode_version(
        ax.handle(commands.encode_request(1, Command.GET_VERSION), 0.0)[0])
    assert ver.protocol_version == 2 and ver.fw_version == SIM.odrive.firmware_version
    enable(ax)
    # Hold 0.02 rev against a load: the motor supplies torque, the bus supplies power.
    ax.load_torque_Nm = 0.3
    t = run(ax, 0.0, 2.0, lambda: commands.encode_set_input_pos(1, 0.02))
    tau = ax.torque_Nm
    assert tau == pytest.approx(0.3, rel=1e-3)  # the integrator carries the load at rest
    iq = tau / SIM.odrive.torque_constant_Nm_per_A
    pw = feedback.decode_powers(ax.handle(commands.encode_request(1, Command.GET_POWERS), t)[0])
    loss = 1.5 * SIM.odrive.phase_resistance_ohm * iq ** 2
    assert pw.electrical_power_W == pytest.approx(pw.mechanical_power_W + loss, rel=1e-5)
    assert abs(pw.mechanical_power_W) < 1e-3 * loss  # at rest: no mechanical work
    bus = feedback.decode_bus_voltage_current(
        ax.handle(commands.encode_request(1, Command.GET_BUS_VOLTAGE_CURRENT), t)[0])
    assert bus.bus_voltage_V == SIM.odrive.bus_voltage_V
    assert bus.bus_current_A * bus.bus_voltage_V == pytest.approx(pw.electrical_power_W, rel=1e-5)
    # Heating: after a time constant the rise is 1 - 1/e of its steady state loss * R_th.
    t = run(ax, t, t + SIM.odrive.thermal_time_constant_s, lambda: commands.encode_set_input_pos(
        1, 0.02), dt=0.05)
    temp = feedback.decode_temperature(
        ax.handle(commands.encode_request(1, Command.GET_TEMPERATURE), t)[0])
    rise = temp.motor_temperature_C - SIM.odrive.ambient_temperature_C
    steady = loss * SIM.odrive.motor_thermal_resistance_K_per_W
    assert rise == pytest.approx(steady * (1.0 - math.exp(-1.0)), rel=0.02)
    assert temp.fet_temperature_C < temp.motor_temperature_C  # smaller R_th (sim.yaml)


def test_set_input_vel_and_torque_are_feed_forwards_in_position_control() -> None:
    ax = axis()
    enable(ax)
    # A ramp at 1 rev/s: without velocity feed-forward it lags by v / pos_gain.
    pos_gain = SIM.odrive.position_bandwidth_rad_s
    state = {"t": 0.0}

    def ramp() -> can.Message:
        return commands.encode_set_input_pos(1, 1.0 * state["t"])

    t = 0.0
    while t < 0.5:
        ax.handle(ramp(), t)
        t += 0.002
        state["t"] = t
        ax.advance(t)
    lag_without = state["t"] - 0.002 - ax.position_estimate
    assert lag_without == pytest.approx(1.0 / pos_gain, rel=0.1)
    ax2 = axis()
    enable(ax2)
    t = 0.0
    while t < 0.5:
        ax2.handle(commands.encode_set_input_pos(1, t), t)
        ax2.handle(commands.encode_set_input_vel(1, 1.0, 0.0), t)  # after Input_Pos: the FF
        t += 0.002
        ax2.advance(t)
    lag_with = t - 0.002 - ax2.position_estimate
    assert abs(lag_with) < 0.1 * lag_without
    # A torque feed-forward equal to the load takes the load off the integrator.
    ax3 = axis(velocity_integrator_bandwidth_rad_s=0.0)
    enable(ax3)
    ax3.load_torque_Nm = 0.2
    run(ax3, 0.0, 1.0, lambda: commands.encode_set_input_pos(1, 0.0))
    sag = ax3.position_estimate
    ax3.handle(commands.encode_set_input_torque(1, 0.2), 1.0)
    run(ax3, 1.0, 2.0, None)
    assert sag < -1e-4 and abs(ax3.position_estimate) < 1e-3 * abs(sag)


def test_gains_change_the_servo_as_the_firmware_cascade_says() -> None:
    lags = {}
    for gain in (20.0, 40.0):
        ax = axis()
        ax.handle(commands.encode_set_pos_gain(1, gain), 0.0)
        enable(ax)
        t = 0.0
        while t < 0.5:
            ax.handle(commands.encode_set_input_pos(1, t), t)
            t += 0.002
            ax.advance(t)
        lags[gain] = t - 0.002 - ax.position_estimate
    assert lags[20.0] == pytest.approx(2.0 * lags[40.0], rel=0.05)  # lag = v / pos_gain
    ax = axis()
    ax.handle(commands.encode_set_vel_gains(1, 0.5, 2.5), 0.0)
    assert (ax.config.vel_gain, ax.config.vel_integrator_gain) == (0.5, 2.5)
    bad = ax.counters.malformed
    ax.handle(commands.encode_set_vel_gains(1, -1.0, 0.0), 0.0)  # no usable gain: dropped
    assert ax.config.vel_gain == 0.5 and ax.counters.malformed == bad + 1


def test_trap_traj_follows_the_trajectory_limits_sent() -> None:
    durations = {}
    for vmax in (1.0, 2.0):
        ax = axis()
        ax.handle(commands.encode_set_controller_mode(1, ControlMode.POSITION_CONTROL,
                                                    InputMode.TRAP_TRAJ), 0.0)
        ax.handle(commands.encode_set_traj_vel_limit(1, vmax), 0.0)
        ax.handle(commands.encode_set_traj_accel_limits(1, 50.0, 25.0), 0.0)
        enable(ax)
        ax.handle(commands.encode_set_input_pos(1, 4.0), 0.0)
        peak, t = 0.0, 0.0
        while not ax.trajectory_done and t < 10.0:
            t = run(ax, t, t + 0.002, None)
            peak = max(peak, ax.loop.vel_setpoint)
        durations[vmax] = t
        assert peak == pytest.approx(vmax, rel=1e-6)
        assert ax.position_estimate == pytest.approx(4.0, abs=2e-3)
    # Cruise 4 rev: accel at 50, decel at 25 rev/s²: T = 4/v + v/(2·50) + v/(2·25), to
    # within the tracker's last approach in 2 ms steps.
    for vmax, t in durations.items():
        assert t == pytest.approx(4.0 / vmax + vmax / 100.0 + vmax / 50.0, abs=0.02)


def test_set_absolute_position_rereads_the_estimate_without_moving() -> None:
    ax = axis()
    enable(ax)
    run(ax, 0.0, 0.5, lambda: commands.encode_set_input_pos(1, 0.25))
    rotor = ax.position_turns
    ax.handle(commands.encode_set_absolute_position(1, 10.0), 0.5)
    run(ax, 0.5, 1.0, None)
    assert ax.position_estimate == pytest.approx(10.0, abs=1e-5)
    assert ax.position_turns == pytest.approx(rotor, abs=1e-5)


def test_address_discovery_and_node_id_assignment() -> None:
    ax = axis()
    broadcast = commands.encode_request(layout.BROADCAST_NODE_ID, Command.ADDRESS)  # id 0x3F
    (answer,) = ax.handle(broadcast, 0.0)
    addr = feedback.decode_address(answer)
    assert addr == feedback.Address(1, SIM.odrive.serial_number_base + 1)
    assert answer.arbitration_id == layout.arbitration_id(1, Command.ADDRESS)
    ax.handle(feedback.encode_address(9, addr.serial_number + 1), 0.0)  # another serial
    assert ax.node_id == 1
    ax.handle(feedback.encode_address(9, addr.serial_number), 0.0)
    assert ax.node_id == 9
    assert ax.handle(commands.encode_request(1, Command.HEARTBEAT), 0.0) == []
    answer = ax.handle(commands.encode_request(9, Command.HEARTBEAT), 0.0)[0]
    assert feedback.decode_heartbeat(answer).node_id == 9


def sdo_read(ax: VirtualODriveAxis, path: str, t: float = 0.0) -> object:
    ep = EPS[path]
    (answer,) = ax.handle(sdo.encode_rx_sdo(ax.node_id, SdoOpcode.READ, ep.id), t)
    reply = sdo.decode_tx_sdo(answer)
    assert reply.status == SdoStatus.OK and reply.endpoint_id == ep.id
    return sdo.unpack_sdo_value(reply.value, ep.type)


def sdo_write(ax: VirtualODriveAxis, path: str, value: object, t: float = 0.0) -> list:
    ep = EPS[path]
    return ax.handle(sdo.encode_rx_sdo(ax.node_id, SdoOpcode.WRITE, ep.id,
                                          sdo.pack_sdo_value(value, ep.type)), t)


def test_sdo_reads_and_writes_the_common_endpoints() -> None:
    ax = axis()
    assert sdo_read(ax, "axis0.config.enable_watchdog") is False  # as the firmware ships
    assert sdo_write(ax, "axis0.controller.config.pos_gain", 25.0) == []  # writes: no answer
    assert sdo_read(ax, "axis0.controller.config.pos_gain") == 25.0
    assert ax.config.pos_gain == 25.0
    assert sdo_read(ax, "vbus_voltage") == pytest.approx(SIM.odrive.bus_voltage_V)
    assert sdo_read(ax, "axis0.current_state") == AxisState.IDLE
    sdo_write(ax, "axis0.controller.config.input_mode", int(InputMode.TRAP_TRAJ))
    assert ax.config.input_mode is InputMode.TRAP_TRAJ
    enable(ax)
    assert sdo_read(ax, "axis0.current_state") == AxisState.CLOSED_LOOP_CONTROL
    assert sdo_read(ax, "axis0.pos_vel_mapper.pos_rel") == pytest.approx(ax.position_estimate)


@pytest.mark.parametrize(("opcode", "endpoint", "value", "status"), [
    (SdoOpcode.READ, 0xFFF0, bytes(4), SdoStatus.UNKNOWN_ENDPOINT),
    (SdoOpcode.WRITE, EPS["vbus_voltage"].id, struct.pack("<f", 12.0), SdoStatus.READ_ONLY),
    (SdoOpcode.WRITE, EPS["axis0.config.watchdog_timeout"].id, struct.pack("<f", math.nan),
     SdoStatus.BAD_VALUE),
    (SdoOpcode.WRITE, EPS["axis0.controller.config.vel_limit"].id, struct.pack("<f", -1.0),
     SdoStatus.BAD_VALUE),
    (7, EPS["vbus_voltage"].id, bytes(4), SdoStatus.BAD_VALUE),
])
def test_sdo_errors_are_answered_with_a_status(opcode: int, endpoint: int, value: bytes,
                                               status: SdoStatus) -> None:
    ax = axis()
    msg = sdo.encode_rx_sdo(1, SdoOpcode.READ, endpoint, value)
    msg.data[0] = int(opcode)
    (answer,) = ax.handle(msg, 0.0)
    reply = sdo.decode_tx_sdo(answer)
    assert reply.status == status and reply.endpoint_id == endpoint
    assert ax.counters.sdo_errors == 1


def test_watchdog_is_off_as_shipped_and_on_once_a_client_enables_it() -> None:
    ax = axis()
    enable(ax)
    ax.advance(5.0)  # nothing sent for 5 s: still armed
    assert ax.state is AxisState.CLOSED_LOOP_CONTROL and ax.counters.watchdog_trips == 0
    sdo_write(ax, "axis0.config.watchdog_timeout", 0.1, 5.0)
    sdo_write(ax, "axis0.config.enable_watchdog", True, 5.0)
    ax.advance(5.2)
    assert ax.state is AxisState.IDLE and ax.axis_error == AxisError.WATCHDOG_TIMER_EXPIRED
    assert ax.procedure_result is ProcedureResult.DISARMED
    # A reboot forgets the unsaved configuration; SAVE_CONFIGURATION keeps it.
    ax.handle(commands.encode_reboot(1), 5.2)
    ax.advance(5.2 + SIM.odrive.boot_time_s + 0.01)
    assert ax.config.enable_watchdog is False
    sdo_write(ax, "axis0.config.enable_watchdog", True, 6.0)
    ax.handle(commands.encode_reboot(1, odrive.RebootAction.SAVE_CONFIGURATION), 6.0)
    ax.advance(6.0 + SIM.odrive.boot_time_s + 0.01)
    assert ax.config.enable_watchdog is True


def test_the_drives_own_frames_echoed_back_do_not_feed_the_watchdog() -> None:
    """udp_multicast hands a sender its own frames: they must not keep the axis armed."""
    ax = axis(enable_watchdog=True, watchdog_timeout_s=0.1)
    enable(ax)
    t = 0.0
    while t < 0.5:
        for echo in ax.advance(t):  # heartbeats and encoder estimates, back to the drive
            ax.handle(echo, t)
        t += 0.005
    assert ax.state is AxisState.IDLE and ax.counters.watchdog_trips == 1


def test_a_setpoint_beyond_the_mechanism_is_a_drive_error_and_serving_goes_on(
        virtual_bus: Callable[..., can.BusABC]) -> None:
    """A client sweeping M3 over ±10 turns: beyond 7.5 turns (15 mm of nut travel) the
    tendons' rest lengths would reach zero, which no mechanism can follow."""
    clock = SimClock()
    with virtual_bus() as host, virtual_bus() as wbus, VirtualWrist(wbus, clock=clock) as wrist:
        for n in (1, 2, 3):
            host.send(commands.encode_set_axis_state(n, AxisState.CLOSED_LOOP_CONTROL))
        seen: list[can.Message] = []
        for k in range(1000):  # 2 s at 2 ms of a 6 s period: up to 8.7 turns
            target = 10.0 * math.sin(2 * math.pi * k * 0.002 / 6.0)
            host.send(commands.encode_set_input_pos(3, target))
            clock.advance(0.002)
            while (m := host.recv(0.0)) is not None:
                seen.append(m)
        # One fault: the hard stop holds the rotor where the plant last solved.
        assert wrist.counters.plant_faults == 1 and "rest lengths" in \
            wrist.counters.last_plant_fault
        m3 = wrist.drive("M3")
        assert m3.state is AxisState.IDLE and m3.axis_error & AxisError.POSITION_LIMIT_VIOLATION
        hb3 = [feedback.decode_heartbeat(m) for m in seen
               if m.arbitration_id == layout.arbitration_id(3, Command.HEARTBEAT)]
        assert hb3[-1].axis_error & AxisError.POSITION_LIMIT_VIOLATION
        assert hb3[-1].procedure_result is ProcedureResult.DISARMED
        # The others were not driving the plant out of range: still armed.
        assert wrist.drive("M1").state is AxisState.CLOSED_LOOP_CONTROL
        # Still serving: the drive answers, clears and re-arms at the hard stop.
        host.send(commands.encode_clear_errors(3))
        host.send(commands.encode_set_axis_state(3, AxisState.CLOSED_LOOP_CONTROL))
        pos = None
        for _ in range(100):
            host.send(commands.encode_set_input_pos(3, m3.position_estimate))
            clock.advance(0.002)
            while (m := host.recv(0.0)) is not None:
                if m.arbitration_id == layout.arbitration_id(3, Command.GET_ENCODER_ESTIMATES):
                    pos = feedback.decode_encoder_estimates(m).position_rev
        assert m3.state is AxisState.CLOSED_LOOP_CONTROL and pos is not None
        assert np.isfinite(wrist.plant.palm_position).all()


def test_no_frame_stops_the_wrist_from_serving(virtual_bus: Callable[..., can.BusABC]) -> None:
    """5000 seeded random frames on the drives' ids (any command, DLC, payload, RTR)."""
    rng = np.random.default_rng(14)
    clock = SimClock()
    with virtual_bus() as host, virtual_bus() as wbus, VirtualWrist(wbus, clock=clock) as wrist:
        for _ in range(5000):
            node = int(rng.choice([1, 2, 3, layout.BROADCAST_NODE_ID]))
            cmd = int(rng.integers(0, 32))
            dlc = int(rng.integers(0, 9))
            rtr = bool(rng.random() < 0.2)
            data = b"" if rtr else bytes(rng.integers(0, 256, dlc, dtype=np.uint8))
            host.send(can.Message(arbitration_id=node << 5 | cmd, is_extended_id=False,
                                  is_remote_frame=rtr, dlc=dlc, data=data))
            clock.advance(0.0005)
            while host.recv(0.0) is not None:
                pass
        wrist.check()  # nothing raised inside
        clock.advance(SIM.odrive.boot_time_s + 0.01)  # a random Reboot frame may be booting
        while host.recv(0.0) is not None:
            pass
        for n, name in ((1, "M1"), (2, "M2"), (3, "M3")):
            node = wrist.drive(name).node_id  # a random Address frame may have renamed it
            host.send(commands.encode_request(node, Command.HEARTBEAT))
            clock.advance(0.001)
            answers = []
            while (m := host.recv(0.0)) is not None:
                if m.arbitration_id == layout.arbitration_id(node, Command.HEARTBEAT):
                    answers.append(m)
            assert answers, f"{name} (node {n} at start) no longer answers"
        assert sum(d.counters.received for d in wrist.drives.values()) > 0
