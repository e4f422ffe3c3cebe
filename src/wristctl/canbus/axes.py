"""One adapter per protocol: the frames a drive speaks and how its feedback reads.

:class:`~wristctl.canbus.driver.MotorDriver` holds one adapter per configured motor
and asks it, never the protocol name, what to send: the enable sequence, disable,
e-stop, clear-errors, feedback requests and the setpoint of every cycle.  The
adapter also parses the drive's frames into its state record (:class:`MotorState`,
with what only that protocol reports in :class:`ODriveState` / :class:`MitState`) and
judges its own enable.  :class:`ODriveAxis` speaks CANSimple (firmware 0.6),
:class:`MitAxis` the MIT mini-cheetah protocol (CubeMars AK, DAMIAO DM-J).

The adapters hold no bus: they return frames (:mod:`~wristctl.canbus.odrive` and
:mod:`~wristctl.canbus.mit` build them, purely) and the driver sends them.
"""

from __future__ import annotations

import math
import struct
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import can

from wristctl.canbus import mit, odrive
from wristctl.canbus.busload import FrameSpec
from wristctl.canbus.odrive import AxisError, AxisState, Command, commands, feedback, layout, sdo
from wristctl.errors import DriveFault

if TYPE_CHECKING:
    from wristctl.clock import Clock
    from wristctl.config.motors import MotorsConfig, MotorSpec

TWO_PI = 2.0 * math.pi

# The first heartbeat after a request may have left the drive before the request
# arrived; only later ones are evidence.
HEARTBEATS_BEFORE_VERDICT = 2


@dataclass(slots=True)
class MotorState:
    """One motor's feedback: what every protocol reports.

    The driver keeps one per motor and updates it in place as frames arrive; every
    one it hands out (:meth:`~wristctl.canbus.driver.MotorDriver.state`,
    :meth:`~wristctl.canbus.driver.MotorDriver.states`) is a snapshot copy.  Each
    protocol's adapter keeps a subclass with what only its drives report:
    :class:`ODriveState`, :class:`MitState`.

    Joint quantities are in joint units (rad or m, see
    :meth:`~wristctl.config.motors.MotorSpec.joint_from_turns`); ``*_turns`` and
    ``*_Nm`` are motor-side.  ``t_*`` are the driver clock's time of the last frame
    of each kind [s] (None: never received).

    Attributes
    ----------
    name, protocol : str
    position, velocity : float or None
        Joint position and velocity.
    position_turns, velocity_turns_s : float or None
        Motor position [turns] and velocity [rev/s] as received (MIT: converted from rad).
    torque_estimate_Nm : float or None
        Motor torque [N·m] (MIT: the reply's torque).
    effort : float or None
        ``torque_estimate_Nm`` at the joint [N·m at the capstan or N on the nut].
    frames : int
        Frames from this motor the driver parsed.
    position_updates : int
        Position feedback frames received.
    stale : bool
        No position feedback yet, or the newest is older than ``feedback_timeout_s``.
    """

    name: str
    protocol: str
    position: float | None = None
    velocity: float | None = None
    position_turns: float | None = None
    velocity_turns_s: float | None = None
    torque_estimate_Nm: float | None = None
    effort: float | None = None
    frames: int = 0
    position_updates: int = 0
    t_position: float | None = None
    t_torques: float | None = None
    stale: bool = True

    @property
    def faulted(self) -> bool:
        """The drive reports an error (each protocol's subclass says how)."""
        return False

    @property
    def error_text(self) -> str:
        """Decoded errors (each protocol's subclass decodes its own)."""
        return "no error"


