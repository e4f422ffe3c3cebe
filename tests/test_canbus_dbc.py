"""The DBC file against the codec, both ways, every signal (cantools)."""

from __future__ import annotations

import struct
from types import SimpleNamespace

import can
import cantools
import pytest

from wristctl.canbus import dbc, odrive
from wristctl.canbus.odrive import (
    AxisError,
    AxisState,
    Command,
    ControlMode,
    InputMode,
    commands,
    feedback,
    layout,
    sdo,
)
from wristctl.config.motors import load_motors_config
from wristctl.paths import default_config_file

CONFIG = load_motors_config()
NODES = {m.name: m.node_id for m in CONFIG.motors}
DBC_PATH = default_config_file("odrive_cansimple.dbc")


@pytest.fixture(scope="module")
def db() -> cantools.database.Database:
    return cantools.database.load_file(str(DBC_PATH), database_format="dbc")


CYCLES = {m.name: dbc.cycle_times_from_rates(m.cyclic_rates_hz) for m in CONFIG.motors}


def test_committed_file_is_the_rendering_for_the_default_motors():
    assert DBC_PATH.read_text(encoding="utf-8") == dbc.render_dbc(NODES, CYCLES)


def test_every_frame_of_every_motor_is_described(db):
    ids = {m.frame_id for m in db.messages}
    for node in NODES.values():
        for cmd, _from_drive, _signals in dbc.FRAMES:
            assert layout.arbitration_id(node, cmd) in ids
            m = db.get_message_by_frame_id(layout.arbitration_id(node, cmd))
            assert m.length == layout.DLC[cmd]
            assert not m.is_extended_frame


# (command, codec encoder args, expected signal values) for node-agnostic cases.
CASES = [
    (Command.HEARTBEAT,
     lambda n: feedback.encode_heartbeat(n, AxisError.DRV_FAULT | AxisError.ESTOP_REQUESTED,
                                       AxisState.CLOSED_LOOP_CONTROL, 13, True),
     {"Axis_Error": 0x2000020, "Axis_State": 8, "Procedure_Result": 13,
      "Trajectory_Done_Flag": 1}),
    (Command.ESTOP, commands.encode_estop, {}),
    (Command.GET_ERROR, lambda n: feedback.encode_error_status(n, 0x40000000, 0x1000000),
     {"Active_Errors": 0x40000000, "Disarm_Reason": 0x1000000}),
    (Command.SET_AXIS_STATE, lambda n: commands.encode_set_axis_state(n, AxisState.IDLE),
     {"Axis_Requested_State": 1}),
    (Command.GET_ENCODER_ESTIMATES, lambda n: feedback.encode_encoder_estimates(n, -3.25, 7.5),
     {"Pos_Estimate": -3.25, "Vel_Estimate": 7.5}),
    (Command.SET_CONTROLLER_MODE,
     lambda n: commands.encode_set_controller_mode(n, ControlMode.POSITION_CONTROL,
                                                 InputMode.TRAP_TRAJ),
     {"Control_Mode": 3, "Input_Mode": 5}),
    (Command.SET_INPUT_POS, lambda n: commands.encode_set_input_pos(n, 12.5, -1.234, 0.75),
     {"Input_Pos": 12.5, "Vel_FF": -1.234, "Torque_FF": 0.75}),
    (Command.SET_LIMITS, lambda n: commands.encode_set_limits(n, 20.0, 8.5),
     {"Velocity_Limit": 20.0, "Current_Limit": 8.5}),
    (Command.GET_IQ, lambda n: feedback.encode_iq(n, 2.5, -0.125),
     {"Iq_Setpoint": 2.5, "Iq_Measured": -0.125}),
    (Command.CLEAR_ERRORS, lambda n: commands.encode_clear_errors(n, True), {"Identify": 1}),
    (Command.GET_TORQUES, lambda n: feedback.encode_torques(n, -0.5, 0.375),
     {"Torque_Target": -0.5, "Torque_Estimate": 0.375}),
]

