"""The virtual ODrive axis and MIT motor as pure state machines (no bus, no clock)."""

from __future__ import annotations

import dataclasses
import math
import struct

import can
import pytest
from hypothesis import given
from hypothesis import strategies as st

from wristctl.canbus import mit, odrive
from wristctl.canbus.odrive import (
    AxisError,
    AxisState,
    Command,
    ControlMode,
    InputMode,
    commands,
    feedback,
    layout,
)
from wristctl.config.motors import load_mit_models, load_motors_config
from wristctl.sim.config import load_sim_config
from wristctl.sim.mit_motor import VirtualMitMotor
from wristctl.sim.odrive import VirtualODriveAxis
from wristctl.sim.odrive.axis import two_float_frame

SIM = load_sim_config()
MOTORS = load_motors_config()
M1 = MOTORS.motor("M1")


def axis(**model_changes: object) -> VirtualODriveAxis:
    model = dataclasses.replace(SIM.odrive, **model_changes)
    return VirtualODriveAxis(M1, model, t0=0.0)


def heartbeats(frames: list[can.Message]) -> list[feedback.Heartbeat]:
    return [feedback.decode_heartbeat(f) for f in frames
            if f.arbitration_id & 0x1F == Command.HEARTBEAT]


def enable(ax: VirtualODriveAxis, t: float = 0.0) -> None:
    ax.handle(commands.encode_set_axis_state(1, AxisState.CLOSED_LOOP_CONTROL), t)
    assert ax.state is AxisState.CLOSED_LOOP_CONTROL


def stream(ax: VirtualODriveAxis, t0: float, t1: float, pos: float, dt: float = 0.005,
           vel_ff: float = 0.0) -> list[can.Message]:
    out = []
    t = t0
    while t < t1 - 1e-12:
        out += ax.handle(commands.encode_set_input_pos(1, pos, vel_ff, 0.0), t)
        t += dt
        out += ax.advance(t)
    return out


def test_cyclic_frames_follow_the_configured_rates() -> None:
    ax = axis()
    frames = ax.advance(1.0)
    hb = [f for f in frames if f.arbitration_id == 0x21]
    enc = [f for f in frames if f.arbitration_id == 0x29]
    iq = [f for f in frames if f.arbitration_id == 0x34]
    # motors.yaml: heartbeat 10 Hz, encoder 200 Hz, Iq 50 Hz; all start at power-on.
    assert len(hb) == 11 and len(enc) == 201 and len(iq) == 51
    assert [f.timestamp for f in hb] == pytest.approx([0.1 * k for k in range(11)])
    assert {f.arbitration_id for f in frames} == {0x21, 0x29, 0x34}  # torques/error at 0 Hz


def test_enable_then_idle_and_heartbeat_reports_state() -> None:
    ax = axis()
    hb = heartbeats(ax.advance(0.05))
    assert hb[-1].axis_state is AxisState.IDLE and hb[-1].axis_error == 0
    enable(ax, 0.05)
    assert heartbeats(stream(ax, 0.05, 0.25, 0.0))[-1].axis_state is AxisState.CLOSED_LOOP_CONTROL
    ax.handle(commands.encode_set_axis_state(1, AxisState.IDLE), 0.3)
    assert ax.state is AxisState.IDLE
    assert heartbeats(ax.advance(0.5))[-1].axis_state is AxisState.IDLE


def test_position_feedback_lags_and_then_reaches_the_setpoint() -> None:
    ax = axis()
    enable(ax)
    stream(ax, 0.0, 0.02, 0.05)
    early = ax.position_estimate
    assert 0.0 < early < 0.05  # it moves, but 20 ms is not enough
    stream(ax, 0.02, 1.0, 0.05)
    assert ax.position_estimate == pytest.approx(0.05, abs=1e-6)
    # A ramp without velocity feed-forward lags by about v / pos_gain.
    ax2 = axis()
    enable(ax2)
    v = 0.5
    t = 0.0
    while t < 0.5:
        ax2.handle(commands.encode_set_input_pos(1, v * t, 0.0, 0.0), t)
        t += 0.001
        ax2.advance(t)
    lag = v * t - ax2.position_estimate
    assert lag == pytest.approx(v / SIM.odrive.position_bandwidth_rad_s, rel=0.1)