@dataclass(slots=True)
class ODriveState(MotorState):
    """An ODrive's feedback: :class:`MotorState` and what CANSimple adds.

    Attributes
    ----------
    axis_state : AxisState or int or None
        Heartbeat state.
    axis_error : AxisError
        Heartbeat error bits.
    procedure_result : ProcedureResult or int or None
    trajectory_done : bool or None
    active_errors, disarm_reason : AxisError or None
        From the last Get_Error answer.
    iq_setpoint_A, iq_measured_A : float or None
        From Get_Iq.
    torque_target_Nm : float or None
        From Get_Torques.
    heartbeats : int
        Heartbeats received.
    hw_version, fw_version : tuple of 3 int or None
        From the last Get_Version answer (product line, version, variant; major,
        minor, revision).
    """

    axis_state: AxisState | int | None = None
    axis_error: AxisError = AxisError.NONE
    procedure_result: odrive.ProcedureResult | int | None = None
    trajectory_done: bool | None = None
    active_errors: AxisError | None = None
    disarm_reason: AxisError | None = None
    iq_setpoint_A: float | None = None
    iq_measured_A: float | None = None
    torque_target_Nm: float | None = None
    heartbeats: int = 0
    t_heartbeat: float | None = None
    t_iq: float | None = None
    t_error: float | None = None
    hw_version: tuple[int, int, int] | None = None
    fw_version: tuple[int, int, int] | None = None
    versions: int = 0

    @property
    def faulted(self) -> bool:
        """The heartbeat reports error bits."""
        return bool(self.axis_error)

    @property
    def error_text(self) -> str:
        """Heartbeat bits, Get_Error's active errors and disarm reason, decoded."""
        parts = [odrive.describe_errors(int(self.axis_error))]
        if self.active_errors is not None and self.active_errors != self.axis_error:
            parts.append(f"active: {odrive.describe_errors(int(self.active_errors))}")
        if self.disarm_reason:
            parts.append(f"disarm reason: {odrive.describe_errors(int(self.disarm_reason))}")
        return "; ".join(parts)


@dataclass(slots=True)
class MitState(MotorState):
    """An MIT motor's feedback: :class:`MotorState` and what its replies add.

    Attributes
    ----------
    mit_status : DamiaoStatus or int or None
        DAMIAO status nibble.
    mit_error : CubeMarsError or int or None
        CubeMars error code (None until an 8-byte reply arrives; older firmware sends none).
    temperature_C : float or None
        CubeMars driver temperature [°C] (7- and 8-byte replies).
    mos_temperature_C, rotor_temperature_C : float or None
        DAMIAO temperatures [°C].
    """

    mit_status: mit.DamiaoStatus | int | None = None
    mit_error: mit.CubeMarsError | int | None = None
    temperature_C: float | None = None
    mos_temperature_C: float | None = None
    rotor_temperature_C: float | None = None

    @property
    def faulted(self) -> bool:
        """A DAMIAO fault status or a CubeMars error code."""
        return self.mit_status in mit.DAMIAO_FAULTS or bool(self.mit_error)

    @property
    def error_text(self) -> str:
        """The DAMIAO status or the CubeMars error code, with the temperatures the reply
        carries, e.g. ``"error 1: over temperature (driver 92 °C)"``."""
        temps = []
        if self.temperature_C is not None:
            temps.append(f"driver {self.temperature_C:g} °C")
        if self.mos_temperature_C is not None:
            temps.append(f"MOS {self.mos_temperature_C:g} °C")
        if self.rotor_temperature_C is not None:
            temps.append(f"rotor {self.rotor_temperature_C:g} °C")
        suffix = f" ({', '.join(temps)})" if temps else ""
        if self.mit_status is not None:  # DAMIAO
            if self.mit_status not in mit.DAMIAO_FAULTS:
                return "no error" + suffix
            return mit.describe_damiao_status(int(self.mit_status)) + suffix
        if self.mit_error is not None:  # CubeMars, 8-byte reply
            return mit.describe_cubemars_error(int(self.mit_error)) + suffix
        if self.position_updates == 0:
            return "no status"
        return "no error code (a 6- or 7-byte reply: older firmware)" + suffix


def where(spec: MotorSpec) -> str:
    """``"M1 (odrive id 1)"``: how messages name a motor."""
    return f"{spec.name} ({spec.protocol} id {spec.node_id})"


def state_name(state: AxisState | int | None) -> str:
    """An ODrive axis state by name (``"unknown (no heartbeat)"`` before the first)."""
    if state is None:
        return "unknown (no heartbeat)"
    return getattr(state, "name", str(state))


# TxSdo answers kept per endpoint (a read-back needs the last few).
_SDO_REPLIES_KEPT = 16
_unpack_two_floats = struct.Struct("<ff").unpack

Setpoint = tuple[can.Message, tuple[str, ...], tuple[str, ...]]
"""A setpoint frame, the MIT fields clamped and the fields nudged (empty for ODrive)."""


