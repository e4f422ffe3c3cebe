"""ODrive CANSimple codec: golden bytes for every frame, bad frames, round trips."""

from __future__ import annotations

import math
import struct

import can
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from wristctl.canbus import odrive
from wristctl.canbus.odrive import (
    AxisError,
    AxisState,
    Command,
    ControlMode,
    InputMode,
    ProcedureResult,
    commands,
    feedback,
    layout,
    sdo,
)
from wristctl.canbus.odrive.enums import AXIS_ERROR_TEXT


def frame(arbitration_id: int, hex_bytes: str, *, remote: bool = False, dlc: int | None = None,
          extended: bool = False) -> can.Message:
    data = bytes.fromhex(hex_bytes)
    return can.Message(arbitration_id=arbitration_id, data=b"" if remote else data,
                       dlc=len(data) if dlc is None else dlc, is_remote_frame=remote,
                       is_extended_id=extended)


def assert_frame(msg: can.Message, arbitration_id: int, hex_bytes: str) -> None:
    assert msg.arbitration_id == arbitration_id
    assert msg.is_extended_id is False
    assert msg.is_remote_frame is False
    assert msg.dlc == len(bytes.fromhex(hex_bytes))
    assert bytes(msg.data) == bytes.fromhex(hex_bytes)


# ----------------------------------------------------------------------------- golden bytes


def test_arbitration_id_is_node_shifted_by_five_or_command():
    assert layout.arbitration_id(1, Command.SET_INPUT_POS) == 0x2C
    assert layout.arbitration_id(63, Command.GET_TORQUES) == 0x7FC
    assert layout.split_arbitration_id(0x7FC) == (63, 0x1C)
    with pytest.raises(ValueError, match=r"node_id must be in \[0, 63\]"):
        layout.arbitration_id(64, Command.HEARTBEAT)


def test_heartbeat_golden():
    msg = feedback.encode_heartbeat(1, AxisError.WATCHDOG_TIMER_EXPIRED,
                                  AxisState.CLOSED_LOOP_CONTROL, ProcedureResult.SUCCESS,
                                  trajectory_done=True)
    assert_frame(msg, 0x21, "00 00 00 01 08 00 01 00")
    hb = feedback.decode_heartbeat(frame(0x21, "00 00 00 01 08 00 01 00"))
    assert hb == feedback.Heartbeat(1, AxisError.WATCHDOG_TIMER_EXPIRED,
                                  AxisState.CLOSED_LOOP_CONTROL, ProcedureResult.SUCCESS, True)
    # Procedure result 14 at byte 5, trajectory flag only in bit 48.
    hb = feedback.decode_heartbeat(frame(0x41, "00 00 00 00 01 0E FE 00"))
    assert (hb.node_id, hb.axis_state, hb.procedure_result, hb.trajectory_done) == (
        2, AxisState.IDLE, ProcedureResult.NOT_CALIBRATED, False)


def test_heartbeat_keeps_unknown_state_as_int():
    hb = feedback.decode_heartbeat(frame(0x21, "00 00 00 00 63 00 00 00"))
    assert hb.axis_state == 0x63
    assert not isinstance(hb.axis_state, AxisState)


def test_estop_golden():
    msg = commands.encode_estop(2)
    assert_frame(msg, 0x42, "")
    assert commands.decode_estop(frame(0x42, "")) == commands.Estop(2)


def test_get_error_golden():
    msg = feedback.encode_error_status(3, AxisError.DRV_FAULT, AxisError.ESTOP_REQUESTED)
    assert_frame(msg, 0x63, "20 00 00 00 00 00 00 02")
    st_ = feedback.decode_error_status(frame(0x63, "20 00 00 00 00 00 00 02"))
    assert st_ == feedback.ErrorStatus(3, AxisError.DRV_FAULT, AxisError.ESTOP_REQUESTED)


def test_set_axis_state_golden():
    assert_frame(commands.encode_set_axis_state(1, AxisState.CLOSED_LOOP_CONTROL), 0x27,
                 "08 00 00 00 00 00 00 00")
    assert_frame(commands.encode_set_axis_state(1, AxisState.IDLE), 0x27, "01 00 00 00 00 00 00 00")
    assert_frame(commands.encode_set_axis_state(2, AxisState.FULL_CALIBRATION_SEQUENCE), 0x47,
                 "03 00 00 00 00 00 00 00")
    req = commands.decode_set_axis_state(frame(0x27, "08 00 00 00 00 00 00 00"))
    assert req == commands.AxisStateRequest(1, AxisState.CLOSED_LOOP_CONTROL)
    with pytest.raises(ValueError, match="99 is not a valid AxisState"):
        commands.encode_set_axis_state(1, 99)


