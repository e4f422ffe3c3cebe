"""The per-cycle setpoint encode (one validation, a precompiled struct, folded
conversion constants) gives the checked path's bytes and refuses what it refuses."""

from __future__ import annotations

import math
import re
import struct
import uuid

import can
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from wristctl.canbus import odrive
from wristctl.canbus.axes import AxisAdapter, ODriveAxis
from wristctl.canbus.driver import MotorDriver
from wristctl.canbus.odrive import commands, feedback, layout
from wristctl.config.motors import load_motors_config


def checked_set_input_pos(node: int, pos: float, vel: float, trq: float) -> bytes:
    """Set_Input_Pos as the codec built it before the fast path: every field checked."""
    data = struct.pack("<fhh", odrive._float32("position_rev", pos),
                       odrive._fixed_int16("velocity_ff_rev_s", vel, "rev/s"),
                       odrive._fixed_int16("torque_ff_Nm", trq, "N·m"))
    return bytes(odrive._data(node, odrive.Command.SET_INPUT_POS, data).data)


anything = st.floats(allow_nan=True, allow_infinity=True)


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 63), st.one_of(anything, st.floats(-1e3, 1e3)),
       st.one_of(anything, st.floats(-40.0, 40.0)), st.one_of(anything, st.floats(-40.0, 40.0)))
def test_set_input_pos_matches_the_checked_encode(node, pos, vel, trq) -> None:
    try:
        want = checked_set_input_pos(node, pos, vel, trq)
    except ValueError as exc:
        with pytest.raises(ValueError, match=str(exc).split(" ")[0]):
            commands.encode_set_input_pos(node, pos, vel, trq)
        return
    msg = commands.encode_set_input_pos(node, pos, vel, trq)
    assert bytes(msg.data) == want
    assert (msg.arbitration_id, msg.dlc, msg.is_extended_id, msg.is_remote_frame) == (
        node << 5 | 0x0C, 8, False, False)


@pytest.mark.parametrize("node", [-1, 64, 1.0, True])
def test_set_input_pos_checks_the_node_id(node) -> None:
    with pytest.raises((ValueError, TypeError)):
        commands.encode_set_input_pos(node, 0.0)


@settings(max_examples=300, deadline=None)
@given(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-0.5, 0.5))
def test_adapter_setpoint_is_the_motor_spec_conversion(p, v, e) -> None:
    cfg = load_motors_config()
    for spec in cfg.motors:
        axis = ODriveAxis(spec, lambda: 0.0, cfg)
        p_ = min(max(p, spec.position_min), spec.position_max)
        v_ = max(-spec.velocity_limit, min(v, spec.velocity_limit))
        msg, clamped, nudged = axis.setpoint(p_, v_, e)
        want = commands.encode_set_input_pos(spec.node_id, spec.turns_from_joint(p_),
                                           spec.turns_s_from_joint_velocity(v_),
                                           spec.torque_from_effort(e))
        assert bytes(msg.data) == bytes(want.data) and (clamped, nudged) == ((), ())


def test_adapter_setpoint_refuses_with_the_limit_in_the_message() -> None:
    cfg = load_motors_config()
    spec = cfg.motors[0]
    axis = ODriveAxis(spec, lambda: 0.0, cfg)
    with pytest.raises(ValueError, match="outside its limits"):
        axis.setpoint(spec.position_max + 1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="exceeds its limit"):
        axis.setpoint(0.0, spec.velocity_limit * 2.0, 0.0)
    with pytest.raises(ValueError, match="outside its limits"):
        axis.setpoint(math.nan, 0.0, 0.0)


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 0xFFFF), st.integers(0, 0xFFF), st.integers(0, 0xFFF),
       st.integers(0, 0xFFF), st.integers(0, 0xFFF))
def test_mit_command_word_is_the_byte_layout(p, v, kp, kd, t) -> None:
    from wristctl.canbus import mit

    want = bytes([p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (kp >> 8), kp & 0xFF,
                  kd >> 4, ((kd & 0xF) << 4) | (t >> 8), t & 0xFF])
    assert mit._pack_command(p, v, kp, kd, t) == want


@settings(max_examples=300, deadline=None)
@given(st.one_of(anything, st.floats(-2.0, 2.0)), st.one_of(anything, st.floats(-40.0, 40.0)),
       st.one_of(anything, st.floats(-1e3, 1e3)))
