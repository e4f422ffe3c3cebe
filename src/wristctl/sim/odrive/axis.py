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
  (:mod:`wristctl.canbus.odrive.endpoints`; :mod:`wristctl.sim.odrive.endpoints` serves
  them) and calls its functions (``save_configuration`` saves the configuration as
  Reboot with SAVE_CONFIGURATION does, without the reboot; ``get_adc_voltage(gpio)``
  reads 0 V: nothing is wired to the virtual board's GPIOs).  A read, and a call with
  return values, is answered with TxSdo.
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

import array
import dataclasses
import math
import struct
from collections.abc import Callable

import can

from wristctl.canbus.odrive import (
    AxisError,
    AxisState,
    Command,
    ControlMode,
    InputMode,
    ProcedureResult,
    RebootAction,
    commands,
    feedback,
    layout,
    sdo,
)
from wristctl.canbus.odrive.endpoints import EndpointTable, virtual_endpoints
from wristctl.config.motors import CYCLIC_MESSAGES, MotorSpec
from wristctl.sim.config import ODriveModelSpec
from wristctl.sim.odrive.cascade import MotorCascade
from wristctl.sim.odrive.endpoints import EndpointServer
from wristctl.sim.odrive.records import (
    CALIBRATION_STATES,
    AxisCounters,
    ControllerLoop,
    CyclicTimers,
    DriveConfig,
    modes_supported,
    nonnegative,
    positive,
)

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


_TRAP_TRAJ = InputMode.TRAP_TRAJ


_SET_INPUT_POS = Command.SET_INPUT_POS


_HEARTBEAT = Command.HEARTBEAT


_GET_ENCODER_ESTIMATES = Command.GET_ENCODER_ESTIMATES


_GET_IQ = Command.GET_IQ


# The frames of every cycle, coded here instead of through the codec's general entry
# points (its argument checks, a dataclass per decoded frame and can.Message's keyword
# constructor cost more than the rest of a frame's handling).  tests/test_sim_axis.py
# checks them against commands.decode_set_input_pos / encode_encoder_estimates / encode_iq.
_SET_INPUT_POS_ID = int(Command.SET_INPUT_POS)


_FF_SCALE = layout.FF_SCALE


_CMD_ID_MASK = layout.CMD_ID_MASK


_STANDARD_ID_MAX = layout.STANDARD_ID_MAX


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


class VirtualODriveAxis(MotorCascade, EndpointServer):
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
        queued (its duration and the torque at its start, two doubles) and applied, in
        order, when a temperature is read or 65 536 steps are queued: the same
        arithmetic, paid only when a Get_Temperature or a reader asks (or once per
        queue-full in a long run).
    """


    def __init__(self, spec: MotorSpec, model: ODriveModelSpec, t0: float = 0.0,
                 position_turns: float = 0.0, endpoints: EndpointTable | None = None) -> None:
        if spec.protocol != "odrive":
            raise ValueError(f"{spec.name} uses protocol {spec.protocol!r}, not 'odrive'")
        self.spec = spec
        self.node_id = spec.node_id
        self.model = model
        self._rotor_constants()
        self.serial_number = model.serial_number_base + spec.node_id
        self.endpoints = virtual_endpoints() if endpoints is None else endpoints
        self.confirms_writes = tuple(model.firmware_version) >= _CONFIRMS_WRITES_FROM
        self.counters = AxisCounters()
        self._saved = DriveConfig.defaults(model)
        self._motor_temperature_C = self._fet_temperature_C = model.ambient_temperature_C
        # Heating not applied yet: each step's duration [s] and torque at its start [N·m].
        self._heat_dt = array.array("d")
        self._heat_torque = array.array("d")
        self.position_turns = float(position_turns)
        self.velocity_turns_s = 0.0
        self.load_torque_Nm = 0.0
        self.torque_Nm = 0.0
        self.encoder_offset_turns = 0.0
        self.silent = False
        self._heat_k: dict[float, float] = {}  # heating factor of a step [s] (cached exp)
        # next_event() as last computed, None once something it reads may have changed
        # (the state, a timer, a procedure, the boot, the watchdog's feed or settings):
        # the wrist asks it for every segment and every wake-up, several times per
        # control cycle, and it changes only when a frame is handled or sent.
        self._next_at: float | None = None
        self._t = float(t0)
        self._power_on(self._t)

    def _power_on(self, t: float) -> None:
        self.state = AxisState.IDLE
        self.active_errors = AxisError.NONE
        self.disarm_reason = AxisError.NONE
        self.procedure_result: ProcedureResult = ProcedureResult.SUCCESS
        self.trajectory_done = True
        self.config = dataclasses.replace(self._saved)
        self.loop = ControllerLoop()
        self.loop.input_pos = self.loop.pos_setpoint = self.position_estimate
        self._last_feed = t
        self._procedure_end: float | None = None
        self._booting_until: float | None = None
        self.torque_Nm = 0.0
        rates = self.spec.cyclic_rates_hz
        active = {k: float(rates[k]) for k in CYCLIC_MESSAGES if rates.get(k, 0.0) > 0.0}
        self._timers = CyclicTimers(t, active, dict.fromkeys(active, 0))
        self._next_at = None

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
        self._next_at = None

    def _finish_boot(self, t: float) -> None:
        if self.model.encoder == "incremental":
            self.encoder_offset_turns = self.position_turns
        self._power_on(t)

    @property
    def state(self) -> AxisState:
        """The axis state (Axis_State of the heartbeat)."""
        return self._state

    @state.setter
    def state(self, value: AxisState) -> None:
        self._state = value
        self._next_at = None  # the watchdog runs in closed loop only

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
        if self.state is AxisState.CLOSED_LOOP_CONTROL or self.state in CALIBRATION_STATES:
            self.procedure_result = ProcedureResult.DISARMED
        self.state = AxisState.IDLE
        self._procedure_end = None
        self._next_at = None
        self.loop.integrator = 0.0
        self.torque_Nm = 0.0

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
        if (aid & _CMD_ID_MASK == _SET_INPUT_POS_ID and msg.dlc == 8
                and not msg.is_remote_frame and aid <= _STANDARD_ID_MAX
                and len(msg.data) == 8):
            # The streaming setpoint (every frame of a cycle): what _command does with
            # decode_set_input_pos, without the codec's dataclass.  The feed moves the
            # watchdog's deadline later: the cached next event stays unless it was
            # that deadline.
            nx = self._next_at
            if nx is not None and not nx < self._last_feed + self.config.watchdog_timeout:
                self._next_at = None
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
            self._next_at = None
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
        finally:
            # A command may change the state, a procedure or the watchdog's settings.
            self._next_at = None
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
            positive("Set_Limits", lim.velocity_limit_rev_s, lim.current_limit_A)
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
                self._saved = DriveConfig.defaults(self.model)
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
            positive(cmd.name, c.a)
            cfg.traj_vel_limit = c.a
        elif cmd is Command.SET_TRAJ_ACCEL_LIMITS:
            positive(cmd.name, c.a, c.b)
            cfg.traj_accel_limit, cfg.traj_decel_limit = c.a, c.b
        elif cmd is Command.SET_TRAJ_INERTIA:
            nonnegative(cmd.name, c.a)
            cfg.traj_inertia = c.a
        elif cmd is Command.SET_ABSOLUTE_POSITION:
            self.set_absolute_position(c.a)
        elif cmd is Command.SET_POS_GAIN:
            nonnegative(cmd.name, c.a)
            cfg.pos_gain = c.a
        else:  # SET_VEL_GAINS
            nonnegative(cmd.name, c.a, c.b)
            cfg.vel_gain, cfg.vel_integrator_gain = c.a, c.b

    def set_absolute_position(self, position_rev: float) -> None:
        """Make the position estimate read ``position_rev`` [rev] now; the setpoints
        move by the same amount, so the rotor does not move."""
        delta = float(position_rev) - self.position_estimate
        self.encoder_offset_turns -= delta
        self.loop.input_pos += delta
        self.loop.pos_setpoint += delta

    def _set_modes(self, control_mode: ControlMode | int, input_mode: InputMode | int) -> None:
        """Set_Controller_Mode: in closed loop a mode the model does not implement
        faults the axis (BAD_CONFIG); entering position control from another mode
        holds the current position."""
        cfg, loop = self.config, self.loop
        before = cfg.control_mode
        cfg.control_mode, cfg.input_mode = control_mode, input_mode
        if self.state is not _CLOSED_LOOP:
            return
        if not modes_supported(control_mode, input_mode):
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
            self._next_at = None
            self.loop.integrator = 0.0
            self.torque_Nm = 0.0
            return
        if self.axis_error:
            # The firmware refuses to arm with an active error; the error stays.
            self.procedure_result = ProcedureResult.DISARMED
            return
        if state == AxisState.CLOSED_LOOP_CONTROL:
            loop, cfg = self.loop, self.config
            if not modes_supported(cfg.control_mode, cfg.input_mode):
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
            self._next_at = None
        elif state in CALIBRATION_STATES:
            self.state = AxisState(state)
            self.procedure_result = ProcedureResult.BUSY
            self._procedure_end = t + self.model.calibration_time_s
            self._next_at = None
        else:
            self.procedure_result = ProcedureResult.INVALID_STATE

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
        """Earliest time [s] at which the axis sends a frame or changes state on its own.

        Kept from one call to the next until a frame, an event, a state change or a
        reboot changes what it depends on (the watchdog's settings change by a frame:
        SDO); a caller that writes ``config`` directly sees the change at the axis's
        next frame or event.
        """
        t = self._next_at
        if t is not None:
            return t
        if self._booting_until is not None:
            t = self._booting_until  # a booting drive has no timers running
        else:
            t = self._timers.earliest()
            if self._procedure_end is not None and self._procedure_end < t:
                t = self._procedure_end
            c = self.config
            if c.enable_watchdog and c.watchdog_timeout > 0.0 and self._state is _CLOSED_LOOP:
                w = self._last_feed + c.watchdog_timeout
                if w < t:  # = min(t, w), without the call
                    t = w
        self._next_at = t
        return t

    def advance(self, t: float, next_event: float | None = None) -> list[can.Message]:
        """Integrate the motor to ``t`` [s]; return the cyclic frames due on the way.

        Each frame carries the state at its due time and ``timestamp`` = that time.
        Times before the axis's current time are ignored (the axis never goes back).
        ``next_event`` is :meth:`next_event` if the caller has just asked it [s].
        """
        now = t if t > self._t else self._t
        if next_event is None:
            next_event = self._next_at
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
            self._next_at = None
            self._finish_boot(t)
        if self._procedure_end is not None and t >= self._procedure_end:
            self._procedure_end = None
            self._next_at = None
            self.state = AxisState.IDLE
            self.procedure_result = ProcedureResult.SUCCESS
        c = self.config
        if (c.enable_watchdog and c.watchdog_timeout > 0.0 and self._state is _CLOSED_LOOP
                and t >= self._last_feed + c.watchdog_timeout):  # = watchdog_active and ...
            self.counters.watchdog_trips += 1
            self._fault(AxisError.WATCHDOG_TIMER_EXPIRED)
        timers = self._timers
        earliest = timers._earliest
        if earliest is None:
            earliest = timers.earliest()
        if earliest > t + _TIME_EPS:
            return  # no cyclic message is due (the common case between frames)
        start, count, horizon = timers.start, timers.count, t + _TIME_EPS
        for kind, rate in timers.rates.items():
            if start + count[kind] / rate <= horizon:  # = timers.due(kind), written out
                # Catch up without a burst if the caller skipped periods (real-time lag).
                count[kind] = math.floor((t - start) * rate + _TIME_EPS * rate) + 1
                timers.advanced()
                self._next_at = None
                if not self.silent:
                    out.append(self._frame(layout.CYCLIC_COMMANDS[kind], t))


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
