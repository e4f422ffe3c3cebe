"""CAN frames of a recording, decoded by the project's own codecs.

:class:`FrameDecoder` knows the drives of ``motors.yaml`` and turns a frame (its id,
data and direction) into ``(motor, protocol, command, fields)`` with the pure decoders
of :mod:`wristctl.canbus.odrive` and :mod:`wristctl.canbus.mit`.  A frame no codec
claims, or one a decoder refuses, is reported as such (``decode_error``), never
dropped.
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Callable
from typing import Any

import can

from wristctl.canbus import mit
from wristctl.canbus.odrive import Command, commands, feedback, layout, sdo
from wristctl.config.motors import MotorsConfig, MotorSpec

# Host → drive data frames, by command.
_TO_DRIVE: dict[Command, Callable[[can.Message], Any]] = {
    Command.ESTOP: commands.decode_estop,
    Command.RX_SDO: sdo.decode_rx_sdo,
    Command.SET_AXIS_STATE: commands.decode_set_axis_state,
    Command.SET_CONTROLLER_MODE: commands.decode_set_controller_mode,
    Command.SET_INPUT_POS: commands.decode_set_input_pos,
    Command.SET_LIMITS: commands.decode_set_limits,
    Command.CLEAR_ERRORS: commands.decode_clear_errors,
    Command.REBOOT: commands.decode_reboot,
    **{c: commands.decode_float_command for c in commands.FLOAT_COMMANDS},
}
# Drive → host data frames, by command.
_FROM_DRIVE: dict[Command, Callable[[can.Message], Any]] = {
    Command.GET_VERSION: feedback.decode_version,
    Command.HEARTBEAT: feedback.decode_heartbeat,
    Command.GET_ERROR: feedback.decode_error_status,
    Command.TX_SDO: sdo.decode_tx_sdo,
    Command.ADDRESS: feedback.decode_address,
    Command.GET_ENCODER_ESTIMATES: feedback.decode_encoder_estimates,
    Command.GET_IQ: feedback.decode_iq,
    Command.GET_TEMPERATURE: feedback.decode_temperature,
    Command.GET_BUS_VOLTAGE_CURRENT: feedback.decode_bus_voltage_current,
    Command.GET_TORQUES: feedback.decode_torques,
    Command.GET_POWERS: feedback.decode_powers,
}


def _value(v: Any) -> Any:
    """A decoded field as JSON: enum members by name, flags and numbers as numbers."""
    if isinstance(v, enum.IntFlag):
        return int(v)
    if isinstance(v, enum.Enum):
        return v.name
    if isinstance(v, (bytes, bytearray)):
        return bytes(v).hex(" ")
    return v


def fields(decoded: Any) -> dict[str, Any]:
    """The fields of a codec's decoded dataclass as a JSON-ready dict."""
    return {f.name: _value(getattr(decoded, f.name)) for f in dataclasses.fields(decoded)}


@dataclasses.dataclass(frozen=True)
class Decoded:
    """What a frame is.

    Attributes
    ----------
    motor : str or None
        The motor of ``motors.yaml`` it belongs to (None: none of them).
    protocol : str or None
        ``"odrive"`` or ``"mit"``.
    command : str or None
        The frame's meaning (``"SET_INPUT_POS"``, ``"request HEARTBEAT"``, ``"reply"`` …).
    fields : dict
        Decoded values, units in the names (``position_rev``, ``iq_measured_A``).
    error : str or None
        Why the frame could not be decoded, if it could not.
    """

    motor: str | None
    protocol: str | None
    command: str | None
    fields: dict[str, Any]
    error: str | None = None