_F1 = struct.unpack("<I", struct.pack("<f", 1.5))[0]  # the Value bytes of float 1.5
_FLOAT_PAIRS = [  # (command, encoder, (signal a, value a), (signal b, value b) or None)
    (Command.SET_INPUT_VEL, commands.encode_set_input_vel, ("Input_Vel", 2.5),
     ("Input_Torque_FF", -0.25)),
    (Command.SET_INPUT_TORQUE, commands.encode_set_input_torque, ("Input_Torque", 0.125), None),
    (Command.SET_TRAJ_VEL_LIMIT, commands.encode_set_traj_vel_limit, ("Traj_Vel_Limit", 4.0),
     None),
    (Command.SET_TRAJ_ACCEL_LIMITS, commands.encode_set_traj_accel_limits,
     ("Traj_Accel_Limit", 10.0), ("Traj_Decel_Limit", 7.5)),
    (Command.SET_TRAJ_INERTIA, commands.encode_set_traj_inertia, ("Traj_Inertia", 0.0078125), None),
    (Command.SET_ABSOLUTE_POSITION, commands.encode_set_absolute_position, ("Position", -2.75),
     None),
    (Command.SET_POS_GAIN, commands.encode_set_pos_gain, ("Pos_Gain", 20.0), None),
    (Command.SET_VEL_GAINS, commands.encode_set_vel_gains, ("Vel_Gain", 0.15625),
     ("Vel_Integrator_Gain", 0.3125)),
]
for _cmd, _enc, _a, _b in _FLOAT_PAIRS:
    _args = (_a[1],) if _b is None else (_a[1], _b[1])
    CASES.append((_cmd, lambda n, e=_enc, a=_args: e(n, *a),
                  dict([_a] if _b is None else [_a, _b])))
CASES += [
    (Command.GET_VERSION, lambda n: feedback.encode_version(n, (4, 4, 58), (0, 6, 10), 1),
     {"Protocol_Version": 2, "Hw_Version_Major": 4, "Hw_Version_Minor": 4,
      "Hw_Version_Variant": 58, "Fw_Version_Major": 0, "Fw_Version_Minor": 6,
      "Fw_Version_Revision": 10, "Fw_Version_Unreleased": 1}),
    (Command.RX_SDO, lambda n: sdo.encode_rx_sdo(n, odrive.SdoOpcode.WRITE, 0x1234,
                                                    struct.pack("<f", 1.5)),
     {"Opcode": 1, "Endpoint_ID": 0x1234, "Reserved": 0, "Value": _F1}),
    (Command.TX_SDO, lambda n: sdo.encode_tx_sdo(n, 0x0102, struct.pack("<f", 1.5)),
     {"Reserved0": 0, "Endpoint_ID": 0x0102, "Reserved1": 0, "Value": _F1}),
    (Command.ADDRESS, lambda n: feedback.encode_address(n, 0x57C700000001),
     lambda n: {"Node_ID": n, "Serial_Number": 0x57C700000001}),
    (Command.GET_TEMPERATURE, lambda n: feedback.encode_temperature(n, 31.5, 40.25),
     {"FET_Temperature": 31.5, "Motor_Temperature": 40.25}),
    (Command.REBOOT, lambda n: commands.encode_reboot(n, odrive.RebootAction.SAVE_CONFIGURATION),
     {"Action": 1}),
    (Command.GET_BUS_VOLTAGE_CURRENT, lambda n: feedback.encode_bus_voltage_current(n, 24.0, 1.5),
     {"Bus_Voltage": 24.0, "Bus_Current": 1.5}),
    (Command.GET_POWERS, lambda n: feedback.encode_powers(n, 12.5, -3.0),
     {"Electrical_Power": 12.5, "Mechanical_Power": -3.0}),
    (Command.ENTER_DFU_MODE, lambda n: can.Message(
        arbitration_id=layout.arbitration_id(n, Command.ENTER_DFU_MODE), is_extended_id=False,
        dlc=0, data=b""), {}),
]


def _float_fields(a: str, b: str | None):
    return lambda v: {a: v.a} if b is None else {a: v.a, b: v.b}