class AxisAdapter:
    """A motor on the bus, seen through its protocol (one subclass per protocol).

    Parameters
    ----------
    spec : MotorSpec
    clock : Clock
        Stamps the feedback (:meth:`Clock.now`).
    """

    protocol = ""

    def __init__(self, spec: MotorSpec, clock: Clock) -> None:
        self.spec = spec
        self.state = self._new_state(spec)
        self.where = where(spec)
        self.setpoint_what = f"setpoint to {self.where}"
        self._now = clock.now
        self.enable_mark: int | None = None  # feedback count at the enable request
        self.disable_mark: int | None = None  # feedback count at the disable request
        # The setpoint's limits, read once (spec is frozen).
        self._pmin, self._pmax = spec.position_min, spec.position_max
        self._vlim = spec.velocity_limit
        # MotorSpec's joint <-> motor coefficients, read once: the setpoint and the
        # feedback apply them in MotorSpec's operation order (the same floats).
        self._sign, self._zero = spec.sign, spec.zero_offset_turns
        self._tpj = spec.turns_per_joint_unit
        self._turns_per_joint = spec.sign * spec.turns_per_joint_unit
        self._turn_radians = TWO_PI * spec.turns_per_joint_unit

    @staticmethod
    def _new_state(spec: MotorSpec) -> MotorState:
        """The protocol's state record, empty."""
        return MotorState(spec.name, spec.protocol)

    # -- the bus budget, known before a bus opens
    @staticmethod
    def cycle_frames(spec: MotorSpec) -> list[FrameSpec]:
        """Frames per control cycle (the setpoint, and a reply where one answers it)."""
        raise NotImplementedError

    @staticmethod
    def background_frames(spec: MotorSpec) -> list[tuple[float, FrameSpec]]:
        """Frames the drive sends on its own, ``(rate_hz, frame)``."""
        return []

    # -- frames
    def enable_frames(self) -> list[tuple[can.Message, str]]:
        """The enable sequence, with what each frame is; marks the request."""
        raise NotImplementedError


    def disable_frame(self) -> can.Message:
        """IDLE (ODrive) or exit motor mode (MIT); marks the request."""
        raise NotImplementedError

    def disabled_confirmed(self) -> bool:
        """Whether feedback since the disable request (or e-stop) shows the drive
        disarmed: an ODrive heartbeat reading IDLE, an MIT reply to the exit frame
        (DAMIAO: with status DISABLED or a fault)."""
        raise NotImplementedError

    def estop_frame(self) -> can.Message:
        """The protocol's emergency stop; marks the request as :meth:`disable_frame`."""
        raise NotImplementedError

    def request_frames(self, cmds: Iterable[Command]) -> list[tuple[can.Message, str]]:
        """RTR feedback requests (only ODrive answers them)."""
        return []

    def setpoint(self, p: float, v: float, e: float) -> Setpoint:
        """One cycle's setpoint frame, validated once.

        Parameters
        ----------
        p, v, e : float
            Joint position [rad or m], velocity [rad/s or m/s] and effort [N·m at
            the capstan or N on the nut], finite.

        Raises
        ------
        ValueError
            Outside the motor's position or velocity limit, or overflowing a field.
        """
        if not self._pmin <= p <= self._pmax:
            spec, u = self.spec, self.spec.joint_unit
            raise ValueError(
                f"position of {spec.name} = {p} {u} is outside its limits "
                f"[{spec.position_min}, {spec.position_max}] {u}"
            )
        if abs(v) > self._vlim:
            spec, u = self.spec, self.spec.joint_unit
            raise ValueError(
                f"velocity of {spec.name} = {v} {u}/s exceeds its limit "
                f"±{spec.velocity_limit} {u}/s"
            )
        # MotorSpec.turns_from_joint, turns_s_from_joint_velocity and torque_from_effort
        # inline (their operations in their order), then the protocol's checked encode.
        k = self._turns_per_joint
        return self._encode(k * p + self._zero, k * v, self._sign * e / self._turn_radians)

    def _encode(self, turns: float, turns_s: float, torque_Nm: float) -> Setpoint:
        raise NotImplementedError

    # -- enable verdict
    def feedback_count(self) -> int:
        """Frames that show the drive is alive (heartbeats or replies)."""
        raise NotImplementedError

    def feedback_since_mark(self) -> int:
        """Feedback frames since the enable request."""
        return self.feedback_count() - (self.enable_mark or 0)

    def enabled(self) -> bool:
        """Whether the feedback since the enable request confirms it.

        Raises
        ------
        DriveFault
            The drive reports errors after the request.
        """
        raise NotImplementedError

    def pending_text(self) -> str:
        """Why the drive is not (yet) enabled, for the timeout's message."""
        return f"{self.where} in state {state_name(None)}, {self.state.error_text}"

    # -- feedback
    def _set_position(self, turns: float, turns_s: float) -> MotorState:
        """Keep a position feedback: motor ``turns`` and ``turns_s`` [rev/s] (floats) and
        their joint values, as MotorSpec.joint_from_turns and
        joint_velocity_from_turns_s compute them (inline: two calls per frame)."""
        s = self.state
        s.position_turns = turns
        s.velocity_turns_s = turns_s
        sign, tpj = self._sign, self._tpj
        s.position = sign * (turns - self._zero) / tpj
        s.velocity = sign * turns_s / tpj
        s.position_updates += 1
        s.t_position = self._now()
        return s


