"""A virtual MIT mini-cheetah protocol motor (CubeMars AK, DAMIAO DM-J), without I/O.

The motor answers every frame addressed to its id with one reply on the host id
(position, velocity, torque), as these motors do; it sends nothing on its own.

* ``FF×7 FC`` enters motor mode, ``FF×7 FD`` exits it, ``FF×7 FE`` sets the current
  position as zero (the encoder offset moves; the rotor does not) when the model's
  ``zero_frame`` allows: ``rest_only`` (Katz's firmware, the CubeMars default) only
  outside motor mode, answering with the state before the frame; ``any_mode``
  (DAMIAO) in either mode.  A zero frame in motor mode under ``rest_only`` is
  answered and otherwise ignored (counted in :attr:`zeroes_ignored`).
* Every other 8-byte frame is a command, ``FF×8`` included (all fields at their
  maximum).  In motor mode it applies the impedance law
  ``τ = kp·(p − θ) + kd·(v − ω) + τ_ff``, clamped to the model's T_MAX, to a rotor
  ``J·dω/dt = τ − τ_load − b·ω``.  The linear part is integrated implicitly (stable
  for any gains the protocol can carry); saturated steps are explicit with the
  clamped torque.
* Outside motor mode the motor applies no torque and static friction holds it (as
  the ODrive model: the statics plant cannot backdrive it).
* CubeMars layout: the reply has 8 bytes (``reply_dlc``; 6 or 7 emulates older
  firmware) with the driver temperature and an error code.  A fault injected with
  :meth:`raise_fault` puts its :class:`~wristctl.canbus.mit.CubeMarsError` in byte 7
  and leaves motor mode; the next enter frame clears it.  With a ``timeout_s`` > 0 the
  motor zeroes its command after that long without one (Katz's CAN timeout) and
  stays in motor mode.
* DAMIAO layout: the status nibble reads ENABLED / DISABLED or the fault, and, with a
  ``timeout_s`` > 0, COMMUNICATION_LOST after that long without a command in motor
  mode (the motor then disables itself).  A fault is cleared only by the clear-error
  frame ``FF×7 FB``, which leaves the motor disabled; an enter frame while faulted is
  answered with the fault and does not enable.  Register frames on id 0x7FF
  (``[id_lo, id_hi, 0x33 read | 0x55 write | 0xCC refresh, rid, value]``) read
  MST_ID (7), ESC_ID (8), TIMEOUT (9, in 50 µs units; writable), CTRL_MODE (10, 1 =
  MIT) and PMAX/VMAX/TMAX (21–23); a read or write is answered on the host id with
  the register's value.

Units at the motor output: rad, rad/s, N·m.
"""

from __future__ import annotations

import math
import struct

import can

from wristctl.canbus import mit
from wristctl.canbus.mit import CubeMarsError, DamiaoStatus, ReplyLayout, SpecialCommand, ZeroFrame
from wristctl.config.motors import MotorSpec
from wristctl.sim.config import MitModelSpec

# The nearest CubeMars error code of each DAMIAO fault (raise_fault accepts either).
_CUBEMARS_OF_DAMIAO = {
    DamiaoStatus.OVER_VOLTAGE: CubeMarsError.OVER_VOLTAGE,
    DamiaoStatus.UNDER_VOLTAGE: CubeMarsError.UNDER_VOLTAGE,
    DamiaoStatus.OVER_CURRENT: CubeMarsError.OVER_CURRENT,
    DamiaoStatus.OVERLOAD: CubeMarsError.OVER_CURRENT,
    DamiaoStatus.MOS_OVER_TEMP: CubeMarsError.OVER_TEMPERATURE,
    DamiaoStatus.ROTOR_OVER_TEMP: CubeMarsError.OVER_TEMPERATURE,
}
_DAMIAO_OF_CUBEMARS = {
    CubeMarsError.OVER_TEMPERATURE: DamiaoStatus.MOS_OVER_TEMP,
    CubeMarsError.OVER_CURRENT: DamiaoStatus.OVER_CURRENT,
    CubeMarsError.OVER_VOLTAGE: DamiaoStatus.OVER_VOLTAGE,
    CubeMarsError.UNDER_VOLTAGE: DamiaoStatus.UNDER_VOLTAGE,
}

