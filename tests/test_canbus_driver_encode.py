"""The per-cycle setpoint encode (one range check, a precompiled struct) gives the
DBC's bytes and refuses what the frame cannot carry; the adapters and the driver's
frame routes give the general paths' answers."""

from __future__ import annotations

import copy
import dataclasses
import math
import re
import struct
import uuid

import can
import cantools
import numpy as np
import pytest
import yaml
from hypothesis import example, given, settings
from hypothesis import strategies as st

from conftest import FakeClock
from wristctl.canbus.axes import ODriveAxis
from wristctl.canbus.driver import MotorDriver
from wristctl.canbus.odrive import Command, commands, feedback, layout
from wristctl.config import Where
from wristctl.config.motors import load_mit_models, load_motors_config, parse_motors_config
from wristctl.paths import default_config_file

INT16 = range(-(1 << 15), 1 << 15)
MOTORS_YAML = yaml.safe_load(default_config_file("motors.yaml").read_text())


@pytest.fixture(scope="module")
def set_input_pos_dbc() -> cantools.database.Message:
    db = cantools.database.load_file(str(default_config_file("odrive_cansimple.dbc")),
                                     database_format="dbc")
    return db.get_message_by_frame_id(layout.arbitration_id(1, Command.SET_INPUT_POS))


def fixed_raw(value: float) -> int | None:
    """The int16 x 0.001 field of ``value`` rounded to nearest, None when it cannot carry it."""
    scaled = value / layout.FF_SCALE
    if not math.isfinite(scaled) or round(scaled) not in INT16:
        return None
    return round(scaled)


anything = st.floats(allow_nan=True, allow_infinity=True)


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 63), st.one_of(anything, st.floats(-1e3, 1e3)),
       st.one_of(anything, st.floats(-40.0, 40.0)), st.one_of(anything, st.floats(-40.0, 40.0)))
@example(1, 0.0, 0.0, 1.797693134862316e305)  # finite, but past the float range once scaled
@example(1, 3.5e38, 0.0, 0.0)  # finite, but past float32
@example(1, 0.0, 32.7675, -32.7685)  # the int16 fields' edges, rounded
def test_set_input_pos_is_the_dbc_frame_or_refused(set_input_pos_dbc, node, pos, vel,
                                                   trq) -> None:
    """Valid (finite, position within float32, feed-forwards within int16 x 0.001 once
    rounded): cantools' bytes of the DBC message; otherwise a ValueError naming the field."""
    raw_vel, raw_trq = fixed_raw(vel), fixed_raw(trq)
    bad = [name for name, ok in (("position_rev", math.isfinite(pos)
                                  and abs(pos) <= layout.FLOAT32_MAX),
                                 ("velocity_ff_rev_s", raw_vel is not None),
                                 ("torque_ff_Nm", raw_trq is not None)) if not ok]
    if bad:
        with pytest.raises(ValueError, match=bad[0]):
            commands.encode_set_input_pos(node, pos, vel, trq)
        return
    msg = commands.encode_set_input_pos(node, pos, vel, trq)
    want = set_input_pos_dbc.encode({"Input_Pos": pos, "Vel_FF": raw_vel,
                                     "Torque_FF": raw_trq}, scaling=False, strict=True)
    assert bytes(msg.data) == want
    assert (msg.arbitration_id, msg.dlc, msg.is_extended_id, msg.is_remote_frame) == (
        layout.arbitration_id(node, Command.SET_INPUT_POS), 8, False, False)


@pytest.mark.parametrize("node", [-1, 64, 1.0, True])
def test_set_input_pos_checks_the_node_id(node) -> None:
    with pytest.raises((ValueError, TypeError)):
        commands.encode_set_input_pos(node, 0.0)


@settings(max_examples=300, deadline=None)
@given(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-0.5, 0.5),
       st.sampled_from([1, -1]), st.floats(-3.0, 3.0))
def test_adapter_setpoint_is_the_motor_spec_conversion(p, v, e, sign, offset) -> None:
    """The setpoint's inline joint-to-motor conversion is MotorSpec's, bit for bit, for
    either sign and any zero offset."""
    cfg = load_motors_config()
    for base in cfg.motors:
        spec = dataclasses.replace(base, sign=sign, zero_offset_turns=offset)
        axis = ODriveAxis(spec, FakeClock(0.0), cfg)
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
    axis = ODriveAxis(spec, FakeClock(0.0), cfg)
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


frames = st.builds(
    lambda aid, data, ext, rtr, err: can.Message(
        arbitration_id=aid, data=data, is_extended_id=ext, is_remote_frame=rtr,
        is_error_frame=err, dlc=len(data)),
    st.one_of(st.integers(0, 0x7FF), st.sampled_from(
        [(n << 5) | int(c) for n in range(8) for c in Command])),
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
        fast = MotorDriver(a, cfg, clock=FakeClock(1.0))
        general = MotorDriver(b, cfg, clock=FakeClock(1.0))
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
    axis = ODriveAxis(spec, FakeClock(2.0), cfg)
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


@settings(max_examples=300, deadline=None)
@given(st.floats(-1e4, 1e4, width=32), st.floats(-1e3, 1e3, width=32),
       st.sampled_from([1, -1]), st.floats(-5.0, 5.0))
def test_encoder_feedback_is_the_motor_spec_conversion(pos, vel, sign, offset) -> None:
    """An encoder estimate that reaches the state through MotorDriver.handle carries
    MotorSpec's joint position and velocity, the same floats (plain Python arithmetic
    in the same order), for either sign and any zero offset; the frame is counted once."""
    doc = copy.deepcopy(MOTORS_YAML)
    for m in doc["motors"]:
        m.update(sign=sign, zero_offset_turns=offset)
    cfg = parse_motors_config(doc, Where("motors.yaml"), load_mit_models())
    channel = f"wristctl-encoder-{uuid.uuid4().hex}"  # handle() never touches the bus
    with can.Bus(interface="virtual", channel=channel) as bus:
        drv = MotorDriver(bus, cfg, clock=FakeClock(1.0))
        for spec in cfg.motors:
            msg = feedback.encode_encoder_estimates(spec.node_id, pos, vel)
            assert drv.handle(msg) == spec.name
            s = drv.state(spec.name, 1.0)
            turns, turns_s = struct.unpack("<ff", bytes(msg.data))
            assert (s.position_turns, s.velocity_turns_s) == (turns, turns_s)
            want = (spec.joint_from_turns(turns), spec.joint_velocity_from_turns_s(turns_s))
            assert struct.pack("<dd", s.position, s.velocity) == struct.pack("<dd", *want)
            assert (s.frames, s.position_updates, s.t_position) == (1, 1, 1.0)
        # The tick's arrays hold the same values (Iq: none received yet).
        fb, fbv, iq = np.zeros(3), np.zeros(3), np.zeros(3)
        assert drv.feedback_into(fb, fbv, iq, 1.0) == ((), ())
        assert fb.tolist() == [drv.state(n).position for n in cfg.names]
        assert fbv.tolist() == [drv.state(n).velocity for n in cfg.names]
        assert np.isnan(iq).all()