class FrameDecoder:
    """Decodes the frames of a bus whose drives ``motors`` describes.

    Parameters
    ----------
    motors : MotorsConfig
    """

    def __init__(self, motors: MotorsConfig) -> None:
        self._odrive: dict[int, MotorSpec] = {}
        self._mit_command: dict[int, MotorSpec] = {}
        self._mit_reply: dict[int, list[MotorSpec]] = {}
        for spec in motors.motors:
            if spec.protocol == "odrive":
                self._odrive[spec.node_id] = spec
            else:
                self._mit_command[spec.node_id] = spec
                self._mit_reply.setdefault(spec.host_id if spec.host_id is not None else -1,
                                           []).append(spec)

    def decode(self, arbitration_id: int, data: bytes, *, rx: bool, remote: bool = False,
               extended: bool = False, dlc: int | None = None) -> Decoded:
        """Decode one frame; ``rx`` is True for a frame the host received."""
        msg = can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=extended,
                          is_remote_frame=remote, dlc=len(data) if dlc is None else dlc)
        if extended:
            return Decoded(None, None, None, {}, "extended id: no wristctl drive uses one")
        if rx and arbitration_id in self._mit_reply and not remote:
            return self._mit_reply_frame(msg)
        if not rx and arbitration_id in self._mit_command and not remote:
            return self._mit_command_frame(self._mit_command[arbitration_id], msg)
        node, cmd_id = layout.split_arbitration_id(arbitration_id)
        spec = self._odrive.get(node)
        if spec is None:
            return Decoded(None, None, None, {},
                           f"id 0x{arbitration_id:03X} belongs to no drive of motors.yaml")
        try:
            cmd = Command(cmd_id)
        except ValueError:
            return Decoded(spec.name, "odrive", None, {},
                           f"unknown CANSimple command 0x{cmd_id:02X}")
        try:
            if not rx and commands.is_request(msg):
                _node, requested = commands.decode_request(msg)
                return Decoded(spec.name, "odrive", f"request {requested.name}", {})
            table = _FROM_DRIVE if rx else _TO_DRIVE
            decoder = table.get(cmd)
            if decoder is None:
                way = "from a drive" if rx else "from the host"
                return Decoded(spec.name, "odrive", cmd.name, {},
                               f"{cmd.name} is not a frame {way} this codec decodes")
            return Decoded(spec.name, "odrive", cmd.name, fields(decoder(msg)))
        except (ValueError, IndexError) as exc:  # a malformed payload: say what it was
            return Decoded(spec.name, "odrive", cmd.name, {}, str(exc))

    @staticmethod
    def _mit_command_frame(spec: MotorSpec, msg: can.Message) -> Decoded:
        ranges = spec.mit_model
        assert ranges is not None  # validated with the configuration
        special = mit.special_command(bytes(msg.data), ranges.reply_layout)
        if special is not None:
            return Decoded(spec.name, "mit", special.name, {})
        try:
            return Decoded(spec.name, "mit", "COMMAND", fields(mit.decode_command(msg, ranges)))
        except ValueError as exc:
            return Decoded(spec.name, "mit", "COMMAND", {}, str(exc))

    def _mit_reply_frame(self, msg: can.Message) -> Decoded:
        for spec in self._mit_reply[msg.arbitration_id]:
            ranges = spec.mit_model
            assert ranges is not None
            try:
                motor_id = mit.reply_motor_id(msg, ranges.reply_layout)
            except ValueError as exc:
                return Decoded(spec.name, "mit", "REPLY", {}, str(exc))
            want = (spec.node_id & mit.DAMIAO_REPLY_ID_MASK
                    if ranges.reply_layout is mit.ReplyLayout.DAMIAO else spec.node_id)
            if motor_id != want:
                continue
            try:
                return Decoded(spec.name, "mit", "REPLY", fields(mit.decode_reply(msg, ranges)))
            except ValueError as exc:
                return Decoded(spec.name, "mit", "REPLY", {}, str(exc))
        return Decoded(None, "mit", "REPLY", {},
                       f"reply on 0x{msg.arbitration_id:03X} from a motor id no MIT motor "
                       "of motors.yaml has")