def test_velocity_and_current_limits_bound_the_motion() -> None:
    ax = axis(overspeed_tolerance=0.0)
    enable(ax)
    ax.handle(commands.encode_set_limits(1, 0.5, 10.0), 0.0)
    peak = 0.0
    t = 0.0
    while t < 0.5:
        ax.handle(commands.encode_set_input_pos(1, 10.0, 0.0, 0.0), t)
        t += 0.005
        ax.advance(t)
        peak = max(peak, ax.velocity_turns_s)
    # The integrator overshoots a little while accelerating; then it cruises at the limit.
    assert 0.5 <= peak < 0.55
    assert ax.velocity_turns_s == pytest.approx(0.5, rel=1e-3)
    ax3 = axis()
    enable(ax3)
    ax3.handle(commands.encode_set_limits(1, 20.0, 0.5), 0.0)
    ax3.handle(commands.encode_set_input_pos(1, 1.0, 0.0, 0.0), 0.0)
    ax3.advance(0.002)
    assert abs(ax3.torque_Nm) == pytest.approx(0.5 * SIM.odrive.torque_constant_Nm_per_A)


def test_overspeed_trips_velocity_limit_violation() -> None:
    ax = axis()
    enable(ax)
    # A torque feed-forward far beyond what the velocity loop can hold spins it out.
    ax.handle(commands.encode_set_limits(1, 0.2, 10.0), 0.0)
    ax.handle(commands.encode_set_input_pos(1, 0.0, 0.0, 30.0), 0.0)
    ax.advance(0.05)
    assert ax.state is AxisState.IDLE
    assert ax.axis_error & AxisError.VELOCITY_LIMIT_VIOLATION


def test_iq_and_torque_answer_the_load() -> None:
    ax = axis()
    ax.load_torque_Nm = 0.05
    enable(ax)
    stream(ax, 0.0, 1.0, 0.0)
    (iq_msg,) = ax.handle(commands.encode_request(1, Command.GET_IQ), 1.0)
    (tq_msg,) = ax.handle(commands.encode_request(1, Command.GET_TORQUES), 1.0)
    iq, tq = feedback.decode_iq(iq_msg), feedback.decode_torques(tq_msg)
    # At rest the integrator holds the load: τ = load, Iq = τ / Kt.
    assert tq.torque_estimate_Nm == pytest.approx(0.05, rel=1e-3)
    assert iq.iq_measured_A == pytest.approx(0.05 / SIM.odrive.torque_constant_Nm_per_A, rel=1e-3)
    assert ax.position_estimate == pytest.approx(0.0, abs=1e-6)


def test_rtr_requests_are_answered_with_the_requested_frame() -> None:
    ax = axis()
    for cmd in (Command.HEARTBEAT, Command.GET_ERROR, Command.GET_ENCODER_ESTIMATES,
                Command.GET_IQ, Command.GET_TORQUES):
        req = commands.encode_request(1, cmd)
        (ans,) = ax.handle(req, 0.01)
        assert ans.arbitration_id == (1 << 5) | cmd and not ans.is_remote_frame
        assert ans.timestamp == 0.01
    # another node's request
    assert ax.handle(commands.encode_request(2, Command.HEARTBEAT), 0.01) == []
    assert ax.counters.rtr_answered == 5


def test_errors_disarm_and_clear_errors_rearms() -> None:
    ax = axis()
    enable(ax)
    ax.raise_error(AxisError.DRV_FAULT, 0.1)
    assert ax.state is AxisState.IDLE
    (err,) = ax.handle(commands.encode_request(1, Command.GET_ERROR), 0.1)
    status = feedback.decode_error_status(err)
    assert status.active_errors == AxisError.DRV_FAULT == status.disarm_reason
    hb = heartbeats(ax.advance(0.3))[-1]
    assert hb.axis_error & AxisError.DRV_FAULT
    assert hb.procedure_result == odrive.ProcedureResult.DISARMED
    ax.handle(commands.encode_set_axis_state(1, AxisState.CLOSED_LOOP_CONTROL), 0.3)
    assert ax.state is AxisState.IDLE  # refuses to arm with an active error
    ax.handle(commands.encode_clear_errors(1), 0.31)
    assert ax.axis_error == 0
    enable(ax, 0.32)


def test_estop_raises_estop_requested() -> None:
    ax = axis()
    enable(ax)
    ax.handle(commands.encode_estop(1), 0.1)
    assert ax.state is AxisState.IDLE and ax.axis_error == AxisError.ESTOP_REQUESTED


