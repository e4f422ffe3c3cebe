"""The DBC description of the ODrive CANSimple frames (firmware 0.6).

``config/odrive_cansimple.dbc`` is :func:`render_dbc` applied to the node ids and
cyclic rates of the default ``config/motors.yaml``; a test keeps the two equal and
checks every signal against :mod:`wristctl.canbus.odrive` with cantools, and another
compares it message by message with ODrive's official DBC (as shipped by the
``odrive-can`` package).  It has every CANSimple message, the official value tables
(states, modes, error bits, procedure results, SDO opcodes, reboot actions) and a
``GenMsgCycleTime`` for each frame the drives send cyclically (from
``cyclic_rates_hz``).  DBC cannot describe RTR requests: a ``Get_*`` request is a
remote frame with the answer's id and DLC.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from wristctl.canbus.odrive import (
    AxisError,
    AxisState,
    Command,
    ControlMode,
    InputMode,
    ProcedureResult,
    RebootAction,
    SdoOpcode,
)
from wristctl.canbus.odrive.layout import CYCLIC_COMMANDS, DLC, arbitration_id

HOST = "Host"


@dataclass(frozen=True)
class Signal:
    """One DBC signal (little-endian, Intel byte order)."""

    name: str
    start: int
    length: int
    signed: bool = False
    is_float: bool = False
    scale: float = 1.0
    unit: str = ""
    choices: tuple[tuple[int, str], ...] = ()
    multiplexer: bool = False


def _enum_choices(enum: type) -> tuple[tuple[int, str], ...]:
    return tuple((int(m), m.name) for m in enum)


# NONE, then every error bit (iterating an IntFlag yields the single-bit members).
_ERRORS = ((0, "NONE"), *((int(m), str(m.name)) for m in AxisError))


def _f32(name: str, start: int, unit: str) -> Signal:
    return Signal(name, start, 32, signed=True, is_float=True, unit=unit)


def _u8(name: str, start: int) -> Signal:
    return Signal(name, start, 8)


# (command, sent by the drive?, signals) in id order.
FRAMES: tuple[tuple[Command, bool, tuple[Signal, ...]], ...] = (
    (Command.GET_VERSION, True, (
        _u8("Protocol_Version", 0), _u8("Hw_Version_Major", 8), _u8("Hw_Version_Minor", 16),
        _u8("Hw_Version_Variant", 24), _u8("Fw_Version_Major", 32),
        _u8("Fw_Version_Minor", 40), _u8("Fw_Version_Revision", 48),
        _u8("Fw_Version_Unreleased", 56),
    )),
    (Command.HEARTBEAT, True, (
        Signal("Axis_Error", 0, 32, choices=_ERRORS),
        Signal("Axis_State", 32, 8, choices=_enum_choices(AxisState)),
        Signal("Procedure_Result", 40, 8, choices=_enum_choices(ProcedureResult)),
        Signal("Trajectory_Done_Flag", 48, 1),
    )),
    (Command.ESTOP, False, ()),
    (Command.GET_ERROR, True, (
        Signal("Active_Errors", 0, 32, choices=_ERRORS),
        Signal("Disarm_Reason", 32, 32, choices=_ERRORS),
    )),
    (Command.RX_SDO, False, (
        Signal("Opcode", 0, 8, choices=_enum_choices(SdoOpcode)),
        Signal("Endpoint_ID", 8, 16, multiplexer=True),
        Signal("Reserved", 24, 8),
        Signal("Value", 32, 32),
    )),
    (Command.TX_SDO, True, (
        Signal("Reserved0", 0, 8),
        Signal("Endpoint_ID", 8, 16, multiplexer=True),
        Signal("Reserved1", 24, 8),
        Signal("Value", 32, 32),
    )),
    (Command.ADDRESS, False, (
        Signal("Node_ID", 0, 8),
        Signal("Serial_Number", 8, 48),
    )),
    (Command.SET_AXIS_STATE, False, (
        Signal("Axis_Requested_State", 0, 32, choices=_enum_choices(AxisState)),
    )),
    (Command.GET_ENCODER_ESTIMATES, True, (
        _f32("Pos_Estimate", 0, "rev"),
        _f32("Vel_Estimate", 32, "rev/s"),
    )),
    (Command.SET_CONTROLLER_MODE, False, (
        Signal("Control_Mode", 0, 32, choices=_enum_choices(ControlMode)),
        Signal("Input_Mode", 32, 32, choices=_enum_choices(InputMode)),
    )),
    (Command.SET_INPUT_POS, False, (
        _f32("Input_Pos", 0, "rev"),
        Signal("Vel_FF", 32, 16, signed=True, scale=0.001, unit="rev/s"),
        Signal("Torque_FF", 48, 16, signed=True, scale=0.001, unit="Nm"),
    )),
    (Command.SET_INPUT_VEL, False, (
        _f32("Input_Vel", 0, "rev/s"),
        _f32("Input_Torque_FF", 32, "Nm"),
    )),
    (Command.SET_INPUT_TORQUE, False, (_f32("Input_Torque", 0, "Nm"),)),
    (Command.SET_LIMITS, False, (
        _f32("Velocity_Limit", 0, "rev/s"),
        _f32("Current_Limit", 32, "A"),
    )),
    (Command.SET_TRAJ_VEL_LIMIT, False, (_f32("Traj_Vel_Limit", 0, "rev/s"),)),
    (Command.SET_TRAJ_ACCEL_LIMITS, False, (
        _f32("Traj_Accel_Limit", 0, "rev/s^2"),
        _f32("Traj_Decel_Limit", 32, "rev/s^2"),
    )),
    (Command.SET_TRAJ_INERTIA, False, (_f32("Traj_Inertia", 0, "Nm/(rev/s^2)"),)),
    (Command.GET_IQ, True, (
        _f32("Iq_Setpoint", 0, "A"),
        _f32("Iq_Measured", 32, "A"),
    )),
    (Command.GET_TEMPERATURE, True, (
        _f32("FET_Temperature", 0, "deg C"),
        _f32("Motor_Temperature", 32, "deg C"),
    )),
    (Command.REBOOT, False, (
        Signal("Action", 0, 8, choices=tuple((int(m), m.name.lower()) for m in RebootAction)),
    )),
    (Command.GET_BUS_VOLTAGE_CURRENT, True, (
        _f32("Bus_Voltage", 0, "V"),
        _f32("Bus_Current", 32, "A"),
    )),
    (Command.CLEAR_ERRORS, False, (
        Signal("Identify", 0, 8),
    )),
    (Command.SET_ABSOLUTE_POSITION, False, (_f32("Position", 0, "rev"),)),
    (Command.SET_POS_GAIN, False, (_f32("Pos_Gain", 0, "(rev/s) / rev"),)),
    (Command.SET_VEL_GAINS, False, (
        _f32("Vel_Gain", 0, "Nm / (rev/s)"),
        _f32("Vel_Integrator_Gain", 32, "Nm / rev"),
    )),
    (Command.GET_TORQUES, True, (
        _f32("Torque_Target", 0, "Nm"),
        _f32("Torque_Estimate", 32, "Nm"),
    )),
    (Command.GET_POWERS, True, (
        _f32("Electrical_Power", 0, "W"),
        _f32("Mechanical_Power", 32, "W"),
    )),
    (Command.ENTER_DFU_MODE, False, ()),
)


# Message names of the official DBC that the capitalisation rule does not give.
_OFFICIAL_NAMES = {Command.RX_SDO: "RxSdo", Command.TX_SDO: "TxSdo",
                   Command.ENTER_DFU_MODE: "Enter_DFU_Mode"}


def message_name(motor: str, cmd: Command) -> str:
    """DBC message name, e.g. ``M1_Set_Input_Pos`` (the official DBC's, after the prefix)."""
    name = _OFFICIAL_NAMES.get(cmd) or "_".join(w.capitalize() for w in cmd.name.split("_"))
    return f"{motor}_{name}"


def _fmt(x: float) -> str:
    return f"{x:.12g}"


def render_dbc(nodes: Mapping[str, int],
               cycle_times_ms: Mapping[str, Mapping[Command, int]] | None = None) -> str:
    """Return the DBC text for the motors ``nodes`` (name → ODrive node id).

    Parameters
    ----------
    nodes : mapping str -> int
        Motor names (DBC node names) and their node ids, e.g. ``{"M1": 1}``.
    cycle_times_ms : mapping str -> (mapping Command -> int), optional
        Per motor, the period [ms] of each frame it sends cyclically
        (``GenMsgCycleTime``); see :func:`cycle_times_from_rates`.
    """
    cycles = cycle_times_ms or {}
    lines = [
        'VERSION "wristctl ODrive CANSimple (firmware 0.6)"',
        "",
        "NS_ :",
        "\tCM_",
        "\tBA_DEF_",
        "\tBA_",
        "\tVAL_",
        "\tBA_DEF_DEF_",
        "\tSIG_VALTYPE_",
        "",
        "BS_:",
        "",
        "BU_: " + " ".join([HOST, *nodes]),
        "",
    ]
    comments: list[str] = [
        f'CM_ BU_ {HOST} "The wristctl host (wristctl.canbus.driver).";',
    ]
    floats: list[str] = []
    values: list[str] = []
    attributes: list[str] = []
    for motor, node in nodes.items():
        comments.append(f'CM_ BU_ {motor} "ODrive node {node}; ids {node} << 5 | cmd.";')
        for cmd, from_drive, signals in FRAMES:
            fid = arbitration_id(node, cmd)
            sender, receiver = (motor, HOST) if from_drive else (HOST, motor)
            lines.append(f"BO_ {fid} {message_name(motor, cmd)}: {DLC[cmd]} {sender}")
            for s in signals:
                sign = "-" if s.signed else "+"
                mux = " M" if s.multiplexer else ""
                lines.append(
                    f" SG_ {s.name}{mux} : {s.start}|{s.length}@1{sign} ({_fmt(s.scale)},0) "
                    f'[0|0] "{s.unit}" {receiver}'
                )
                if s.is_float:
                    floats.append(f"SIG_VALTYPE_ {fid} {s.name} : 1;")
                if s.choices:
                    pairs = " ".join(f'{v} "{n}"' for v, n in s.choices)
                    values.append(f"VAL_ {fid} {s.name} {pairs} ;")
            period = cycles.get(motor, {}).get(cmd)
            if period is not None:
                attributes.append(f'BA_ "GenMsgCycleTime" BO_ {fid} {period};')
            lines.append("")
    head = ['BA_DEF_ BO_  "GenMsgCycleTime" INT 0 65535;', 'BA_DEF_DEF_  "GenMsgCycleTime" 0;']
    return "\n".join([*lines, *comments, "", *head, *attributes, "", *floats, "", *values, ""])


def cycle_times_from_rates(rates_hz: Mapping[str, float]) -> dict[Command, int]:
    """``GenMsgCycleTime`` [ms] of each cyclic frame with a rate > 0 (``cyclic_rates_hz``
    of motors.yaml: ``heartbeat``, ``encoder_estimates`` …)."""
    return {CYCLIC_COMMANDS[k]: round(1000.0 / r) for k, r in rates_hz.items() if r > 0.0}
