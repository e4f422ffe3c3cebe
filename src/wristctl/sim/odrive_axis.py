"""A virtual ODrive axis speaking CANSimple (firmware 0.6), without I/O.

:class:`VirtualODriveAxis` is a state machine plus a motor model.  It never touches a
bus: :meth:`~VirtualODriveAxis.handle` takes one received frame and returns the frames
the drive answers with; :meth:`~VirtualODriveAxis.advance` integrates the motor to a
time and returns the cyclic frames that fell due on the way, each stamped with its
due time.  :class:`~wristctl.sim.wrist.VirtualWrist` moves the frames.

What it models (drive units: turns [rev], rev/s, N·m at the motor, A):

* **States.** IDLE ↔ CLOSED_LOOP_CONTROL through Set_Axis_State; the calibration
  states (FULL_CALIBRATION_SEQUENCE, MOTOR_CALIBRATION, ENCODER_INDEX_SEARCH,
  ENCODER_OFFSET_CALIBRATION) run for ``calibration_time_s`` and return to IDLE.
  Closed loop is refused while an error is active, and refused with BAD_CONFIG for a
  control or input mode the model does not implement (it implements position
  control with PASSTHROUGH, POS_FILTER or TRAP_TRAJ input, velocity control with
  PASSTHROUGH or VEL_RAMP, torque control with PASSTHROUGH or TORQUE_RAMP), so that
  a host relying on another mode fails loudly instead of moving wrongly; the same
  modes set in closed loop fault the axis with BAD_CONFIG.  On entering closed loop
  (or position control from another mode) the input position is set to the current
  estimate, as the firmware does, so the axis does not jump.
* **Errors.** An error sets bits in ``active_errors`` and ``disarm_reason`` and
  disarms to IDLE with procedure result DISARMED; the heartbeat's Axis_Error is
  ``active_errors | disarm_reason`` (0.6 docs); Clear_Errors clears both.  Estop
  raises ESTOP_REQUESTED.
* **Watchdog.** Off at power-on, as the firmware ships (``enable_watchdog`` and
  ``watchdog_timeout_s`` of the model); a client enables it over SDO
  (``axis0.config.watchdog_timeout``, ``axis0.config.enable_watchdog``).  Enabled, in
  closed loop, every command or request addressed to the axis feeds it (the firmware
  feeds it in its CAN command handler; a drive's own frames echoed back do not);
  ``watchdog_timeout`` without one raises
  WATCHDOG_TIMER_EXPIRED and disarms.
* **Configuration.** Gains (Set_Pos_Gain, Set_Vel_Gains), limits (Set_Limits), the
  TRAP_TRAJ limits (Set_Traj_Vel_Limit, Set_Traj_Accel_Limits, Set_Traj_Inertia) and
  the SDO-writable endpoints act at once; a reboot restores the saved configuration
  (Reboot with SAVE_CONFIGURATION saves first, ERASE_CONFIGURATION restores the
  model's defaults).  Values a drive could not use (negative or non-finite gains and
  limits) are dropped and counted as malformed.
* **Feed-forwards.** In position control Set_Input_Vel and Set_Input_Torque set the
  firmware's ``input_vel`` and ``input_torque``, which the cascade adds as velocity
  and torque feed-forwards (Set_Input_Pos sets all three).
* **Set_Absolute_Position** makes the position estimate read the given value; the
  setpoints move with it, so the rotor does not move.
* **Requests.** Every Get_* message (Get_Version, Heartbeat, Get_Error,
  Get_Encoder_Estimates, Get_Iq, Get_Temperature, Get_Bus_Voltage_Current,
  Get_Torques, Get_Powers) is answered on an RTR frame and on a data frame with no
  payload, as the firmware does.  Address requests on the node id or on the
  broadcast id 0x3F answer with the node id and serial number (discovery); an
  Address data frame carrying this drive's serial number gives it a new node id.
* **SDO.** RxSdo reads and writes the endpoints of ``config/odrive_endpoints.json``
  (:mod:`wristctl.canbus.odrive.endpoints`) and calls its functions (``save_configuration``
  saves the configuration as Reboot with SAVE_CONFIGURATION does, without the
  reboot; ``get_adc_voltage(gpio)`` reads 0 V: nothing is wired to the virtual
  board's GPIOs).  A read, and a call with return values, is answered with TxSdo.
  What else answers follows the firmware version the model reports
  (``firmware_version``): 0.6.11 and later confirm every write and call with a
  TxSdo (the value as stored, or the return values), 0.6.10 and earlier stay
  silent.  An unknown endpoint, a write to a read-only one or a value the drive
  cannot use is answered with a TxSdo whose Reserved0 byte names the problem
  (:class:`~wristctl.canbus.odrive.SdoStatus`) and counted in
  :attr:`AxisCounters.sdo_errors`.
* **Plant faults.** :meth:`VirtualODriveAxis.raise_error` is also how the virtual
  wrist reports a mechanism it cannot solve (a setpoint beyond its range): the axis
  disarms with the error bits in its heartbeat while it keeps serving.
* **Power and heat.** Bus current from ``(τ·ω + 1.5·R·Iq²) / V_bus``, Get_Powers the
  electrical and mechanical power, Get_Temperature a first-order heating of motor
  and inverter by the copper loss.
* **Motor.** The firmware's cascade: ``v_cmd = pos_gain·(input_pos − pos) + vel_ff``
  clamped to the velocity limit (velocity control: ``v_cmd`` is the velocity
  setpoint, ramped at ``vel_ramp_rate`` in VEL_RAMP), ``τ = vel_gain·(v_cmd − vel) + ∫
  + τ_ff`` clamped to ``Kt·current_limit`` (the integrator stops while saturated and
  is held within ``±vel_integrator_limit``; torque control: ``τ`` is the torque
  setpoint, ramped at ``torque_ramp_rate`` in TORQUE_RAMP, and reduced as the firmware
  does so that the speed stays within the velocity limit), and the rotor
  ``J·dω/dt = τ − τ_load − b·ω``.  The current loop is taken as ideal
  (Iq_measured = Iq_setpoint = τ/Kt).  Disarmed, the rotor decelerates under Coulomb
  friction and static friction then holds it: the statics plant has no dynamics
  with which the tendons could backdrive it (an assumption).
* **Frames.** Like the firmware, a command shorter than its layout reads the
  missing bytes as zero (the ODrive examples send a 4-byte Set_Axis_State and an
  empty Clear_Errors); RTR requests are answered whatever their DLC.  Frames the
  model does not implement (Enter_DFU_Mode) are counted in :class:`AxisCounters`;
  no frame, however malformed, raises out of :meth:`~VirtualODriveAxis.handle`.
* **Silence.** With ``silent`` set the axis sends nothing (cyclic or answers).
* **Reboot.** Silent for ``boot_time_s``, then IDLE with errors cleared, modes and
  limits back to their defaults; an ``incremental`` encoder then reads 0 at the
  current rotor position, an ``absolute`` one keeps reading it.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

import can

from wristctl.canbus.odrive import (
    AxisError,
    AxisState,
    Command,
    ControlMode,
    InputMode,
    ProcedureResult,
    RebootAction,
    SdoOpcode,
    SdoStatus,
    commands,
    feedback,
    layout,
    sdo,
)
from wristctl.canbus.odrive.endpoints import Endpoint, EndpointTable, virtual_endpoints
from wristctl.config.motors import CYCLIC_MESSAGES, MotorSpec
from wristctl.sim.config import ODriveModelSpec

_CALIBRATION_STATES = frozenset({
    AxisState.FULL_CALIBRATION_SEQUENCE,
    AxisState.MOTOR_CALIBRATION,
    AxisState.ENCODER_INDEX_SEARCH,
    AxisState.ENCODER_OFFSET_CALIBRATION,
})
# Input modes the model implements, per control mode.
_SUPPORTED_MODES: dict[ControlMode, frozenset[InputMode]] = {
    ControlMode.POSITION_CONTROL: frozenset({InputMode.PASSTHROUGH, InputMode.POS_FILTER,
                                             InputMode.TRAP_TRAJ}),
    ControlMode.VELOCITY_CONTROL: frozenset({InputMode.PASSTHROUGH, InputMode.VEL_RAMP}),
    ControlMode.TORQUE_CONTROL: frozenset({InputMode.PASSTHROUGH, InputMode.TORQUE_RAMP}),
}
# The firmware's defaults of what the host's frames do not set (ODrive 0.6
# controller config): ramp rates [rev/s², N·m/s] and the integrator limit [N·m].
_VEL_RAMP_RATE_DEFAULT = 1.0
_TORQUE_RAMP_RATE_DEFAULT = 0.01
_VEL_INTEGRATOR_LIMIT_DEFAULT = math.inf
# The first firmware that confirms SDO writes with a TxSdo.
_CONFIRMS_WRITES_FROM = (0, 6, 11)
# Two times closer than this are the same instant [s] (float rounding of k / rate).
_TIME_EPS = 1e-9
# Command of each command id (a dict look-up instead of the enum's constructor).
_COMMANDS = {int(c): c for c in Command}
# Members the stepping compares against at every sub-step and frame (looking an enum
# member up on its class costs as much as a dozen float operations on Python 3.11).
_CLOSED_LOOP = AxisState.CLOSED_LOOP_CONTROL
_POSITION_CONTROL = ControlMode.POSITION_CONTROL
_PASSTHROUGH = InputMode.PASSTHROUGH
_TRAP_TRAJ = InputMode.TRAP_TRAJ
_SET_INPUT_POS = Command.SET_INPUT_POS
_HEARTBEAT = Command.HEARTBEAT
_GET_ENCODER_ESTIMATES = Command.GET_ENCODER_ESTIMATES
_GET_IQ = Command.GET_IQ
# Heating steps queued before they are applied anyway (bounds the queue's memory).
_HEAT_QUEUE_MAX = 1024
# Pos filter bandwidth of the firmware's POS_FILTER input mode [rad/s] (its default).
_POS_FILTER_BANDWIDTH = 2.0 * math.pi * 2.0

# The frames of every cycle, coded here instead of through the codec's general entry
# points (its argument checks, a dataclass per decoded frame and can.Message's keyword
# constructor cost more than the rest of a frame's handling).  tests/test_sim_axis.py
# checks them against commands.decode_set_input_pos / encode_encoder_estimates / encode_iq.
_SET_INPUT_POS_ID = int(Command.SET_INPUT_POS)
_FF_SCALE = layout.FF_SCALE
_FLOAT32_MAX = layout.FLOAT32_MAX
_unpack_input_pos = struct.Struct("<fhh").unpack_from
_pack_two_floats = struct.Struct("<ff").pack


def two_float_frame(node_id: int, cmd: Command, a: float, b: float,
                    encode: Callable[[int, float, float], can.Message]) -> can.Message:
    """A drive's two-float32 frame (Get_Encoder_Estimates, Get_Iq …), built slot by slot.

    The same frame as ``encode(node_id, a, b)``, the codec's encoder of ``cmd``; a value
    the codec refuses (not finite, beyond float32) goes through ``encode``, so it raises
    the codec's error.

    Parameters
    ----------
    node_id : int
        Node id, 0..63 (the drive's, already validated).
    cmd : Command
        A drive-to-host command whose payload is two float32.
    a, b : float
        The two fields, in the command's units (rev and rev/s, A …).
    encode : callable
        The codec's encoder of ``cmd`` (``feedback.encode_encoder_estimates`` …).

    Returns
    -------
    can.Message
        Timestamp 0; the caller stamps it.
    """
    if not (-_FLOAT32_MAX <= a <= _FLOAT32_MAX and -_FLOAT32_MAX <= b <= _FLOAT32_MAX):
        return encode(node_id, a, b)
    return layout.data_frame((node_id << layout.CMD_ID_BITS) | cmd, _pack_two_floats(a, b))


@dataclass
class AxisCounters:
    """What a virtual axis received and did not act on.

    Attributes
    ----------
    received : int
        Frames addressed to this node.
    malformed : int
        Frames the codec rejected (wrong DLC, unknown command id, bad RTR).
    unsupported : int
        Well-formed commands the model does not implement (e.g. Set_Input_Vel).
    rtr_answered : int
        Requests answered (RTR or empty data frames).
    sdo_errors : int
        SDO accesses answered with an error status.
    watchdog_trips : int
    reboots : int
    """

    received: int = 0
    malformed: int = 0
    unsupported: int = 0
    rtr_answered: int = 0
    sdo_errors: int = 0
    watchdog_trips: int = 0
    reboots: int = 0


@dataclass
class _Config:
    """The drive's configuration: what a reboot restores from the saved copy."""

    control_mode: ControlMode | int
    input_mode: InputMode | int
    pos_gain: float
    vel_gain: float
    vel_integrator_gain: float
    velocity_limit: float
    current_limit: float
    traj_vel_limit: float
    traj_accel_limit: float
    traj_decel_limit: float
    traj_inertia: float
    enable_watchdog: bool
    watchdog_timeout: float
    vel_integrator_limit: float = _VEL_INTEGRATOR_LIMIT_DEFAULT
    vel_ramp_rate: float = _VEL_RAMP_RATE_DEFAULT
    torque_ramp_rate: float = _TORQUE_RAMP_RATE_DEFAULT

    @classmethod
    def defaults(cls, m: ODriveModelSpec) -> _Config:
        return cls(ControlMode.POSITION_CONTROL, InputMode.PASSTHROUGH,
                   m.position_bandwidth_rad_s, m.vel_gain, m.vel_integrator_gain,
                   m.velocity_limit_rev_s, m.current_limit_A, m.trap_traj_velocity_rev_s,
                   m.trap_traj_acceleration_rev_s2, m.trap_traj_acceleration_rev_s2, 0.0,
                   m.enable_watchdog, m.watchdog_timeout_s)


@dataclass
class _Loop:
    """Controller state that a reboot resets."""

    input_pos: float = 0.0
    input_vel: float = 0.0
    input_torque: float = 0.0
    pos_setpoint: float = 0.0  # after the input filter / trajectory
    vel_setpoint: float = 0.0
    torque_setpoint: float = 0.0  # the feed-forward the trajectory adds (inertia · accel)
    integrator: float = 0.0


@dataclass
class _Timers:
    """Cyclic messages: the k-th is due at ``start + k / rate`` (no accumulated drift)."""

    start: float
    rates: dict[str, float]
    count: dict[str, int] = field(default_factory=dict)

    _earliest: float | None = None

    def due(self, kind: str) -> float:
        return self.start + self.count[kind] / self.rates[kind]

    def earliest(self) -> float:
        """The next due time of any timer (cached: the scheduler asks many times per
        frame, the counts change only when a frame is sent)."""
        if self._earliest is None:
            start, count = self.start, self.count
            e = math.inf  # = min(due(k) for k in rates), with due written out
            for k, rate in self.rates.items():
                d = start + count[k] / rate
                if d < e:
                    e = d
            self._earliest = e
        return self._earliest

    def advanced(self) -> None:
        """Forget the cached :meth:`earliest` after a count changed."""
        self._earliest = None


class VirtualODriveAxis:
    """One emulated ODrive axis on CANSimple.

    Parameters
    ----------
    spec : MotorSpec
        The drive as configured (node id, cyclic rates; ``protocol == "odrive"``).
    model : ODriveModelSpec
        Motor and firmware model parameters.
    t0 : float
        Power-on time [s]; cyclic messages start here.
    position_turns : float
        Rotor position at power-on [rev] (what the encoder reads then).

    endpoints : EndpointTable, optional
        The SDO endpoints served (the built-in ``config/odrive_endpoints.json`` when
        None).

    Attributes
    ----------
    position_turns : float
        True rotor position [rev] (the plant uses it; the encoder may read it offset).
    velocity_turns_s : float
    load_torque_Nm : float
        Torque the tendons put on the rotor, as the torque the motor must supply to
        hold them [N·m]; set by the plant.
    motor_temperature_C, fet_temperature_C : float
        Motor and inverter temperature [°C].  The heating of each integration step is
        queued (its duration and the torque at its start) and applied, in order, when
        a temperature is read or the queue is long: the same arithmetic, paid only
        when a Get_Temperature or a reader asks.
    """

    def __init__(self, spec: MotorSpec, model: ODriveModelSpec, t0: float = 0.0,
                 position_turns: float = 0.0, endpoints: EndpointTable | None = None) -> None:
        if spec.protocol != "odrive":
            raise ValueError(f"{spec.name} uses protocol {spec.protocol!r}, not 'odrive'")
        self.spec = spec
        self.node_id = spec.node_id
        self.model = model
        self.serial_number = model.serial_number_base + spec.node_id
        self.endpoints = virtual_endpoints() if endpoints is None else endpoints
        self.confirms_writes = tuple(model.firmware_version) >= _CONFIRMS_WRITES_FROM
        self.counters = AxisCounters()
        self._saved = _Config.defaults(model)
        self._motor_temperature_C = self._fet_temperature_C = model.ambient_temperature_C
        # Heating not applied yet: (step duration [s], torque at its start [N·m]) pairs.
        self._heat_queue: list[tuple[float, float]] = []
        self.position_turns = float(position_turns)
        self.velocity_turns_s = 0.0
        self.load_torque_Nm = 0.0
        self.torque_Nm = 0.0
        self.encoder_offset_turns = 0.0
        self.silent = False
        self._heat_k: dict[float, float] = {}  # heating factor of a step [s] (cached exp)
        self._t = float(t0)
        self._power_on(self._t)

    # ----------------------------------------------------------------- lifecycle
    def _power_on(self, t: float) -> None:
        self.state: AxisState = AxisState.IDLE
        self.active_errors = AxisError.NONE
        self.disarm_reason = AxisError.NONE
        self.procedure_result: ProcedureResult = ProcedureResult.SUCCESS
        self.trajectory_done = True
        self.config = dataclasses.replace(self._saved)
        self.loop = _Loop()
        self.loop.input_pos = self.loop.pos_setpoint = self.position_estimate
        self._last_feed = t
        self._procedure_end: float | None = None
        self._booting_until: float | None = None
        self.torque_Nm = 0.0
        rates = self.spec.cyclic_rates_hz
        active = {k: float(rates[k]) for k in CYCLIC_MESSAGES if rates.get(k, 0.0) > 0.0}
        self._timers = _Timers(t, active, dict.fromkeys(active, 0))

    def reboot(self, t: float) -> None:
        """Reboot at ``t`` [s]: silent for ``boot_time_s``, then IDLE, errors cleared.

        An ``incremental`` encoder reads 0 after the reboot at the current rotor
        position; an ``absolute`` one keeps its reading.
        """
        self.advance(t)
        self.counters.reboots += 1
        self.state = AxisState.UNDEFINED
        self.torque_Nm = 0.0
        self._booting_until = t + self.model.boot_time_s

    def _finish_boot(self, t: float) -> None:
        if self.model.encoder == "incremental":
            self.encoder_offset_turns = self.position_turns
        self._power_on(t)

    @property
    def motor_temperature_C(self) -> float:
        """Motor temperature [°C] (first-order heating by the copper loss)."""
        if self._heat_queue:
            self._apply_heat()
        return self._motor_temperature_C

    @motor_temperature_C.setter
    def motor_temperature_C(self, value: float) -> None:
        self._apply_heat()
        self._motor_temperature_C = value

    @property
    def fet_temperature_C(self) -> float:
        """Inverter (FET) temperature [°C]."""
        if self._heat_queue:
            self._apply_heat()
        return self._fet_temperature_C

    @fet_temperature_C.setter
    def fet_temperature_C(self, value: float) -> None:
        self._apply_heat()
        self._fet_temperature_C = value

    @property
    def booting(self) -> bool:
        """True while the drive reboots (it neither listens nor talks)."""
        return self._booting_until is not None

    @property
    def position_estimate(self) -> float:
        """Pos_Estimate as the encoder reports it [rev]."""
        return self.position_turns - self.encoder_offset_turns

    @property
    def axis_error(self) -> AxisError:
        """Axis_Error of the heartbeat: ``active_errors | disarm_reason``."""
        return AxisError(self.active_errors | self.disarm_reason)

    @property
    def torque_limit_Nm(self) -> float:
        """Torque the current limit allows [N·m]."""
        return self.model.torque_constant_Nm_per_A * self.config.current_limit

    @property
    def iq_A(self) -> float:
        """Quadrature current [A] (the current loop is ideal: τ / Kt)."""
        return self.torque_Nm / self.model.torque_constant_Nm_per_A

    @property
    def mechanical_power_W(self) -> float:
        """τ·ω at the rotor [W]."""
        return self.torque_Nm * 2.0 * math.pi * self.velocity_turns_s

    @property
    def copper_loss_W(self) -> float:
        """1.5·R·Iq² [W]."""
        return 1.5 * self.model.phase_resistance_ohm * self.iq_A ** 2

    @property
    def electrical_power_W(self) -> float:
        """Power drawn from the DC bus [W]: mechanical plus copper loss."""
        return self.mechanical_power_W + self.copper_loss_W

    @property
    def watchdog_active(self) -> bool:
        """The watchdog is enabled with a timeout > 0 and the axis is in closed loop."""
        c = self.config
        return (c.enable_watchdog and c.watchdog_timeout > 0.0
                and self.state is _CLOSED_LOOP)

    def raise_error(self, bits: AxisError | int, t: float) -> None:
        """Set error ``bits`` at ``t`` [s] and disarm, as the firmware does on a fault."""
        self.advance(t)
        self._fault(AxisError(int(bits)))

    def _fault(self, bits: AxisError) -> None:
        self.active_errors |= bits
        self.disarm_reason |= bits
        if self.state is AxisState.CLOSED_LOOP_CONTROL or self.state in _CALIBRATION_STATES:
            self.procedure_result = ProcedureResult.DISARMED
        self.state = AxisState.IDLE
        self._procedure_end = None
        self.loop.integrator = 0.0
        self.torque_Nm = 0.0

    # ----------------------------------------------------------------- frames in
    def owns(self, msg: can.Message) -> bool:
        """True if ``msg`` is addressed to this node (standard id, node id match), or is
        an Address frame: a request on the broadcast id (discovery), or an assignment,
        which the serial number in it selects whatever its id."""
        if msg.is_extended_id or msg.is_error_frame:
            return False
        node = msg.arbitration_id >> layout.CMD_ID_BITS
        if node == self.node_id:
            return True
        if (msg.arbitration_id & layout.CMD_ID_MASK) != Command.ADDRESS:
            return False
        return node == layout.BROADCAST_NODE_ID or not commands.is_request(msg)

    def handle(self, msg: can.Message, t: float) -> list[can.Message]:
        """React to one frame received at ``t`` [s]; return the answers.

        Frames of other nodes are ignored (empty list).  The axis is first advanced
        to ``t``; answers carry ``timestamp = t``.
        """
        if not self.owns(msg) or self.booting:
            return []
        self.advance(t)
        return self.handle_owned(msg, t)

    def handle_owned(self, msg: can.Message, t: float) -> list[can.Message]:
        """:meth:`handle` for a frame :meth:`owns` accepted, with the axis already
        advanced to ``t`` [s] (the virtual wrist's case: it advances every drive to the
        time of the frames it dispatches, and routes by ``owns``)."""
        if self._booting_until is not None:
            return []
        self.counters.received += 1
        aid = msg.arbitration_id
        if (aid & layout.CMD_ID_MASK == _SET_INPUT_POS_ID and msg.dlc == 8
                and not msg.is_remote_frame and aid <= layout.STANDARD_ID_MAX
                and len(msg.data) == 8):
            # The streaming setpoint (every frame of a cycle): what _command does with
            # decode_set_input_pos, without the codec's dataclass.
            self._last_feed = t
            pos, vel, trq = _unpack_input_pos(msg.data)
            loop = self.loop
            loop.input_pos = pos
            loop.input_vel = vel * _FF_SCALE
            loop.input_torque = trq * _FF_SCALE
            if self.config.input_mode == _TRAP_TRAJ:
                self.trajectory_done = False
            return []
        cmd = _COMMANDS.get(aid & layout.CMD_ID_MASK)
        if cmd is None:
            self.counters.malformed += 1
            return []
        if commands.is_request(msg):
            self._last_feed = t
            return self._answer_request(msg, t)
        if cmd in layout.DRIVE_TO_HOST:
            # Another drive with our node id, or the echo of our own frame (a bus such
            # as udp_multicast delivers a sender's frames back to it): the firmware
            # ignores it, and it does not feed the watchdog.
            self.counters.unsupported += 1
            return []
        self._last_feed = t
        try:
            return self._command(cmd, _padded(msg, cmd), t)
        except ValueError:
            # The firmware drops frames it cannot parse; count them for the tests.
            self.counters.malformed += 1
        return []

    def _answer_request(self, msg: can.Message, t: float) -> list[can.Message]:
        try:
            _node, cmd = commands.decode_request(msg)
        except ValueError:
            self.counters.malformed += 1
            return []
        if self.silent:
            return []
        self.counters.rtr_answered += 1
        return [self._frame(cmd, t)]

    def _out(self, msg: can.Message, t: float) -> list[can.Message]:
        if self.silent:
            return []
        msg.timestamp = t
        return [msg]

    def _command(self, cmd: Command, msg: can.Message, t: float) -> list[can.Message]:
        loop, cfg = self.loop, self.config
        if cmd is _SET_INPUT_POS:
            sp = commands.decode_set_input_pos(msg)
            loop.input_pos = sp.position_rev
            loop.input_vel = sp.velocity_ff_rev_s
            loop.input_torque = sp.torque_ff_Nm
            if cfg.input_mode == _TRAP_TRAJ:
                self.trajectory_done = False
        elif cmd in commands.FLOAT_COMMANDS:
            self._float_command(commands.decode_float_command(msg))
        elif cmd is Command.SET_AXIS_STATE:
            self._request_state(commands.decode_set_axis_state(msg).state, t)
        elif cmd is Command.SET_CONTROLLER_MODE:
            modes = commands.decode_set_controller_mode(msg)
            self._set_modes(modes.control_mode, modes.input_mode)
        elif cmd is Command.SET_LIMITS:
            lim = commands.decode_set_limits(msg)
            _positive("Set_Limits", lim.velocity_limit_rev_s, lim.current_limit_A)
            cfg.velocity_limit, cfg.current_limit = lim.velocity_limit_rev_s, lim.current_limit_A
        elif cmd is Command.CLEAR_ERRORS:
            commands.decode_clear_errors(msg)
            self.active_errors = AxisError.NONE
            self.disarm_reason = AxisError.NONE
        elif cmd is Command.ESTOP:
            commands.decode_estop(msg)
            self._fault(AxisError.ESTOP_REQUESTED)
        elif cmd is Command.REBOOT:
            action = commands.decode_reboot(msg).action
            if action == RebootAction.ENTER_DFU_MODE:
                self.counters.unsupported += 1
                return []
            if action == RebootAction.SAVE_CONFIGURATION:
                self._saved = dataclasses.replace(self.config)
            elif action == RebootAction.ERASE_CONFIGURATION:
                self._saved = _Config.defaults(self.model)
            self.reboot(t)
        elif cmd is Command.ADDRESS:
            addr = feedback.decode_address(msg)
            if addr.serial_number == self.serial_number:
                layout.NodeAddress(addr.node_id)
                self.node_id = addr.node_id
        elif cmd is Command.RX_SDO:
            return self._sdo(sdo.decode_rx_sdo(msg), t)
        else:
            self.counters.unsupported += 1
        return []

    def _float_command(self, c: commands.FloatCommand) -> None:
        loop, cfg = self.loop, self.config
        cmd = c.command
        if cmd is Command.SET_INPUT_VEL:
            loop.input_vel, loop.input_torque = c.a, c.b
        elif cmd is Command.SET_INPUT_TORQUE:
            loop.input_torque = c.a
        elif cmd is Command.SET_TRAJ_VEL_LIMIT:
            _positive(cmd.name, c.a)
            cfg.traj_vel_limit = c.a
        elif cmd is Command.SET_TRAJ_ACCEL_LIMITS:
            _positive(cmd.name, c.a, c.b)
            cfg.traj_accel_limit, cfg.traj_decel_limit = c.a, c.b
        elif cmd is Command.SET_TRAJ_INERTIA:
            _nonnegative(cmd.name, c.a)
            cfg.traj_inertia = c.a
        elif cmd is Command.SET_ABSOLUTE_POSITION:
            self.set_absolute_position(c.a)
        elif cmd is Command.SET_POS_GAIN:
            _nonnegative(cmd.name, c.a)
            cfg.pos_gain = c.a
        else:  # SET_VEL_GAINS
            _nonnegative(cmd.name, c.a, c.b)
            cfg.vel_gain, cfg.vel_integrator_gain = c.a, c.b

    def set_absolute_position(self, position_rev: float) -> None:
        """Make the position estimate read ``position_rev`` [rev] now; the setpoints
        move by the same amount, so the rotor does not move."""
        delta = float(position_rev) - self.position_estimate
        self.encoder_offset_turns -= delta
        self.loop.input_pos += delta
        self.loop.pos_setpoint += delta

    # ----------------------------------------------------------------- SDO
    def _endpoint_value(self, ep: Endpoint) -> bool | int | float:
        path = ep.path.removeprefix("axis0.")
        if path in _RW_ENDPOINTS:
            record, attr, _check = _RW_ENDPOINTS[path]
            value = getattr(self.config if record == "config" else self.loop, attr)
            return int(value) if isinstance(value, IntEnum) else value
        if path not in _RO_ENDPOINTS:
            raise KeyError(ep.path)
        return _RO_ENDPOINTS[path](self)

    def _write_endpoint(self, ep: Endpoint, value: bool | int | float) -> None:
        path = ep.path.removeprefix("axis0.")
        if path not in _RW_ENDPOINTS:
            raise KeyError(ep.path)
        record, attr, check = _RW_ENDPOINTS[path]
        setattr(self.config if record == "config" else self.loop, attr, check(ep.path, value))

    def _sdo(self, req: sdo.Sdo, t: float) -> list[can.Message]:
        ep = self.endpoints.by_id.get(req.endpoint_id)
        status = SdoStatus.OK
        value = bytes(4)
        answer = True  # reads answer; writes and calls as the firmware version says
        if ep is None:
            status = SdoStatus.UNKNOWN_ENDPOINT
        elif ep.is_function:
            if req.opcode != SdoOpcode.WRITE:
                status = SdoStatus.BAD_VALUE  # a function is called, not read
            else:
                try:
                    value = self._call(ep, req.value)
                except KeyError:
                    status = SdoStatus.UNKNOWN_ENDPOINT
                except ValueError:
                    status = SdoStatus.BAD_VALUE
                answer = bool(ep.outputs) or self.confirms_writes
        elif not ep.sdo_value:
            status = SdoStatus.BAD_VALUE  # wider than an SDO frame's 4 value bytes
        elif req.opcode == SdoOpcode.READ:
            try:
                value = sdo.pack_sdo_value(self._endpoint_value(ep), ep.type)
            except KeyError:
                status = SdoStatus.UNKNOWN_ENDPOINT
        elif req.opcode == SdoOpcode.WRITE:
            if not ep.writable:
                status = SdoStatus.READ_ONLY
            else:
                try:
                    self._write_endpoint(ep, sdo.unpack_sdo_value(req.value, ep.type))
                    value = sdo.pack_sdo_value(self._endpoint_value(ep), ep.type)
                except KeyError:
                    status = SdoStatus.READ_ONLY
                except ValueError:
                    status = SdoStatus.BAD_VALUE
            answer = self.confirms_writes
        else:
            status = SdoStatus.BAD_VALUE
        if status is not SdoStatus.OK:
            self.counters.sdo_errors += 1
        elif not answer:
            return []
        return self._out(sdo.encode_tx_sdo(self.node_id, req.endpoint_id, value, status), t)

    def _call(self, ep: Endpoint, args: bytes) -> bytes:
        """Call function endpoint ``ep`` with the packed ``args``; its packed outputs.

        Raises
        ------
        KeyError
            A function the model does not implement.
        ValueError
            Arguments or outputs that do not fit the 4 value bytes.
        """
        in_fmt = "<" + "".join(sdo.SDO_TYPES[a.type][1:] for a in ep.inputs
                               if a.type in sdo.SDO_TYPES)
        if len(in_fmt) - 1 != len(ep.inputs) or struct.calcsize(in_fmt) > 4:
            raise ValueError(f"{ep.path}: arguments {ep.inputs} do not fit an SDO frame")
        values = struct.unpack_from(in_fmt, bytes(args))
        fn = _FUNCTIONS.get(ep.path)
        if fn is None:
            raise KeyError(ep.path)
        results = fn(self, *values)
        out_fmt = "<" + "".join(sdo.SDO_TYPES[a.type][1:] for a in ep.outputs)
        if struct.calcsize(out_fmt) > 4:
            raise ValueError(f"{ep.path}: outputs {ep.outputs} do not fit an SDO frame")
        return (struct.pack(out_fmt, *results[:len(ep.outputs)]) + bytes(4))[:4]

    def save_configuration(self) -> tuple[()]:
        """The ``save_configuration`` function: what a reboot restores from now on."""
        self._saved = dataclasses.replace(self.config)
        return ()

    def _set_modes(self, control_mode: ControlMode | int, input_mode: InputMode | int) -> None:
        """Set_Controller_Mode: in closed loop a mode the model does not implement
        faults the axis (BAD_CONFIG); entering position control from another mode
        holds the current position."""
        cfg, loop = self.config, self.loop
        before = cfg.control_mode
        cfg.control_mode, cfg.input_mode = control_mode, input_mode
        if self.state is not _CLOSED_LOOP:
            return
        if not _modes_supported(control_mode, input_mode):
            self._fault(AxisError.BAD_CONFIG)
            return
        if control_mode == _POSITION_CONTROL and before != _POSITION_CONTROL:
            loop.input_pos = loop.pos_setpoint = self.position_estimate
            loop.input_vel = loop.vel_setpoint = self.velocity_turns_s

    def _request_state(self, state: AxisState | int, t: float) -> None:
        if state == AxisState.IDLE:
            if self.state is not AxisState.IDLE:
                self.procedure_result = ProcedureResult.SUCCESS
            self.state = AxisState.IDLE
            self._procedure_end = None
            self.loop.integrator = 0.0
            self.torque_Nm = 0.0
            return
        if self.axis_error:
            # The firmware refuses to arm with an active error; the error stays.
            self.procedure_result = ProcedureResult.DISARMED
            return
        if state == AxisState.CLOSED_LOOP_CONTROL:
            loop, cfg = self.loop, self.config
            if not _modes_supported(cfg.control_mode, cfg.input_mode):
                self._fault(AxisError.BAD_CONFIG)
                return
            loop.input_pos = loop.pos_setpoint = self.position_estimate
            loop.input_vel = loop.vel_setpoint = 0.0
            loop.input_torque = loop.torque_setpoint = 0.0
            loop.integrator = 0.0
            self.trajectory_done = True
            self.state = AxisState.CLOSED_LOOP_CONTROL
            self.procedure_result = ProcedureResult.SUCCESS
            self._last_feed = t
        elif state in _CALIBRATION_STATES:
            self.state = AxisState(state)
            self.procedure_result = ProcedureResult.BUSY
            self._procedure_end = t + self.model.calibration_time_s
        else:
            self.procedure_result = ProcedureResult.INVALID_STATE

    # ----------------------------------------------------------------- frames out
    def _frame(self, cmd: Command, t: float) -> can.Message:
        n = self.node_id
        m = self.model
        if cmd is _HEARTBEAT:
            msg = feedback.encode_heartbeat(n, int(self.axis_error), int(self.state),
                                          int(self.procedure_result), self.trajectory_done)
        elif cmd is _GET_ENCODER_ESTIMATES:
            msg = two_float_frame(n, cmd, self.position_turns - self.encoder_offset_turns,
                                  self.velocity_turns_s, feedback.encode_encoder_estimates)
        elif cmd is _GET_IQ:
            iq = self.torque_Nm / m.torque_constant_Nm_per_A
            msg = two_float_frame(n, cmd, iq, iq, feedback.encode_iq)
        elif cmd is Command.GET_TORQUES:
            msg = feedback.encode_torques(n, self.torque_Nm, self.torque_Nm)
        elif cmd is Command.GET_ERROR:
            msg = feedback.encode_error_status(n, int(self.active_errors), int(self.disarm_reason))
        elif cmd is Command.GET_VERSION:
            msg = feedback.encode_version(n, m.hardware_version, m.firmware_version)
        elif cmd is Command.GET_TEMPERATURE:
            msg = feedback.encode_temperature(n, self.fet_temperature_C, self.motor_temperature_C)
        elif cmd is Command.GET_BUS_VOLTAGE_CURRENT:
            msg = feedback.encode_bus_voltage_current(
                n, m.bus_voltage_V, self.electrical_power_W / m.bus_voltage_V)
        elif cmd is Command.GET_POWERS:
            msg = feedback.encode_powers(n, self.electrical_power_W, self.mechanical_power_W)
        elif cmd is Command.ADDRESS:
            msg = feedback.encode_address(n, self.serial_number)
        else:  # decode_request only lets REQUESTABLE commands through
            raise AssertionError(f"no answer for {cmd!r}")
        msg.timestamp = t
        return msg

    def next_event(self) -> float:
        """Earliest time [s] at which the axis sends a frame or changes state on its own."""
        if self._booting_until is not None:
            return self._booting_until  # a booting drive has no timers running
        t = self._timers._earliest
        if t is None:
            t = self._timers.earliest()
        if self._procedure_end is not None and self._procedure_end < t:
            t = self._procedure_end
        c = self.config
        if c.enable_watchdog and c.watchdog_timeout > 0.0 and self.state is _CLOSED_LOOP:
            t = min(t, self._last_feed + c.watchdog_timeout)
        return t

    def advance(self, t: float, next_event: float | None = None) -> list[can.Message]:
        """Integrate the motor to ``t`` [s]; return the cyclic frames due on the way.

        Each frame carries the state at its due time and ``timestamp`` = that time.
        Times before the axis's current time are ignored (the axis never goes back).
        ``next_event`` is :meth:`next_event` if the caller has just asked it [s] (the
        virtual wrist asks every drive once per segment to find the segment's end).
        """
        now = t if t > self._t else self._t
        if next_event is None:
            next_event = self.next_event()
        if now + _TIME_EPS < next_event:
            # Nothing falls due up to t (the common case): only the motor moves.
            if t > self._t:
                self._integrate(t)
                self._t = t
            return []
        out: list[can.Message] = []
        while True:
            t_next = self.next_event()
            if t < t_next:
                t_next = t
            if t_next > self._t:
                self._integrate(t_next)
                self._t = t_next
            self._events(self._t, out)
            if self._t >= t:
                return out

    def _events(self, t: float, out: list[can.Message]) -> None:
        if self._booting_until is not None:
            if t < self._booting_until:
                return
            self._booting_until = None
            self._finish_boot(t)
        if self._procedure_end is not None and t >= self._procedure_end:
            self._procedure_end = None
            self.state = AxisState.IDLE
            self.procedure_result = ProcedureResult.SUCCESS
        if self.watchdog_active and t >= self._last_feed + self.config.watchdog_timeout:
            self.counters.watchdog_trips += 1
            self._fault(AxisError.WATCHDOG_TIMER_EXPIRED)
        timers = self._timers
        earliest = timers._earliest
        if earliest is None:
            earliest = timers.earliest()
        if earliest > t + _TIME_EPS:
            return  # no cyclic message is due (the common case between frames)
        for kind, rate in timers.rates.items():
            if timers.due(kind) <= t + _TIME_EPS:
                # Catch up without a burst if the caller skipped periods (real-time lag).
                timers.count[kind] = math.floor((t - timers.start) * rate + _TIME_EPS * rate) + 1
                timers.advanced()
                if not self.silent:
                    out.append(self._frame(layout.CYCLIC_COMMANDS[kind], t))

    # ----------------------------------------------------------------- motor model
    def _integrate(self, t_end: float) -> None:
        """Advance the rotor from the axis's time to ``t_end`` [s] in sub-steps of at
        most ``max_step_s``.

        The cascade of :meth:`_control` is written out inline for the PASSTHROUGH input
        mode (the one a streaming host uses): the same operations in the same order,
        without two method calls and a dozen attribute look-ups per sub-step.
        """
        m = self.model
        two_pi_j = 2.0 * math.pi * m.rotor_inertia_kg_m2
        h_max = m.max_step_s
        t = self._t
        dt = t_end - t
        if not dt <= 0.0:  # the step's heating, queued (see motor_temperature_C)
            queue = self._heat_queue
            queue.append((dt, self.torque_Nm))
            if len(queue) >= _HEAT_QUEUE_MAX:
                self._apply_heat()
        closed = self.state is _CLOSED_LOOP
        if not closed and self.velocity_turns_s == 0.0:
            self.torque_Nm = 0.0  # a disarmed rotor at rest stays at rest
            return
        loop, cfg = self.loop, self.config
        if closed and cfg.input_mode == _PASSTHROUGH and cfg.control_mode == _POSITION_CONTROL:
            loop.pos_setpoint, loop.vel_setpoint = loop.input_pos, loop.input_vel
            loop.torque_setpoint = loop.input_torque
            pos_sp, vel_sp, tau_sp = loop.pos_setpoint, loop.vel_setpoint, loop.torque_setpoint
            pos_gain, vel_gain, ki = cfg.pos_gain, cfg.vel_gain, cfg.vel_integrator_gain
            vlim = cfg.velocity_limit
            ilim = cfg.vel_integrator_limit
            limit = m.torque_constant_Nm_per_A * cfg.current_limit
            b, load, offset = m.viscous_friction_Nm_per_rev_s, self.load_torque_Nm, \
                self.encoder_offset_turns
            overspeed = (m.overspeed_tolerance * vlim if m.overspeed_tolerance > 0.0
                         else math.inf)
            pos, vel, integ = self.position_turns, self.velocity_turns_s, loop.integrator
            tau = self.torque_Nm
            neg_vlim = -vlim
            while t < t_end:
                h = t_end - t
                h = h if h < h_max else h_max  # = min(h_max, t_end - t)
                v_cmd = pos_gain * (pos_sp - (pos - offset))
                v_cmd += vel_sp
                v_cmd = v_cmd if v_cmd < vlim else vlim  # = max(-vlim, min(vlim, v_cmd))
                v_cmd = v_cmd if v_cmd > neg_vlim else neg_vlim
                v_err = v_cmd - vel
                tau = vel_gain * v_err + integ + tau_sp
                if tau > limit or tau < -limit:  # = abs(tau) > limit
                    tau = math.copysign(limit, tau)
                else:
                    integ += ki * v_err * h
                    if integ > ilim or integ < -ilim:  # = abs(integ) > ilim
                        integ = math.copysign(ilim, integ)
                vel += (tau - load - b * vel) / two_pi_j * h
                if vel > overspeed or vel < -overspeed:  # = abs(vel) > overspeed
                    # Disarm; the remaining sub-steps are the disarmed rotor's.
                    self.position_turns, self.velocity_turns_s = pos, vel
                    self.torque_Nm, loop.integrator = tau, integ
                    self._fault(AxisError.VELOCITY_LIMIT_VIOLATION)
                    pos += vel * h
                    t += h
                    self.position_turns = pos
                    self._integrate_disarmed(t, t_end)
                    return
                pos += vel * h
                t += h
            self.position_turns, self.velocity_turns_s = pos, vel
            self.torque_Nm, loop.integrator = tau, integ
            return
        while t < t_end:
            h = min(h_max, t_end - t)
            if self.state is _CLOSED_LOOP:
                tau = self._control(h)
                acc = (tau - self.load_torque_Nm
                       - m.viscous_friction_Nm_per_rev_s * self.velocity_turns_s) / two_pi_j
                self.velocity_turns_s += acc * h
                if (m.overspeed_tolerance > 0.0 and abs(self.velocity_turns_s)
                        > m.overspeed_tolerance * self.config.velocity_limit):
                    self._fault(AxisError.VELOCITY_LIMIT_VIOLATION)
            else:
                self._coast(h, two_pi_j)
            self.position_turns += self.velocity_turns_s * h
            t += h

    def _integrate_disarmed(self, t: float, t_end: float) -> None:
        """The disarmed rotor's sub-steps from ``t`` to ``t_end`` [s]."""
        two_pi_j = 2.0 * math.pi * self.model.rotor_inertia_kg_m2
        h_max = self.model.max_step_s
        while t < t_end:
            h = min(h_max, t_end - t)
            self._coast(h, two_pi_j)
            self.position_turns += self.velocity_turns_s * h
            t += h

    def _coast(self, h: float, two_pi_j: float) -> None:
        """One disarmed sub-step: Coulomb friction decelerates the rotor to rest."""
        self.torque_Nm = 0.0
        dv = self.model.coulomb_friction_Nm / two_pi_j * h
        v = self.velocity_turns_s
        self.velocity_turns_s = 0.0 if abs(v) <= dv else v - math.copysign(dv, v)

    def _apply_heat(self) -> None:
        """Apply the queued heating steps in order and empty the queue: the first-order
        heating of motor and inverter by the copper loss of each step's torque."""
        queue = self._heat_queue
        if not queue:
            return
        m = self.model
        cache = self._heat_k
        tau_th = m.thermal_time_constant_s
        r, kt, amb = m.phase_resistance_ohm, m.torque_constant_Nm_per_A, m.ambient_temperature_C
        r_motor, r_fet = m.motor_thermal_resistance_K_per_W, m.fet_thermal_resistance_K_per_W
        motor, fet = self._motor_temperature_C, self._fet_temperature_C
        for dt, torque in queue:
            k = cache.get(dt)
            if k is None:
                if len(cache) > 64:
                    cache.clear()
                k = cache[dt] = 1.0 - math.exp(-dt / tau_th)
            loss = 1.5 * r * (torque / kt) ** 2
            motor = motor + k * (amb + r_motor * loss - motor)
            fet = fet + k * (amb + r_fet * loss - fet)
        self._motor_temperature_C, self._fet_temperature_C = motor, fet
        queue.clear()

    def _control(self, h: float) -> float:
        loop, cfg = self.loop, self.config
        self._update_setpoint(h)
        limit = self.torque_limit_Nm
        vlim = cfg.velocity_limit
        if cfg.control_mode == ControlMode.TORQUE_CONTROL:
            # The firmware's torque mode with its velocity limit: the torque is cut
            # back to what the velocity gain allows near ±vel_limit.
            vel = self.velocity_turns_s
            t_max = (vlim - vel) * cfg.vel_gain
            t_min = (-vlim - vel) * cfg.vel_gain
            tau = max(t_min, min(t_max, loop.torque_setpoint))
            tau = max(-limit, min(limit, tau))
            self.torque_Nm = tau
            return tau
        v_cmd = loop.vel_setpoint
        if cfg.control_mode == _POSITION_CONTROL:
            v_cmd += cfg.pos_gain * (loop.pos_setpoint - self.position_estimate)
        v_cmd = max(-vlim, min(vlim, v_cmd))
        v_err = v_cmd - self.velocity_turns_s
        tau = cfg.vel_gain * v_err + loop.integrator + loop.torque_setpoint
        if abs(tau) > limit:
            tau = math.copysign(limit, tau)
        else:
            integ = loop.integrator + cfg.vel_integrator_gain * v_err * h
            ilim = cfg.vel_integrator_limit
            loop.integrator = max(-ilim, min(ilim, integ))
        self.torque_Nm = tau
        return tau

    def _update_setpoint(self, h: float) -> None:
        loop, cfg = self.loop, self.config
        mode = cfg.input_mode
        if mode == InputMode.TRAP_TRAJ:
            # A bang-bang tracker with the trajectory limits (acceleration while the
            # speed grows, deceleration while it falls): the firmware planner's
            # trapezoid for a target that does not change mid-move, with its torque
            # feed-forward inertia · acceleration (input_torque is not used).
            vmax, amax, dmax = cfg.traj_vel_limit, cfg.traj_accel_limit, cfg.traj_decel_limit
            err = loop.input_pos - loop.pos_setpoint
            v = loop.vel_setpoint
            if abs(err) <= dmax * h * h and abs(v) <= dmax * h:
                loop.pos_setpoint, loop.vel_setpoint = loop.input_pos, 0.0
                loop.torque_setpoint = 0.0
                self.trajectory_done = True
            else:
                v_des = math.copysign(min(vmax, math.sqrt(2.0 * dmax * abs(err))), err)
                rate = amax if (v_des * v >= 0.0 and abs(v_des) > abs(v)) else dmax
                dv = max(-rate * h, min(rate * h, v_des - v))
                loop.pos_setpoint += (v + dv) * h
                loop.vel_setpoint = v + dv
                loop.torque_setpoint = cfg.traj_inertia * dv / h
        elif mode == InputMode.POS_FILTER:
            # Second-order critically damped filter, the firmware's POS_FILTER.
            bw = _POS_FILTER_BANDWIDTH
            acc = bw * bw * (loop.input_pos - loop.pos_setpoint) - 2.0 * bw * loop.vel_setpoint
            loop.vel_setpoint += acc * h
            loop.pos_setpoint += loop.vel_setpoint * h
            loop.torque_setpoint = loop.input_torque
        elif mode == InputMode.VEL_RAMP:
            step = cfg.vel_ramp_rate * h
            loop.vel_setpoint += max(-step, min(step, loop.input_vel - loop.vel_setpoint))
            loop.pos_setpoint = self.position_estimate
            loop.torque_setpoint = loop.input_torque
        elif mode == InputMode.TORQUE_RAMP:
            step = cfg.torque_ramp_rate * h
            loop.torque_setpoint += max(-step, min(step, loop.input_torque - loop.torque_setpoint))
            loop.pos_setpoint, loop.vel_setpoint = self.position_estimate, 0.0
        else:
            loop.pos_setpoint, loop.vel_setpoint = loop.input_pos, loop.input_vel
            loop.torque_setpoint = loop.input_torque
            if cfg.control_mode != _POSITION_CONTROL:
                loop.pos_setpoint = self.position_estimate


def _modes_supported(control_mode: ControlMode | int, input_mode: InputMode | int) -> bool:
    """Whether the model implements ``input_mode`` in ``control_mode``."""
    allowed = _SUPPORTED_MODES.get(control_mode)  # type: ignore[call-overload]
    return allowed is not None and input_mode in allowed


def _checked(what: str, values: tuple[float, ...], *, positive: bool) -> float:
    """The first of ``values`` after checking all are finite and > 0 (``positive``) or
    >= 0; ValueError naming ``what`` otherwise."""
    ok = all(math.isfinite(v) and (v > 0.0 if positive else v >= 0.0) for v in values)
    if not ok:
        raise ValueError(f"{what}: values must be finite and {'>' if positive else '>='} 0, "
                         f"got {values}")
    return float(values[0])


def _positive(what: str, *values: float) -> float:
    return _checked(what, values, positive=True)


def _nonnegative(what: str, *values: float) -> float:
    return _checked(what, values, positive=False)


def _limit(what: str, value: float) -> float:
    """A limit: > 0, infinity (no limit) included."""
    if not value > 0.0:
        raise ValueError(f"{what} must be > 0 (inf: no limit), got {value}")
    return float(value)


def _finite_float(what: str, value: float) -> float:
    if not math.isfinite(value):
        raise ValueError(f"{what} must be finite, got {value}")
    return float(value)


# SDO endpoints the virtual drive serves (paths of config/odrive_endpoints.json without
# "axis0."): writable ones as (record, attribute, check of the value written) ...
_RW_ENDPOINTS: dict[str, tuple[str, str, Callable[[str, Any], Any]]] = {
    "config.enable_watchdog": ("config", "enable_watchdog", lambda _w, v: bool(v)),
    "config.watchdog_timeout": ("config", "watchdog_timeout", _nonnegative),
    "controller.config.pos_gain": ("config", "pos_gain", _nonnegative),
    "controller.config.vel_gain": ("config", "vel_gain", _nonnegative),
    "controller.config.vel_integrator_gain": ("config", "vel_integrator_gain", _nonnegative),
    "controller.config.vel_limit": ("config", "velocity_limit", _positive),
    "controller.config.inertia": ("config", "traj_inertia", _nonnegative),
    "controller.config.vel_integrator_limit": ("config", "vel_integrator_limit", _limit),
    "controller.config.vel_ramp_rate": ("config", "vel_ramp_rate", _positive),
    "controller.config.torque_ramp_rate": ("config", "torque_ramp_rate", _positive),
    "controller.config.control_mode": ("config", "control_mode", lambda _w, v: ControlMode(v)),
    "controller.config.input_mode": ("config", "input_mode", lambda _w, v: InputMode(v)),
    "config.motor.current_soft_max": ("config", "current_limit", _positive),
    "trap_traj.config.vel_limit": ("config", "traj_vel_limit", _positive),
    "trap_traj.config.accel_limit": ("config", "traj_accel_limit", _positive),
    "trap_traj.config.decel_limit": ("config", "traj_decel_limit", _positive),
    "controller.input_pos": ("loop", "input_pos", _finite_float),
    "controller.input_vel": ("loop", "input_vel", _finite_float),
    "controller.input_torque": ("loop", "input_torque", _finite_float),
}
# ... and read-only ones as functions of the axis.
_RO_ENDPOINTS: dict[str, Callable[[VirtualODriveAxis], bool | int | float]] = {
    "config.motor.torque_constant": lambda a: a.model.torque_constant_Nm_per_A,
    "pos_vel_mapper.pos_rel": lambda a: a.position_estimate,
    "pos_vel_mapper.vel": lambda a: a.velocity_turns_s,
    "current_state": lambda a: int(a.state),
    "active_errors": lambda a: int(a.active_errors),
    "disarm_reason": lambda a: int(a.disarm_reason),
    "procedure_result": lambda a: int(a.procedure_result),
    "vbus_voltage": lambda a: a.model.bus_voltage_V,
    "ibus": lambda a: a.electrical_power_W / a.model.bus_voltage_V,
}


# ... and function endpoints as functions of the axis and the arguments.
_FUNCTIONS: dict[str, Callable[..., tuple[Any, ...]]] = {
    "save_configuration": lambda a: a.save_configuration(),
    "get_adc_voltage": lambda _a, _gpio: (0.0,),  # nothing is wired to the GPIOs
}


def _padded(msg: can.Message, cmd: Command) -> can.Message:
    """``msg`` with its payload zero-padded or cut to the command's length.

    The firmware reads each field at its offset in a zeroed buffer and does not check
    the DLC, so clients that send the 4-byte Set_Axis_State of the ODrive examples or
    an empty Clear_Errors work on the real drive; they must work here too.
    """
    want = layout.DLC.get(cmd)
    if want is None or msg.dlc == want:
        return msg
    data = (bytes(msg.data) + bytes(8))[:want]
    return can.Message(arbitration_id=msg.arbitration_id, is_extended_id=False, dlc=want,
                       data=data, timestamp=msg.timestamp)