def test_watchdog_trips_when_commands_stop() -> None:
    ax = axis(enable_watchdog=True, watchdog_timeout_s=0.1)
    enable(ax)
    stream(ax, 0.0, 0.5, 0.0)
    assert ax.state is AxisState.CLOSED_LOOP_CONTROL
    frames = ax.advance(0.75)
    assert ax.state is AxisState.IDLE
    assert ax.axis_error == AxisError.WATCHDOG_TIMER_EXPIRED
    assert ax.counters.watchdog_trips == 1
    # The trip happens at last command + timeout, and the heartbeat shows it.
    last_cmd = 0.495
    assert ax.next_event() > 0.75
    hb_after = [feedback.decode_heartbeat(f) for f in frames
                if f.arbitration_id == 0x21 and f.timestamp > last_cmd + 0.1]
    assert hb_after and all(h.axis_error & AxisError.WATCHDOG_TIMER_EXPIRED for h in hb_after)


def test_watchdog_off_keeps_the_axis_armed() -> None:
    ax = axis(watchdog_timeout_s=0.0)
    enable(ax)
    ax.advance(5.0)
    assert ax.state is AxisState.CLOSED_LOOP_CONTROL


@pytest.mark.parametrize(("encoder", "reads_zero"), [("incremental", True), ("absolute", False)])
def test_reboot_is_silent_then_idle_with_errors_cleared(encoder: str, reads_zero: bool) -> None:
    ax = axis(encoder=encoder, boot_time_s=0.5)
    enable(ax)
    stream(ax, 0.0, 1.0, 0.2)
    ax.raise_error(AxisError.DRV_FAULT, 1.0)
    ax.reboot(1.0)
    assert ax.advance(1.49) == []  # silent while booting
    assert ax.handle(commands.encode_request(1, Command.HEARTBEAT), 1.2) == []
    frames = ax.advance(1.6)
    hb = heartbeats(frames)
    assert hb and hb[0].axis_state is AxisState.IDLE and hb[0].axis_error == 0
    assert frames[0].timestamp == pytest.approx(1.5)
    assert ax.position_turns == pytest.approx(0.2, abs=1e-4)  # the rotor did not move
    assert ax.position_estimate == pytest.approx(0.0 if reads_zero else 0.2, abs=1e-4)
    assert ax.counters.reboots == 1


def test_reboot_command_from_the_host() -> None:
    ax = axis()
    msg = can.Message(arbitration_id=(1 << 5) | Command.REBOOT, is_extended_id=False, dlc=1,
                      data=b"\x00")
    ax.handle(msg, 0.1)
    assert ax.booting


def test_calibration_request_runs_and_returns_to_idle() -> None:
    ax = axis(calibration_time_s=0.3)
    ax.handle(commands.encode_set_axis_state(1, AxisState.FULL_CALIBRATION_SEQUENCE), 0.0)
    hb = heartbeats(ax.advance(0.15))[-1]
    assert hb.axis_state is AxisState.FULL_CALIBRATION_SEQUENCE
    assert hb.procedure_result == odrive.ProcedureResult.BUSY
    hb = heartbeats(ax.advance(0.45))[-1]
    assert hb.axis_state is AxisState.IDLE and hb.procedure_result == odrive.ProcedureResult.SUCCESS


def test_unsupported_control_mode_refuses_closed_loop_loudly() -> None:
    ax = axis()
    for modes in ((ControlMode.VELOCITY_CONTROL, InputMode.TRAP_TRAJ),
                  (ControlMode.VOLTAGE_CONTROL, InputMode.PASSTHROUGH),
                  (ControlMode.POSITION_CONTROL, InputMode.MIRROR)):
        ax = axis()
        ax.handle(commands.encode_set_controller_mode(1, *modes), 0.0)
        ax.handle(commands.encode_set_axis_state(1, AxisState.CLOSED_LOOP_CONTROL), 0.0)
        assert ax.state is AxisState.IDLE and ax.axis_error & AxisError.BAD_CONFIG, modes


def test_trap_traj_reaches_the_target_and_sets_trajectory_done() -> None:
    ax = axis()
    ax.handle(commands.encode_set_controller_mode(1, ControlMode.POSITION_CONTROL,
                                                InputMode.TRAP_TRAJ), 0.0)
    enable(ax)
    ax.handle(commands.encode_set_input_pos(1, 1.0, 0.0, 0.0), 0.0)
    assert not ax.trajectory_done
    peak = 0.0
    t = 0.0
    while t < 0.15:  # keep the watchdog fed with a harmless RTR
        ax.handle(commands.encode_request(1, Command.HEARTBEAT), t)
        t += 0.01
        ax.advance(t)
        peak = max(peak, ax.loop.vel_setpoint)
    assert peak <= SIM.odrive.trap_traj_velocity_rev_s + 1e-9
    while t < 1.0:
        ax.handle(commands.encode_request(1, Command.HEARTBEAT), t)
        t += 0.01
        ax.advance(t)
    assert ax.trajectory_done
    assert ax.position_estimate == pytest.approx(1.0, abs=1e-3)