def test_encoder_estimates_golden():
    assert_frame(feedback.encode_encoder_estimates(1, 1.0, -2.5), 0x29, "00 00 80 3F 00 00 20 C0")
    est = feedback.decode_encoder_estimates(frame(0x29, "00 00 80 3F 00 00 20 C0"))
    assert est == feedback.EncoderEstimates(1, 1.0, -2.5)


def test_set_controller_mode_golden():
    msg = commands.encode_set_controller_mode(2, ControlMode.POSITION_CONTROL,
                                            InputMode.PASSTHROUGH)
    assert_frame(msg, 0x4B, "03 00 00 00 01 00 00 00")
    msg = commands.encode_set_controller_mode(2, ControlMode.POSITION_CONTROL, InputMode.TRAP_TRAJ)
    assert_frame(msg, 0x4B, "03 00 00 00 05 00 00 00")
    modes = commands.decode_set_controller_mode(frame(0x4B, "03 00 00 00 05 00 00 00"))
    assert modes == commands.ControllerModes(2, ControlMode.POSITION_CONTROL, InputMode.TRAP_TRAJ)
    with pytest.raises(ValueError, match="7 is not a valid ControlMode"):
        commands.encode_set_controller_mode(2, 7, 1)


def test_set_input_pos_golden():
    assert_frame(commands.encode_set_input_pos(1, 1.5, 2.0, 0.5), 0x2C, "00 00 C0 3F D0 07 F4 01")
    assert_frame(commands.encode_set_input_pos(1, -0.25, -1.0, -0.001), 0x2C,
                 "00 00 80 BE 18 FC FF FF")
    assert_frame(commands.encode_set_input_pos(3, 0.0), 0x6C, "00 00 00 00 00 00 00 00")
    sp = commands.decode_set_input_pos(frame(0x2C, "00 00 C0 3F D0 07 F4 01"))
    assert sp.node_id == 1
    assert sp.position_rev == 1.5
    assert sp.velocity_ff_rev_s == pytest.approx(2.0, abs=1e-12)
    assert sp.torque_ff_Nm == pytest.approx(0.5, abs=1e-12)


def test_set_limits_golden():
    assert_frame(commands.encode_set_limits(3, 10.0, 4.0), 0x6F, "00 00 20 41 00 00 80 40")
    assert commands.decode_set_limits(frame(0x6F, "00 00 20 41 00 00 80 40")) == commands.Limits(
        3, 10.0, 4.0)
    with pytest.raises(ValueError, match=">= 0"):
        commands.encode_set_limits(3, -1.0, 4.0)


def test_get_iq_golden():
    assert_frame(feedback.encode_iq(1, 1.25, 0.5), 0x34, "00 00 A0 3F 00 00 00 3F")
    assert feedback.decode_iq(frame(0x34, "00 00 A0 3F 00 00 00 3F")) == feedback.Iq(1, 1.25, 0.5)


def test_clear_errors_golden():
    assert_frame(commands.encode_clear_errors(2), 0x58, "00")
    assert_frame(commands.encode_clear_errors(2, identify=True), 0x58, "01")
    assert commands.decode_clear_errors(frame(0x58, "01")) == commands.ClearErrors(2, True)


def test_get_torques_golden():
    assert_frame(feedback.encode_torques(3, 0.5, -0.75), 0x7C, "00 00 00 3F 00 00 40 BF")
    assert feedback.decode_torques(frame(0x7C, "00 00 00 3F 00 00 40 BF")) == feedback.Torques(
        3, 0.5, -0.75)


@pytest.mark.parametrize(
    ("cmd", "arbitration_id"),
    [
        (Command.HEARTBEAT, 0x21),
        (Command.GET_ERROR, 0x23),
        (Command.GET_ENCODER_ESTIMATES, 0x29),
        (Command.GET_IQ, 0x34),
        (Command.GET_TORQUES, 0x3C),
    ],
)
def test_rtr_requests(cmd, arbitration_id):
    msg = commands.encode_request(1, cmd)
    assert msg.is_remote_frame is True
    assert msg.is_extended_id is False
    assert msg.arbitration_id == arbitration_id
    assert msg.dlc == 8  # the answer's length
    assert bytes(msg.data) == b""
    assert commands.decode_request(msg) == (1, cmd)


def test_only_get_frames_are_requestable():
    with pytest.raises(ValueError, match="cannot be requested"):
        commands.encode_request(1, Command.SET_INPUT_POS)
    with pytest.raises(ValueError, match="remote"):
        commands.decode_request(frame(0x29, "00" * 8))


# ----------------------------------------------------------------------------- bad frames