class ODriveAxis(AxisAdapter):
    """An ODrive on CANSimple.

    Parameters
    ----------
    spec : MotorSpec
    clock : Clock
    config : MotorsConfig
        The controller and input modes sent at enable.

    Attributes
    ----------
    Notes
    -----
    TxSdo answers are counted per endpoint id and the last few kept
    (:meth:`sdo_count`, :meth:`sdo_reply`): what the watchdog's read-back judges.
    """

    protocol = "odrive"

    def __init__(self, spec: MotorSpec, clock: Clock, config: MotorsConfig) -> None:
        super().__init__(spec, clock)
        self._config = config
        self._setpoint_id = layout.arbitration_id(spec.node_id, Command.SET_INPUT_POS)
        self._encoder_id = layout.arbitration_id(spec.node_id, Command.GET_ENCODER_ESTIMATES)
        self._sdo_replies: dict[int, deque[tuple[int, bytes]]] = {}
        self._sdo_counts: dict[int, int] = {}
        self._idle_since_mark = False
        self._handlers = {
            Command.HEARTBEAT: self._on_heartbeat,
            Command.GET_ENCODER_ESTIMATES: self._on_encoder,
            Command.GET_ERROR: self._on_error,
            Command.GET_IQ: self._on_iq,
            Command.GET_TORQUES: self._on_torques,
            Command.GET_VERSION: self._on_version,
            Command.TX_SDO: self._on_tx_sdo,
        }

    state: ODriveState

    @staticmethod
    def _new_state(spec: MotorSpec) -> ODriveState:
        return ODriveState(spec.name, spec.protocol)

    @staticmethod
    def cycle_frames(spec: MotorSpec) -> list[FrameSpec]:
        return [FrameSpec(layout.DLC[Command.SET_INPUT_POS])]

    def pending_text(self) -> str:
        s = self.state
        return f"{self.where} in state {state_name(s.axis_state)}, {s.error_text}"

    @staticmethod
    def background_frames(spec: MotorSpec) -> list[tuple[float, FrameSpec]]:
        return [(rate, FrameSpec(layout.DLC[layout.CYCLIC_COMMANDS[kind]]))
                for kind, rate in spec.cyclic_rates_hz.items() if rate > 0.0]

    def enable_frames(self) -> list[tuple[can.Message, str]]:
        spec, cfg = self.spec, self._config
        self.enable_mark = self.state.heartbeats
        self.disable_mark = None
        frames = [
            (commands.encode_clear_errors(spec.node_id), "Clear_Errors"),
            (commands.encode_set_controller_mode(spec.node_id, cfg.control_mode, cfg.input_mode),
             "Set_Controller_Mode"),
        ]
        if spec.current_limit_A is not None:
            vel = abs(spec.turns_s_from_joint_velocity(spec.velocity_limit))
            frames.append((commands.encode_set_limits(spec.node_id, vel, spec.current_limit_A),
                           "Set_Limits"))
        frames.append((commands.encode_set_axis_state(spec.node_id, AxisState.CLOSED_LOOP_CONTROL),
                       "Set_Axis_State"))
        return frames


    def disable_frame(self) -> can.Message:
        self._mark_disable()
        return commands.encode_set_axis_state(self.spec.node_id, AxisState.IDLE)

    def estop_frame(self) -> can.Message:
        self._mark_disable()
        return commands.encode_estop(self.spec.node_id)

    def _mark_disable(self) -> None:
        if self.disable_mark is None:
            self.disable_mark = self.state.heartbeats
            self._idle_since_mark = False

    def disabled_confirmed(self) -> bool:
        return self.disable_mark is not None and self._idle_since_mark

    def version_request(self) -> can.Message:
        """The RTR Get_Version request."""
        return commands.encode_request(self.spec.node_id, Command.GET_VERSION)

    def request_frames(self, cmds: Iterable[Command]) -> list[tuple[can.Message, str]]:
        return [(commands.encode_request(self.spec.node_id, cmd), f"{cmd.name} request")
                for cmd in cmds]

    def _encode(self, turns: float, turns_s: float, torque_Nm: float) -> Setpoint:
        return (commands.set_input_pos_frame(self._setpoint_id, turns, turns_s, torque_Nm),
                (), ())

    def feedback_count(self) -> int:
        return self.state.heartbeats

    def enabled(self) -> bool:
        s = self.state
        seen = s.heartbeats - (self.enable_mark or 0)
        if seen >= HEARTBEATS_BEFORE_VERDICT and s.axis_error:
            raise DriveFault(f"{self.where} did not enter closed loop: {s.error_text}")
        return seen >= 1 and s.axis_state == AxisState.CLOSED_LOOP_CONTROL and not s.axis_error

    def handles(self, cmd: Command) -> bool:
        """Whether this driver parses ``cmd`` (a drive → host frame)."""
        return cmd in self._handlers

    def on_frame(self, cmd: Command, msg: can.Message) -> None:
        """Parse one of the drive's frames (:meth:`parser` of ``cmd``).

        Raises
        ------
        ValueError
            The codec rejected the frame (DLC, content).
        """
        self._handlers[cmd](msg)

    def parser(self, cmd: Command) -> Callable[[can.Message], None]:
        """The parser of ``cmd`` (a drive → host frame this axis :meth:`handles`): it
        updates the state and counts the frame, or raises ValueError as :meth:`on_frame`
        (the driver resolves it once per arbitration id)."""
        return self._handlers[cmd]

    def _on_heartbeat(self, msg: can.Message) -> None:
        hb = feedback.decode_heartbeat(msg)
        s = self.state
        s.axis_state = hb.axis_state
        s.axis_error = hb.axis_error
        s.procedure_result = hb.procedure_result
        s.trajectory_done = hb.trajectory_done
        s.heartbeats += 1
        s.t_heartbeat = self._now()
        s.frames += 1
        if self.disable_mark is not None and hb.axis_state == AxisState.IDLE:
            self._idle_since_mark = True

    def _on_version(self, msg: can.Message) -> None:
        v = feedback.decode_version(msg)
        s = self.state
        s.hw_version, s.fw_version = v.hw_version, v.fw_version
        s.versions += 1
        s.frames += 1

    def _on_tx_sdo(self, msg: can.Message) -> None:
        answer = sdo.decode_tx_sdo(msg)
        eid = answer.endpoint_id
        replies = self._sdo_replies.get(eid)
        if replies is None:
            replies = self._sdo_replies[eid] = deque(maxlen=_SDO_REPLIES_KEPT)
        replies.append((int(answer.status), answer.value))
        self._sdo_counts[eid] = self._sdo_counts.get(eid, 0) + 1
        self.state.frames += 1

    def sdo_count(self, endpoint_id: int) -> int:
        """TxSdo answers received for ``endpoint_id`` so far."""
        return self._sdo_counts.get(endpoint_id, 0)

    def sdo_reply(self, endpoint_id: int, k: int) -> tuple[int, bytes] | None:
        """The ``k``-th (from 0) TxSdo answer for ``endpoint_id``: (status byte, 4 value
        bytes); None if not received yet or no longer kept."""
        n = self._sdo_counts.get(endpoint_id, 0)
        replies = self._sdo_replies.get(endpoint_id)
        if replies is None or not n - len(replies) <= k < n:
            return None
        return replies[k - (n - len(replies))]

    def _on_encoder(self, msg: can.Message) -> None:
        data = msg.data
        if (msg.arbitration_id == self._encoder_id and msg.dlc == 8 and len(data) == 8
                and not msg.is_extended_id and not msg.is_remote_frame):
            # What unpack_encoder_estimates checks, for this node's own frame.
            pos, vel = _unpack_two_floats(data)
        else:
            _, pos, vel = feedback.unpack_encoder_estimates(msg)
        self._set_position(pos, vel).frames += 1

    def _on_error(self, msg: can.Message) -> None:
        err = feedback.decode_error_status(msg)
        s = self.state
        s.active_errors = err.active_errors
        s.disarm_reason = err.disarm_reason
        s.t_error = self._now()
        s.frames += 1

    def _on_iq(self, msg: can.Message) -> None:
        _, sp, meas = feedback.unpack_iq(msg)
        s = self.state
        s.iq_setpoint_A = sp
        s.iq_measured_A = meas
        s.t_iq = self._now()
        s.frames += 1

    def _on_torques(self, msg: can.Message) -> None:
        tq = feedback.decode_torques(msg)
        s = self.state
        s.torque_target_Nm = tq.torque_target_Nm
        s.torque_estimate_Nm = tq.torque_estimate_Nm
        s.effort = self.spec.effort_from_torque(tq.torque_estimate_Nm)
        s.t_torques = self._now()
        s.frames += 1