DECODERS = {
    Command.HEARTBEAT: (feedback.decode_heartbeat, lambda v: {
        "Axis_Error": int(v.axis_error), "Axis_State": int(v.axis_state),
        "Procedure_Result": int(v.procedure_result),
        "Trajectory_Done_Flag": int(v.trajectory_done)}),
    Command.ESTOP: (commands.decode_estop, lambda v: {}),
    Command.GET_ERROR: (feedback.decode_error_status, lambda v: {
        "Active_Errors": int(v.active_errors), "Disarm_Reason": int(v.disarm_reason)}),
    Command.SET_AXIS_STATE: (commands.decode_set_axis_state,
                             lambda v: {"Axis_Requested_State": int(v.state)}),
    Command.GET_ENCODER_ESTIMATES: (feedback.decode_encoder_estimates, lambda v: {
        "Pos_Estimate": v.position_rev, "Vel_Estimate": v.velocity_rev_s}),
    Command.SET_CONTROLLER_MODE: (commands.decode_set_controller_mode, lambda v: {
        "Control_Mode": int(v.control_mode), "Input_Mode": int(v.input_mode)}),
    Command.SET_INPUT_POS: (commands.decode_set_input_pos, lambda v: {
        "Input_Pos": v.position_rev, "Vel_FF": v.velocity_ff_rev_s,
        "Torque_FF": v.torque_ff_Nm}),
    Command.SET_LIMITS: (commands.decode_set_limits, lambda v: {
        "Velocity_Limit": v.velocity_limit_rev_s, "Current_Limit": v.current_limit_A}),
    Command.GET_IQ: (feedback.decode_iq, lambda v: {
        "Iq_Setpoint": v.iq_setpoint_A, "Iq_Measured": v.iq_measured_A}),
    Command.CLEAR_ERRORS: (commands.decode_clear_errors, lambda v: {"Identify": int(v.identify)}),
    Command.GET_TORQUES: (feedback.decode_torques, lambda v: {
        "Torque_Target": v.torque_target_Nm, "Torque_Estimate": v.torque_estimate_Nm}),
    Command.GET_VERSION: (feedback.decode_version, lambda v: {
        "Protocol_Version": v.protocol_version, "Hw_Version_Major": v.hw_version[0],
        "Hw_Version_Minor": v.hw_version[1], "Hw_Version_Variant": v.hw_version[2],
        "Fw_Version_Major": v.fw_version[0], "Fw_Version_Minor": v.fw_version[1],
        "Fw_Version_Revision": v.fw_version[2], "Fw_Version_Unreleased": v.fw_unreleased}),
    Command.RX_SDO: (sdo.decode_rx_sdo, lambda v: {
        "Opcode": int(v.opcode), "Endpoint_ID": v.endpoint_id, "Reserved": 0,
        "Value": struct.unpack("<I", v.value)[0]}),
    Command.TX_SDO: (sdo.decode_tx_sdo, lambda v: {
        "Reserved0": int(v.status), "Endpoint_ID": v.endpoint_id, "Reserved1": 0,
        "Value": struct.unpack("<I", v.value)[0]}),
    Command.ADDRESS: (feedback.decode_address, lambda v: {
        "Node_ID": v.node_id, "Serial_Number": v.serial_number}),
    Command.GET_TEMPERATURE: (feedback.decode_temperature, lambda v: {
        "FET_Temperature": v.fet_temperature_C, "Motor_Temperature": v.motor_temperature_C}),
    Command.REBOOT: (commands.decode_reboot, lambda v: {"Action": int(v.action)}),
    Command.GET_BUS_VOLTAGE_CURRENT: (feedback.decode_bus_voltage_current, lambda v: {
        "Bus_Voltage": v.bus_voltage_V, "Bus_Current": v.bus_current_A}),
    Command.GET_POWERS: (feedback.decode_powers, lambda v: {
        "Electrical_Power": v.electrical_power_W, "Mechanical_Power": v.mechanical_power_W}),
    Command.ENTER_DFU_MODE: (lambda m: SimpleNamespace(
        node_id=layout.split_arbitration_id(m.arbitration_id)[0]), lambda v: {}),
}
for _cmd, _enc, _a, _b in _FLOAT_PAIRS:
    DECODERS[_cmd] = (commands.decode_float_command,
                      _float_fields(_a[0], None if _b is None else _b[0]))


def test_cases_cover_every_dbc_frame():
    assert {c for c, _, _ in CASES} == {c for c, _, _ in dbc.FRAMES} == set(DECODERS)


@pytest.mark.parametrize(("cmd", "encode", "expected"), CASES, ids=[c.name for c, _, _ in CASES])
@pytest.mark.parametrize("node", sorted(NODES.values()))
def test_codec_encodes_and_cantools_decodes(db, cmd, encode, expected, node):
    expected = expected(node) if callable(expected) else expected
    msg = encode(node)
    m = db.get_message_by_frame_id(msg.arbitration_id)
    assert m.length == msg.dlc
    decoded = m.decode(bytes(msg.data), decode_choices=False, scaling=True)
    assert set(decoded) == set(expected)
    for name, value in expected.items():
        assert decoded[name] == pytest.approx(value, abs=1e-9), name


@pytest.mark.parametrize(("cmd", "encode", "expected"), CASES, ids=[c.name for c, _, _ in CASES])
@pytest.mark.parametrize("node", sorted(NODES.values()))
def test_cantools_encodes_and_codec_decodes(db, cmd, encode, expected, node):
    expected = expected(node) if callable(expected) else expected
    m = db.get_message_by_frame_id(layout.arbitration_id(node, cmd))
    data = m.encode(expected, scaling=True, padding=False, strict=True)
    msg = can.Message(arbitration_id=m.frame_id, data=data, dlc=m.length, is_extended_id=False)
    decoder, fields = DECODERS[cmd]
    value = decoder(msg)
    assert value.node_id == node
    got = fields(value)
    assert set(got) == set(expected)
    for name, want in expected.items():
        assert got[name] == pytest.approx(want, abs=1e-9), name
    # Both encoders agree on every byte, too.
    assert data == bytes(encode(node).data)