_REG_READ, _REG_WRITE, _REG_STORE, _REG_REFRESH = 0x33, 0x55, 0xAA, 0xCC
_REG_MST_ID, _REG_ESC_ID, _REG_TIMEOUT, _REG_CTRL_MODE = 7, 8, 9, 10
_REG_PMAX, _REG_VMAX, _REG_TMAX = 21, 22, 23
_TIMEOUT_UNIT_S = 50e-6


class VirtualMitMotor:
    """One emulated MIT-protocol motor.

    Parameters
    ----------
    spec : MotorSpec
        ``protocol == "mit"``; ``node_id`` is the motor id, ``host_id`` the reply id.
    model : MitModelSpec
    t0 : float
        Power-on time [s].
    position_rad : float
        Rotor position at power-on [rad].

    Attributes
    ----------
    position_rad, velocity_rad_s : float
        True rotor state at the output.
    load_torque_Nm : float
        Torque the motor must supply to hold the tendons [N·m]; set by the plant.
    silent : bool
        If True the motor sends nothing.
    temperature_C : float
        CubeMars driver temperature / DAMIAO MOS temperature reported [°C].
    rotor_temperature_C : float
        DAMIAO rotor temperature reported [°C].
    reply_dlc : int
        CubeMars reply length: 8, or 6 / 7 as older firmware.
    timeout_s : float
        CAN timeout (0 = off); from the model, or DAMIAO register 9.
    """

    def __init__(self, spec: MotorSpec, model: MitModelSpec, t0: float = 0.0,
                 position_rad: float = 0.0) -> None:
        if spec.protocol != "mit" or spec.mit_model is None or spec.host_id is None:
            raise ValueError(f"{spec.name} is not a configured MIT motor")
        self.spec = spec
        self.ranges = spec.mit_model
        self.layout = ReplyLayout(self.ranges.reply_layout)
        self.model = model
        self.position_rad = float(position_rad)
        self.velocity_rad_s = 0.0
        self.load_torque_Nm = 0.0
        self.torque_Nm = 0.0
        self.zero_offset_rad = 0.0
        self.enabled = False
        self.fault: DamiaoStatus | CubeMarsError | None = None
        self.silent = False
        self.received = 0
        self.malformed = 0
        self.zeroes_ignored = 0
        self.temperature_C = 25.0
        self.rotor_temperature_C = 25.0
        self.reply_dlc = 8
        self.timeout_s = float(model.timeout_s)
        self.control_mode = 1  # DAMIAO CTRL_MODE register: 1 = MIT
        self._cmd: mit.MitCommand | None = None
        self._t = float(t0)
        self._last_command = self._t

    @property
    def position_estimate(self) -> float:
        """Position the motor reports [rad] (relative to its zero)."""
        return self.position_rad - self.zero_offset_rad

    @property
    def status(self) -> DamiaoStatus:
        """DAMIAO status nibble."""
        if isinstance(self.fault, DamiaoStatus):
            return self.fault
        return DamiaoStatus.ENABLED if self.enabled else DamiaoStatus.DISABLED

    @property
    def error_code(self) -> CubeMarsError:
        """CubeMars error code (reply byte 7)."""
        return self.fault if isinstance(self.fault, CubeMarsError) else CubeMarsError.NONE

    def owns(self, msg: can.Message) -> bool:
        """True for standard frames on this motor's id (and DAMIAO register frames to it)."""
        if msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
            return False
        if msg.arbitration_id == self.spec.node_id:
            return True
        return (self.layout is ReplyLayout.DAMIAO and msg.arbitration_id == mit.DAMIAO_REGISTER_ID
                and len(msg.data) == 8
                and (msg.data[0] | (msg.data[1] << 8)) == self.spec.node_id)

    def raise_fault(self, fault: DamiaoStatus | CubeMarsError | int, t: float) -> None:
        """Fault at ``t`` [s] and leave motor mode.

        Parameters
        ----------
        fault : DamiaoStatus or CubeMarsError or int
            A DAMIAO fault status or a CubeMars error code; either is mapped to the
            nearest one of the motor's vendor (an int is read in the motor's own
            vendor's table).  Cleared by ``FF×7 FB`` (DAMIAO) or the next enter
            frame (CubeMars).

        Raises
        ------
        ValueError
            ``fault`` is no fault, or has no counterpart in the motor's vendor's table.
        """
        self.advance(t)
        self.fault = self._as_fault(fault)
        self.enabled = False
        self._cmd = None

    def _as_fault(self, fault: DamiaoStatus | CubeMarsError | int) -> DamiaoStatus | CubeMarsError:
        if self.layout is ReplyLayout.DAMIAO:
            if isinstance(fault, CubeMarsError):
                if fault not in _DAMIAO_OF_CUBEMARS:
                    raise ValueError(f"a DAMIAO motor has no status for CubeMars {fault.name}")
                return _DAMIAO_OF_CUBEMARS[fault]
            status = DamiaoStatus(int(fault))
            if status not in mit.DAMIAO_FAULTS:
                raise ValueError(f"{status.name} is not a DAMIAO fault status")
            return status
        if isinstance(fault, DamiaoStatus):
            if fault not in _CUBEMARS_OF_DAMIAO:
                raise ValueError(f"a CubeMars motor has no error code for DAMIAO {fault.name}")
            return _CUBEMARS_OF_DAMIAO[fault]
        code = CubeMarsError(int(fault))
        if code is CubeMarsError.NONE:
            raise ValueError("error code 0 is no fault")
        return code

    def next_event(self) -> float:
        """Time [s] of the next change the motor makes on its own (the CAN timeout)."""
        if self.timeout_s > 0.0 and self.enabled and (
                self.layout is ReplyLayout.DAMIAO or self._cmd is not None):
            return self._last_command + self.timeout_s
        return math.inf

    def handle(self, msg: can.Message, t: float) -> list[can.Message]:
        """React to one frame at ``t`` [s]; return the reply (empty for other ids)."""
        if not self.owns(msg):
            return []
        self.advance(t)
        return self.handle_owned(msg, t)

    def handle_owned(self, msg: can.Message, t: float) -> list[can.Message]:
        """:meth:`handle` for a frame :meth:`owns` accepted, with the motor already
        advanced to ``t`` [s] (the virtual wrist's case)."""
        self.received += 1
        data = bytes(msg.data)
        if msg.arbitration_id != self.spec.node_id:
            return self._register(data, t)
        if msg.dlc != 8 or len(data) != 8:
            self.malformed += 1
            return []
        special = mit.special_command(data, self.layout)
        if special is None:
            cmd = mit.decode_command(msg, self.ranges)
            self._last_command = t
            if self.enabled:
                self._cmd = cmd
        elif special is SpecialCommand.ENTER_MOTOR_MODE:
            if not (self.layout is ReplyLayout.DAMIAO and self.fault is not None):
                self.enabled, self.fault = True, None
                self._last_command = t
                self._cmd = None
        elif special is SpecialCommand.EXIT_MOTOR_MODE:
            self.enabled = False
            self._cmd = None
        elif special is SpecialCommand.CLEAR_ERROR:
            self.fault = None
        elif self.ranges.zero_frame is ZeroFrame.REST_ONLY:
            if self.enabled:
                self.zeroes_ignored += 1
            else:
                before = self._reply(t)  # packed before the frame is acted on
                self.zero_offset_rad = self.position_rad
                return [] if self.silent else [before]
        else:
            self.zero_offset_rad = self.position_rad
        return [] if self.silent else [self._reply(t)]

    def _reply(self, t: float) -> can.Message:
        if self.layout is ReplyLayout.DAMIAO:
            enc = mit.encode_reply(
                self.spec.host_id or 0, self.spec.node_id & 0x0F, self.ranges,
                self.position_estimate, self.velocity_rad_s, self.torque_Nm,
                status=int(self.status), mos_temperature_C=self.temperature_C,
                rotor_temperature_C=self.rotor_temperature_C,
            )
        else:
            enc = mit.encode_reply(
                self.spec.host_id or 0, self.spec.node_id & 0xFF, self.ranges,
                self.position_estimate, self.velocity_rad_s, self.torque_Nm,
                temperature_C=self.temperature_C, error=int(self.error_code),
                dlc=self.reply_dlc,
            )
        enc.message.timestamp = t
        return enc.message

    # ------------------------------------------------------------------ DAMIAO registers

    def _register_value(self, rid: int) -> bytes | None:
        r = self.ranges
        uints = {_REG_MST_ID: self.spec.host_id or 0, _REG_ESC_ID: self.spec.node_id,
                 _REG_TIMEOUT: round(self.timeout_s / _TIMEOUT_UNIT_S),
                 _REG_CTRL_MODE: self.control_mode}
        floats = {_REG_PMAX: r.p_max_rad, _REG_VMAX: r.v_max_rad_s, _REG_TMAX: r.t_max_Nm}
        if rid in uints:
            return struct.pack("<I", uints[rid])
        if rid in floats:
            return struct.pack("<f", floats[rid])
        return None

    def _register(self, data: bytes, t: float) -> list[can.Message]:
        op, rid = data[2], data[3]
        if op == _REG_REFRESH:
            return [] if self.silent else [self._reply(t)]
        if op == _REG_WRITE and rid in (_REG_TIMEOUT, _REG_CTRL_MODE):
            (value,) = struct.unpack("<I", data[4:8])
            if rid == _REG_TIMEOUT:
                self.timeout_s = value * _TIMEOUT_UNIT_S
                self._last_command = t
            else:
                self.control_mode = value
        elif op not in (_REG_READ, _REG_WRITE, _REG_STORE):
            self.malformed += 1
            return []
        if op == _REG_STORE:
            return []
        value_bytes = self._register_value(rid)
        if value_bytes is None or (op == _REG_WRITE and rid not in (_REG_TIMEOUT, _REG_CTRL_MODE)):
            self.malformed += 1  # unknown register, or one this model does not let be written
            return []
        reply = can.Message(arbitration_id=self.spec.host_id or 0, is_extended_id=False, dlc=8,
                            data=data[:4] + value_bytes, timestamp=t)
        return [] if self.silent else [reply]

    # ------------------------------------------------------------------ dynamics

    def advance(self, t: float, next_event: float | None = None) -> list[can.Message]:
        """Integrate to ``t`` [s].  Returns no frames: the motor only answers.

        ``next_event`` is :meth:`next_event` if the caller has just asked it [s].
        """
        deadline = self.next_event() if next_event is None else next_event
        if deadline <= t:
            self._integrate(max(self._t, deadline))
            self._cmd = None
            if self.layout is ReplyLayout.DAMIAO:
                self.enabled = False
                self.fault = DamiaoStatus.COMMUNICATION_LOST
        if t > self._t:
            self._integrate(t)
        return []

    def _integrate(self, t_end: float) -> None:
        """Advance the rotor to ``t_end`` [s] in sub-steps of at most ``max_step_s``
        (the command and the load cannot change on the way, so they are read once)."""
        m = self.model
        J = m.rotor_inertia_kg_m2
        b = m.viscous_friction_Nm_per_rad_s
        tmax = self.ranges.t_max_Nm
        h_max = m.max_step_s
        cmd = self._cmd if self.enabled else None
        t = self._t
        if cmd is None:
            while t < t_end:
                h = t_end - t
                h = h if h < h_max else h_max  # = min(max_step_s, t_end - t)
                self.torque_Nm = 0.0
                self.velocity_rad_s = 0.0  # static friction holds the rotor
                self.position_rad += self.velocity_rad_s * h
                t += h
            self._t = t
            return
        kp, kd = cmd.kp_Nm_per_rad, cmd.kd_Nm_s_per_rad
        p_cmd, v_cmd, tau_ff = cmd.position_rad, cmd.velocity_rad_s, cmd.torque_ff_Nm
        load, zero = self.load_torque_Nm, self.zero_offset_rad
        pos, vel, tau = self.position_rad, self.velocity_rad_s, self.torque_Nm
        while t < t_end:
            h = t_end - t
            h = h if h < h_max else h_max
            p_err = p_cmd - (pos - zero)
            # Backward Euler on the linear impedance: solve for the new velocity.
            rhs = J * vel + h * (kp * p_err + kd * v_cmd + tau_ff - load)
            v_new = rhs / (J + h * (kd + b) + h * h * kp)
            tau = kp * (p_err - h * v_new) + kd * (v_cmd - v_new) + tau_ff
            if tau > tmax or tau < -tmax:  # = abs(tau) > tmax
                tau = math.copysign(tmax, tau)
                v_new = vel + h * (tau - load - b * vel) / J
            vel = v_new
            pos += vel * h
            t += h
        self.position_rad, self.velocity_rad_s, self.torque_Nm = pos, vel, tau
        self._t = t