@pytest.mark.parametrize(
    ("decoder", "arbitration_id", "dlc"),
    [
        (feedback.decode_heartbeat, 0x21, 7),
        (feedback.decode_encoder_estimates, 0x29, 4),
        (feedback.decode_error_status, 0x23, 0),
        (feedback.decode_iq, 0x34, 6),
        (feedback.decode_torques, 0x3C, 5),
        (commands.decode_set_input_pos, 0x2C, 7),
        (commands.decode_clear_errors, 0x38, 2),
        (commands.decode_estop, 0x22, 1),
    ],
)
def test_wrong_dlc_names_expected_length(decoder, arbitration_id, dlc):
    with pytest.raises(ValueError, match=rf"expected DLC \d+ for \w+, got DLC {dlc}"):
        decoder(frame(arbitration_id, "00" * dlc))


def test_wrong_command_id_names_expected_command():
    msg = r"expected command HEARTBEAT \(0x01\), got command id 0x09"
    with pytest.raises(ValueError, match=msg):
        feedback.decode_heartbeat(frame(0x29, "00" * 8))


def test_extended_id_and_rtr_are_rejected():
    with pytest.raises(ValueError, match="standard 11-bit"):
        feedback.decode_heartbeat(frame(0x21, "00" * 8, extended=True))
    with pytest.raises(ValueError, match="remote"):
        feedback.decode_encoder_estimates(frame(0x29, "", remote=True, dlc=8))


# ----------------------------------------------------------------------------- values


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_values_raise(bad):
    with pytest.raises(ValueError, match="finite"):
        commands.encode_set_input_pos(1, bad)
    with pytest.raises(ValueError, match="finite"):
        commands.encode_set_input_pos(1, 0.0, velocity_ff_rev_s=bad)
    with pytest.raises(ValueError, match="finite"):
        commands.encode_set_input_pos(1, 0.0, torque_ff_Nm=bad)
    with pytest.raises(ValueError, match="finite"):
        commands.encode_set_limits(1, bad, 1.0)


def test_position_beyond_float32_raises():
    with pytest.raises(ValueError, match="float32"):
        commands.encode_set_input_pos(1, 1e39)


def test_feed_forward_limits_are_exact_and_overflow_is_rejected_not_wrapped():
    top = commands.decode_set_input_pos(commands.encode_set_input_pos(1, 0.0, 32.767, -32.768))
    assert top.velocity_ff_rev_s == pytest.approx(32.767, abs=1e-9)
    assert top.torque_ff_Nm == pytest.approx(-32.768, abs=1e-9)
    for kwargs in ({"velocity_ff_rev_s": 32.768}, {"velocity_ff_rev_s": -32.7690},
                   {"torque_ff_Nm": 40.0}, {"torque_ff_Nm": -1e6}):
        with pytest.raises(ValueError, match="overflows the int16"):
            commands.encode_set_input_pos(1, 0.0, **kwargs)


def test_every_error_bit_has_text_and_is_described():
    for flag in AxisError:
        if flag is AxisError.NONE:
            continue
        assert flag in AXIS_ERROR_TEXT, flag
        text = odrive.describe_errors(int(flag))
        assert text.startswith(flag.name)
        assert AXIS_ERROR_TEXT[flag] in text
    assert odrive.describe_errors(0) == "no error"
    both = odrive.describe_errors(AxisError.DRV_FAULT | AxisError.ESTOP_REQUESTED | 0x80)
    assert "DRV_FAULT" in both
    assert "ESTOP_REQUESTED" in both
    assert "unknown bits 0x00000080" in both


# ----------------------------------------------------------------------------- round trips

node_ids = st.integers(0, layout.NODE_ID_MAX)
f32_range = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
ff_range = st.floats(-32.768, 32.767, allow_nan=False, allow_infinity=False)


@given(node_ids, f32_range, ff_range, ff_range)
def test_set_input_pos_round_trip_within_quantisation(node, pos, vel, trq):
    msg = commands.encode_set_input_pos(node, pos, vel, trq)
    assert msg.dlc == 8
    out = commands.decode_set_input_pos(msg)
    assert out.node_id == node
    # float32: exact after rounding to binary32: half an ulp relative, or half the
    # smallest subnormal (2^-150) where the value underflows.
    assert out.position_rev == float(np.float32(pos))
    assert abs(out.position_rev - pos) <= abs(pos) * 2.0**-24 + 2.0**-150
    # int16 × 0.001: within half a step, plus float rounding of the scale.
    assert abs(out.velocity_ff_rev_s - vel) <= 0.0005 + 1e-12
    assert abs(out.torque_ff_Nm - trq) <= 0.0005 + 1e-12