@example(0.0, 0.0, 1.797693134862316e305)  # finite, but past the float range once scaled
def test_odrive_setpoint_fast_path_is_the_generic_path(p, v, e) -> None:
    """ODriveAxis.setpoint (conversions and encode in one call) gives the bytes of the
    generic adapter path and refuses what it refuses, for any float."""
    cfg = load_motors_config()
    for spec in cfg.motors:
        if spec.protocol != "odrive":
            continue
        axis = ODriveAxis(spec, lambda: 0.0, cfg)
        try:
            want = AxisAdapter.setpoint(axis, p, v, e)
        except (ValueError, OverflowError) as exc:
            with pytest.raises(type(exc)):
                axis.setpoint(p, v, e)
            continue
        msg, clamped, nudged = axis.setpoint(p, v, e)
        assert bytes(msg.data) == bytes(want[0].data) and (clamped, nudged) == want[1:]
        assert (msg.arbitration_id, msg.dlc, msg.is_extended_id, msg.is_remote_frame) == (
            want[0].arbitration_id, want[0].dlc, False, False)


frames = st.builds(
    lambda aid, data, ext, rtr, err: can.Message(
        arbitration_id=aid, data=data, is_extended_id=ext, is_remote_frame=rtr,
        is_error_frame=err, dlc=len(data)),
    st.one_of(st.integers(0, 0x7FF), st.sampled_from(
        [(n << 5) | int(c) for n in range(8) for c in odrive.Command])),
    st.binary(min_size=0, max_size=8), st.booleans(), st.just(False) | st.booleans(),
    st.just(False) | st.booleans())


@settings(max_examples=300, deadline=None)
@given(st.lists(frames, max_size=12))
def test_handle_routes_like_the_general_path(msgs) -> None:
    """The precomputed ODrive routes of MotorDriver.handle give the general path's
    answers, counters and motor states for any frame (the routes emptied, every frame
    takes the general path)."""
    cfg = load_motors_config()
    channel = f"wristctl-routes-{uuid.uuid4().hex}"  # handle() never touches the bus
    with can.Bus(interface="virtual", channel=channel) as a, \
            can.Bus(interface="virtual", channel=channel) as b:
        fast = MotorDriver(a, cfg, clock=lambda: 1.0)
        general = MotorDriver(b, cfg, clock=lambda: 1.0)
        general._odrive_routes = {}
        for m in msgs:
            assert fast.handle(m) == general.handle(m)
        assert fast.counters == general.counters
        assert fast.states(1.0) == general.states(1.0)


@pytest.mark.parametrize("data", [b"", b"\x01", bytes(range(8))])
def test_data_frame_is_the_constructors_message(data) -> None:
    """Every slot of can.Message gets the constructor's value (python-can may add
    slots: this names any the slot-by-slot fill leaves out)."""
    got = layout.data_frame(0x2C, data)
    want = can.Message(arbitration_id=0x2C, is_extended_id=False, dlc=len(data), data=data)
    slots = [s for s in can.Message.__slots__ if s != "__weakref__"]
    assert {s: getattr(got, s) for s in slots} == {s: getattr(want, s) for s in slots}
    assert got.equals(want) and type(got.data) is bytearray


@settings(max_examples=300, deadline=None)
@given(st.sampled_from([(0, 0x09), (1, 0x09), (0, 0x0A), (0, 0x14)]), st.binary(max_size=8),
       st.booleans(), st.booleans(), st.integers(0, 9))
def test_encoder_frame_parse_is_the_codecs(which, data, ext, rtr, dlc) -> None:
    """ODriveAxis' own-frame parse of Get_Encoder_Estimates gives the codec's values
    and refuses what it refuses (other nodes' and other commands' ids included)."""
    cfg = load_motors_config()
    spec = cfg.motors[0]
    other, cmd = which
    msg = can.Message(arbitration_id=((spec.node_id + other) << 5) | cmd, data=data,
                      is_extended_id=ext, is_remote_frame=rtr, dlc=dlc)
    axis = ODriveAxis(spec, lambda: 2.0, cfg)
    try:
        _, pos, vel = feedback.unpack_encoder_estimates(msg)
    except ValueError as exc:
        with pytest.raises(ValueError, match=re.escape(str(exc))):
            axis._on_encoder(msg)
        return
    axis._on_encoder(msg)
    s = axis.state
    assert struct.pack("<dd", s.position_turns, s.velocity_turns_s) == struct.pack(
        "<dd", pos, vel)