class MitAxis(AxisAdapter):
    """An MIT-protocol motor (CubeMars AK or DAMIAO DM-J, by its model's reply layout)."""

    protocol = "mit"

    def __init__(self, spec: MotorSpec, clock: Clock) -> None:
        super().__init__(spec, clock)
        model = spec.mit_model
        assert model is not None and spec.kp_Nm_per_rad is not None
        assert spec.kd_Nm_s_per_rad is not None
        self._kp, self._kd = spec.kp_Nm_per_rad, spec.kd_Nm_s_per_rad
        self.model = model
        self.damiao = model.reply_layout is mit.ReplyLayout.DAMIAO
        # The id a reply carries: DAMIAO sends only the low nibble back.
        self.reply_id = spec.node_id & mit.DAMIAO_REPLY_ID_MASK if self.damiao else spec.node_id

    state: MitState

    @staticmethod
    def _new_state(spec: MotorSpec) -> MitState:
        return MitState(spec.name, spec.protocol)

    @staticmethod
    def cycle_frames(spec: MotorSpec) -> list[FrameSpec]:
        return [FrameSpec(mit.COMMAND_DLC), FrameSpec(mit.REPLY_DLC_MAX)]  # command, reply

    def enable_frames(self) -> list[tuple[can.Message, str]]:
        node = self.spec.node_id
        self.enable_mark = self.state.position_updates
        self.disable_mark = None
        frames = [(mit.encode_clear_error(node), "clear error")] if self.damiao else []
        frames.append((mit.encode_enter(node), "enter motor mode"))
        return frames


    def disable_frame(self) -> can.Message:
        if self.disable_mark is None:
            self.disable_mark = self.state.position_updates
        return mit.encode_exit(self.spec.node_id)

    def estop_frame(self) -> can.Message:
        return self.disable_frame()

    def disabled_confirmed(self) -> bool:
        s = self.state
        if self.disable_mark is None or s.position_updates <= self.disable_mark:
            return False
        return not self.damiao or s.mit_status != mit.DamiaoStatus.ENABLED

    def _encode(self, turns: float, turns_s: float, torque_Nm: float) -> Setpoint:
        spec = self.spec
        enc = mit.encode_command(spec.node_id, self.model, turns * TWO_PI, turns_s * TWO_PI,
                                 self._kp, self._kd,
                                 torque_Nm)
        return enc.message, enc.clamped, enc.nudged

    def feedback_count(self) -> int:
        return self.state.position_updates

    def enabled(self) -> bool:
        s = self.state
        seen = s.position_updates - (self.enable_mark or 0)
        if seen >= 1 and s.faulted:
            raise DriveFault(f"{self.where} did not enable: {s.error_text}")
        return seen >= 1 and s.mit_status in (None, mit.DamiaoStatus.ENABLED)

    def on_reply(self, msg: can.Message) -> bool:
        """Parse a reply if it is this motor's; False when it carries another id.

        Raises
        ------
        ValueError
            The reply is malformed (DLC, layout).
        """
        if mit.reply_motor_id(msg, self.model.reply_layout) != self.reply_id:
            return False
        reply = mit.decode_reply(msg, self.model)
        s = self._set_position(reply.position_rad / TWO_PI, reply.velocity_rad_s / TWO_PI)
        s.torque_estimate_Nm = reply.torque_Nm
        s.effort = self.spec.effort_from_torque(reply.torque_Nm)
        s.mit_status = reply.status
        s.mit_error = reply.error
        s.temperature_C = reply.temperature_C
        s.mos_temperature_C = reply.mos_temperature_C
        s.rotor_temperature_C = reply.rotor_temperature_C
        s.t_torques = self._now()
        s.frames += 1
        return True


def adapter_class(spec: MotorSpec) -> type[AxisAdapter]:
    """The adapter of ``spec.protocol``."""
    return ODriveAxis if spec.protocol == "odrive" else MitAxis