@given(node_ids, f32_range, f32_range)
def test_two_float_frames_round_trip(node, a, b):
    for enc, dec, fields in (
        (feedback.encode_encoder_estimates, feedback.decode_encoder_estimates,
         ("position_rev", "velocity_rev_s")),
        (feedback.encode_iq, feedback.decode_iq, ("iq_setpoint_A", "iq_measured_A")),
        (feedback.encode_torques, feedback.decode_torques,
         ("torque_target_Nm", "torque_estimate_Nm")),
    ):
        out = dec(enc(node, a, b))
        assert out.node_id == node
        assert getattr(out, fields[0]) == float(np.float32(a))
        assert getattr(out, fields[1]) == float(np.float32(b))


@given(node_ids, st.integers(0, 2**32 - 1), st.sampled_from(list(AxisState)),
       st.sampled_from(list(ProcedureResult)), st.booleans())
def test_heartbeat_round_trip(node, err, state, result, done):
    hb = feedback.decode_heartbeat(feedback.encode_heartbeat(node, err, state, result, done))
    assert (hb.node_id, int(hb.axis_error), hb.axis_state, hb.procedure_result,
            hb.trajectory_done) == (node, err, state, result, done)


@given(st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1))
def test_error_status_round_trip(active, disarm):
    out = feedback.decode_error_status(feedback.encode_error_status(5, active, disarm))
    assert (int(out.active_errors), int(out.disarm_reason)) == (active, disarm)
    assert struct.unpack("<II", bytes(feedback.encode_error_status(5, active, disarm).data)) == (
        active, disarm)


# ------------------------------------------------------- the rest of CANSimple (golden)


def test_set_input_vel_and_torque_golden():
    msg = commands.encode_set_input_vel(1, 2.5, -0.25)  # 2.5 = 0x40200000, -0.25 = 0xBE800000
    assert (msg.arbitration_id, bytes(msg.data).hex()) == (0x2D, "00002040000080be")
    assert commands.decode_float_command(msg) == commands.FloatCommand(1, Command.SET_INPUT_VEL,
                                                                    2.5, -0.25)
    msg = commands.encode_set_input_torque(2, 1.0)
    assert (msg.arbitration_id, bytes(msg.data).hex()) == (0x4E, "0000803f00000000")


def test_set_vel_gains_and_absolute_position_golden():
    assert bytes(commands.encode_set_vel_gains(1, 0.5, 2.0).data).hex() == "0000003f00000040"
    msg = commands.encode_set_absolute_position(3, -1.0)
    assert (msg.arbitration_id, bytes(msg.data).hex()) == (0x79, "000080bf00000000")
    with pytest.raises(ValueError, match="finite"):
        commands.decode_float_command(frame(0x3A, "0000c07f00000000"))  # NaN pos_gain


def test_sdo_golden_and_values():
    value = sdo.pack_sdo_value(0.2, "float")
    msg = sdo.encode_rx_sdo(1, odrive.SdoOpcode.WRITE, 0x0102, value)
    assert (msg.arbitration_id, bytes(msg.data).hex()) == (0x24, "01020100cdcc4c3e")
    decoded = sdo.decode_rx_sdo(msg)
    assert (decoded.opcode, decoded.endpoint_id) == (odrive.SdoOpcode.WRITE, 0x0102)
    assert sdo.unpack_sdo_value(decoded.value, "float") == pytest.approx(0.2)
    assert sdo.pack_sdo_value(True, "bool") == b"\x01\x00\x00\x00"
    with pytest.raises(ValueError, match="known"):
        sdo.pack_sdo_value(1, "uint64")
    with pytest.raises(ValueError, match="does not fit"):
        sdo.pack_sdo_value(300, "uint8")


def test_address_version_and_reboot_golden():
    msg = feedback.encode_address(1, 0x57C700000001)
    assert (msg.arbitration_id, bytes(msg.data).hex()) == (0x26, "0101000000c75700")
    assert feedback.decode_address(msg) == feedback.Address(1, 0x57C700000001)
    msg = feedback.encode_version(2, (4, 4, 58), (0, 6, 10))
    assert (msg.arbitration_id, bytes(msg.data).hex()) == (0x40, "0204043a00060a00")
    assert commands.encode_reboot(1, odrive.RebootAction.ERASE_CONFIGURATION).data == b"\x02"
    req = commands.encode_request(layout.BROADCAST_NODE_ID, Command.ADDRESS)
    assert (req.arbitration_id, req.is_remote_frame) == (0x3F << 5 | 0x06, True)


def test_an_empty_data_frame_on_a_get_id_is_a_request():
    assert commands.is_request(frame(0x37, ""))  # Get_Bus_Voltage_Current, no payload
    assert commands.decode_request(frame(0x37, "")) == (1, Command.GET_BUS_VOLTAGE_CURRENT)
    assert not commands.is_request(frame(0x22, ""))  # Estop: a command, not a request
    assert not commands.is_request(frame(0x37, "00" * 8))