def test_short_and_malformed_frames() -> None:
    ax = axis()
    # The ODrive examples send Set_Axis_State with 4 bytes; the firmware accepts it.
    short = can.Message(arbitration_id=0x27, is_extended_id=False, data=struct.pack("<I", 8))
    ax.handle(short, 0.0)
    assert ax.state is AxisState.CLOSED_LOOP_CONTROL
    bad_limits = can.Message(arbitration_id=0x2F, is_extended_id=False,
                             data=struct.pack("<ff", math.nan, 1.0))
    ax.handle(bad_limits, 0.0)
    unknown = can.Message(arbitration_id=(1 << 5) | 0x1E, is_extended_id=False, data=b"")
    ax.handle(unknown, 0.0)
    dfu = can.Message(arbitration_id=(1 << 5) | Command.ENTER_DFU_MODE, is_extended_id=False,
                      data=b"")
    ax.handle(dfu, 0.0)
    assert ax.counters.malformed == 2 and ax.counters.unsupported == 1
    assert ax.state is AxisState.CLOSED_LOOP_CONTROL


_MESSAGE_SLOTS = ("timestamp", "arbitration_id", "is_extended_id", "is_remote_frame",
                  "is_error_frame", "channel", "dlc", "data", "is_fd", "is_rx",
                  "bitrate_switch", "error_state_indicator")


def _fields(msg: can.Message) -> tuple[object, ...]:
    return tuple(getattr(msg, s) for s in _MESSAGE_SLOTS)


@given(st.binary(min_size=8, max_size=8), st.sampled_from(list(InputMode)))
def test_streaming_setpoint_is_read_as_the_codec_decodes_it(payload: bytes,
                                                            mode: InputMode) -> None:
    # The axis reads Set_Input_Pos without the codec (its per-frame fast path): the
    # same input_pos / input_vel / input_torque, bit for bit, NaN and inf included.
    ax = axis()
    ax.config.input_mode = mode
    ax.trajectory_done = True
    msg = can.Message(arbitration_id=(1 << 5) | Command.SET_INPUT_POS, is_extended_id=False,
                      data=payload)
    assert ax.handle(msg, 0.0) == []
    want = commands.decode_set_input_pos(msg)
    got = (ax.loop.input_pos, ax.loop.input_vel, ax.loop.input_torque)
    assert struct.pack("<3d", *got) == struct.pack(
        "<3d", want.position_rev, want.velocity_ff_rev_s, want.torque_ff_Nm)
    assert ax.trajectory_done is (mode != InputMode.TRAP_TRAJ)
    assert ax.counters.received == 1 and ax.counters.malformed == 0


_F32 = st.floats(-layout.FLOAT32_MAX, layout.FLOAT32_MAX, allow_nan=False)


@given(st.integers(0, layout.NODE_ID_MAX), _F32, _F32)
def test_drive_frames_are_the_codecs(node: int, a: float, b: float) -> None:
    for cmd, encode in ((Command.GET_ENCODER_ESTIMATES, feedback.encode_encoder_estimates),
                        (Command.GET_IQ, feedback.encode_iq)):
        assert _fields(two_float_frame(node, cmd, a, b, encode)) == _fields(encode(node, a, b))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e39])
def test_drive_frames_refuse_what_the_codec_refuses(bad: float) -> None:
    with pytest.raises(ValueError, match="position_rev"):
        two_float_frame(1, Command.GET_ENCODER_ESTIMATES, bad, 0.0,
                        feedback.encode_encoder_estimates)
    with pytest.raises(ValueError, match="iq_measured_A"):
        two_float_frame(1, Command.GET_IQ, 0.0, bad, feedback.encode_iq)


# ----------------------------------------------------------------------------- MIT


def mit_motor(layout_model: str = "DM4310", timeout_s: float = 0.0) -> VirtualMitMotor:
    models = load_mit_models()
    spec = dataclasses.replace(M1, protocol="mit", node_id=5, host_id=0x15,
                               mit_model=models[layout_model], kp_Nm_per_rad=20.0,
                               kd_Nm_s_per_rad=0.5, cyclic_rates_hz={})
    return VirtualMitMotor(spec, dataclasses.replace(SIM.mit, timeout_s=timeout_s))


def test_mit_motor_enters_tracks_and_replies() -> None:
    motor = mit_motor()
    ranges = motor.ranges
    (reply,) = motor.handle(mit.encode_enter(5), 0.0)
    assert reply.arbitration_id == 0x15
    assert mit.decode_reply(reply, ranges).status == mit.DamiaoStatus.ENABLED
    t = 0.0
    last = None
    while t < 1.0:
        cmd = mit.encode_command(5, ranges, 1.0, 0.0, 20.0, 0.5, 0.0).message
        (last,) = motor.handle(cmd, t)
        t += 0.002
    assert last is not None
    rep = mit.decode_reply(last, ranges)
    assert rep.position_rad == pytest.approx(1.0, abs=2 * ranges.step("position"))
    motor.handle(mit.encode_set_zero(5), t)
    assert motor.position_estimate == pytest.approx(0.0)
    (off,) = motor.handle(mit.encode_exit(5), t)
    assert mit.decode_reply(off, ranges).status == mit.DamiaoStatus.DISABLED


def test_mit_motor_load_torque_and_timeout() -> None:
    motor = mit_motor(timeout_s=0.05)
    ranges = motor.ranges
    motor.load_torque_Nm = 2.0
    motor.handle(mit.encode_enter(5), 0.0)
    t = 0.0
    while t < 1.0:
        (last,) = motor.handle(mit.encode_command(5, ranges, 0.0, 0.0, 20.0, 0.5, 0.0).message, t)
        t += 0.002
    rep = mit.decode_reply(last, ranges)
    # A PD law without integrator sags by load / kp and then holds the load.
    assert rep.position_rad == pytest.approx(-2.0 / 20.0, abs=0.01)
    assert rep.torque_Nm == pytest.approx(2.0, abs=2 * ranges.step("torque"))
    motor.advance(t + 0.1)
    assert motor.status == mit.DamiaoStatus.COMMUNICATION_LOST and not motor.enabled


def test_heating_past_a_full_queue_is_the_heating_of_every_step() -> None:
    # More steps than the queue holds (65 536) without a read: the full queue is applied
    # on the way, in order, and the end reads the bits of a run read every 5 000 steps.
    def run(read_every: int | None) -> tuple[float, float]:
        ax = axis()
        enable(ax)
        t = 0.0
        for k in range(70_000):
            if k % 7 == 0:
                ax.handle(commands.encode_set_input_pos(1, 0.05 * math.sin(0.01 * k)), t)
            t += 0.001
            ax.advance(t)
            if read_every and k % read_every == 0:
                assert ax.motor_temperature_C >= SIM.odrive.ambient_temperature_C
        return ax.motor_temperature_C, ax.fet_temperature_C

    unread, read = run(None), run(5_000)
    assert unread == read
    assert unread[0] > SIM.odrive.ambient_temperature_C


def test_queued_heating_is_the_heating_of_every_step() -> None:
    # The axis queues each step's heating and applies it when a temperature is read:
    # reading after every step (a queue of one) and once at the end give the same
    # bits, and both equal the first-order step written out here.
    def run(read_every_step: bool) -> tuple[list[float], VirtualODriveAxis]:
        ax = axis()
        enable(ax)
        seen, t = [], 0.0
        for k in range(3000):
            if k % 7 == 0:
                ax.handle(commands.encode_set_input_pos(1, 0.05 * math.sin(0.01 * k), 0.0, 0.0), t)
            t += 0.0007 + 0.0003 * (k % 3)
            ax.load_torque_Nm = 0.2 * math.sin(0.003 * k)
            ax.advance(t)
            if read_every_step:
                seen.append(ax.motor_temperature_C)
        return seen, ax

    each, a = run(True)
    _, b = run(False)
    assert (a.motor_temperature_C, a.fet_temperature_C) == (b.motor_temperature_C,
                                                            b.fet_temperature_C)
    assert each[-1] == b.motor_temperature_C > SIM.odrive.ambient_temperature_C
    # One step by hand, from a known state.
    m = SIM.odrive
    a.torque_Nm, a.state = 0.3, AxisState.IDLE
    a.velocity_turns_s = 0.0  # at rest and disarmed: the step only heats
    before, t0 = a.motor_temperature_C, a._t
    a.advance(t0 + 0.002)
    loss = 1.5 * m.phase_resistance_ohm * (0.3 / m.torque_constant_Nm_per_A) ** 2
    k = 1.0 - math.exp(-((t0 + 0.002) - t0) / m.thermal_time_constant_s)
    want = before + k * (m.ambient_temperature_C + m.motor_thermal_resistance_K_per_W * loss
                         - before)
    assert a.motor_temperature_C == want
