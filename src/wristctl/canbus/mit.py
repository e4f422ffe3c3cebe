"""MIT mini-cheetah protocol codec (CubeMars AK, DAMIAO DM-J); pure functions, no I/O.

Frames (``docs/canbus.md``):

* special frames, sent to the motor's id: seven ``0xFF`` bytes then ``0xFC`` (enter
  motor mode), ``0xFD`` (exit), ``0xFE`` (set zero) and, DAMIAO only, ``0xFB``
  (clear error);
* command (host → motor, 8 bytes, big-endian bit packing): p 16 bit, v 12, kp 12,
  kd 12, t_ff 12.  Every 8-byte frame that is not a special frame of the motor's
  vendor is a command, ``FF×8`` included (every field at its maximum);
* reply (motor → host): an id byte, p 16, v 12, torque 12, then layout-specific
  bytes: CubeMars byte 6 the driver temperature (°C + 40) and byte 7 an error code
  (:class:`CubeMarsError`; older firmware sends 6 or 7 bytes), DAMIAO a status
  nibble in byte 0 and the MOS and rotor temperatures in bytes 6, 7.

Floats map linearly onto unsigned integers over per-model ranges
(:class:`MitRanges`, from ``config/mit_models.yaml``): p over [−P_MAX, P_MAX],
v over [−V_MAX, V_MAX], t over [−T_MAX, T_MAX], kp over [0, KP_MAX], kd over
[0, KD_MAX]; ``u = round((x − lo) · (2^bits − 1) / (hi − lo))`` and back
``x = lo + u · (hi − lo) / (2^bits − 1)``, so a value inside its range comes back
within half a step, ``(hi − lo) / (2 · (2^bits − 1))``.  The vendors' own code
(Katz's firmware, DAMIAO's host code) truncates instead; a frame logged here can
differ from a vendor tool's by one LSB (``docs/canbus.md``, Rounding).

A value outside its range is clamped to the range and the field is named in the
result's ``clamped`` tuple (the driver counts every clamp); NaN or infinities raise
:class:`ValueError`.  A command whose bytes would equal a special frame is nudged
one position LSB off it (reported in ``nudged``) or refused.  Units: rad and rad/s
at the motor output, N·m, N·m/rad, N·m·s/rad.
"""

from __future__ import annotations

import functools
import math
import struct
from dataclasses import dataclass
from enum import Enum, IntEnum

import can

MIT_ID_MAX = 0x7FF
"""Largest standard (11-bit) CAN id."""
CUBEMARS_ID_MAX = 0x7F
"""CubeMars / Katz-firmware motor and master ids are 0..127 (Katz's setup menu); the
reply carries the motor id in one byte."""
DAMIAO_REGISTER_ID = 0x7FF
"""Arbitration id of DAMIAO register frames (read 0x33, write 0x55, store 0xAA)."""
DAMIAO_ID_MAX = 0x7FE
"""DAMIAO ESC_ID / MST_ID registers take 0..0x7FF; 0x7FF is the register-frame id
every DAMIAO motor listens on, so it is no motor's and no host's id."""
SPECIAL_PREFIX = b"\xff" * 7
COMMAND_DLC = 8
"""Every MIT command and special frame carries 8 bytes."""
REPLY_DLC_MAX = 8
"""The longest MIT reply [bytes] (CubeMars 6–8, DAMIAO 8)."""
DAMIAO_REPLY_ID_MASK = 0x0F
"""A DAMIAO reply's byte 0 is ``status << 4 | (motor id & 0xF)``: only the id's low
nibble comes back."""
CUBEMARS_TEMPERATURE_OFFSET_C = 40
"""CubeMars reply byte 6 is the driver temperature + 40 °C (range −40..215 °C)."""


class SpecialCommand(IntEnum):
    """Last byte of the special frames (after seven 0xFF bytes)."""

    CLEAR_ERROR = 0xFB  # DAMIAO only
    ENTER_MOTOR_MODE = 0xFC
    EXIT_MOTOR_MODE = 0xFD
    SET_ZERO = 0xFE


class ReplyLayout(str, Enum):
    """How a vendor fills the reply around the common p/v/t fields.

    ``cubemars``: byte 0 is the motor id; byte 6 the driver temperature + 40 °C and
    byte 7 the error code (:class:`CubeMarsError`), both absent from older firmware's
    6-byte reply (a 7-byte reply has the temperature only).
    ``damiao``: byte 0 is ``status << 4 | (id & 0xF)``; byte 6 is the MOS temperature
    and byte 7 the rotor temperature [°C].
    """

    CUBEMARS = "cubemars"
    DAMIAO = "damiao"


class ZeroFrame(str, Enum):
    """When a model honours the set-zero frame (``FF×7 FE``).

    ``rest_only``: only outside motor mode, and the reply to it carries the state
    before the frame (Ben Katz's mini-cheetah firmware: the reply is packed before
    the frame is looked at, and the zero command is handled only in the menu state).
    ``any_mode``: in and out of motor mode; the reply carries the new zero (DAMIAO).
    """

    REST_ONLY = "rest_only"
    ANY_MODE = "any_mode"


# The special frames each vendor's firmware knows (every other 8-byte frame is a command).
_SPECIALS = {
    ReplyLayout.CUBEMARS: frozenset({SpecialCommand.ENTER_MOTOR_MODE,
                                     SpecialCommand.EXIT_MOTOR_MODE,
                                     SpecialCommand.SET_ZERO}),
    ReplyLayout.DAMIAO: frozenset(SpecialCommand),
}


def id_limit(layout: ReplyLayout | str) -> int:
    """Largest motor (and host) id of a vendor: 127 for CubeMars, 0x7FE for DAMIAO."""
    return CUBEMARS_ID_MAX if ReplyLayout(layout) is ReplyLayout.CUBEMARS else DAMIAO_ID_MAX


class DamiaoStatus(IntEnum):
    """DAMIAO status nibble (high 4 bits of reply byte 0)."""

    DISABLED = 0x0
    ENABLED = 0x1
    OVER_VOLTAGE = 0x8
    UNDER_VOLTAGE = 0x9
    OVER_CURRENT = 0xA
    MOS_OVER_TEMP = 0xB
    ROTOR_OVER_TEMP = 0xC
    COMMUNICATION_LOST = 0xD
    OVERLOAD = 0xE


DAMIAO_FAULTS = frozenset(DamiaoStatus) - {DamiaoStatus.DISABLED, DamiaoStatus.ENABLED}

DAMIAO_STATUS_TEXT: dict[DamiaoStatus, str] = {
    DamiaoStatus.DISABLED: "disabled",
    DamiaoStatus.ENABLED: "enabled",
    DamiaoStatus.OVER_VOLTAGE: "over voltage",
    DamiaoStatus.UNDER_VOLTAGE: "under voltage",
    DamiaoStatus.OVER_CURRENT: "over current",
    DamiaoStatus.MOS_OVER_TEMP: "MOS over temperature",
    DamiaoStatus.ROTOR_OVER_TEMP: "rotor over temperature",
    DamiaoStatus.COMMUNICATION_LOST: ("communication lost (CAN timeout); clear the error, "
                                      "then enable"),
    DamiaoStatus.OVERLOAD: "overload",
}


class CubeMarsError(IntEnum):
    """CubeMars AK error code (MIT-mode reply byte 7; AK manual, section 5.3)."""

    NONE = 0
    OVER_TEMPERATURE = 1
    OVER_CURRENT = 2
    OVER_VOLTAGE = 3
    UNDER_VOLTAGE = 4
    ENCODER_FAULT = 5
    PHASE_CURRENT_UNBALANCE = 6


CUBEMARS_ERROR_TEXT: dict[CubeMarsError, str] = {
    CubeMarsError.NONE: "no error",
    CubeMarsError.OVER_TEMPERATURE: "over temperature",
    CubeMarsError.OVER_CURRENT: "over current",
    CubeMarsError.OVER_VOLTAGE: "over voltage",
    CubeMarsError.UNDER_VOLTAGE: "under voltage",
    CubeMarsError.ENCODER_FAULT: "encoder fault",
    CubeMarsError.PHASE_CURRENT_UNBALANCE: "phase current unbalance (the hardware may be damaged)",
}


def describe_cubemars_error(code: int) -> str:
    """Text of a CubeMars error code, e.g. ``"error 2: over current"``."""
    try:
        text = CUBEMARS_ERROR_TEXT[CubeMarsError(code)]
    except ValueError:
        text = "unknown error code"
    return "no error" if code == 0 else f"error {int(code)}: {text}"


def describe_damiao_status(status: int) -> str:
    """Text of a DAMIAO status nibble, e.g. ``"OVER_CURRENT (over current)"``."""
    try:
        st = DamiaoStatus(status)
    except ValueError:
        return f"unknown status 0x{int(status):X}"
    return f"{st.name} ({DAMIAO_STATUS_TEXT[st]})"


@dataclass(frozen=True)
class MitRanges:
    """Per-model packing ranges (symmetric for p, v, t; from zero for kp, kd).

    Attributes
    ----------
    model : str
        e.g. ``"AK80-9"``.
    p_max_rad, v_max_rad_s, t_max_Nm : float
        P_MAX [rad], V_MAX [rad/s], T_MAX [N·m], all > 0.
    kp_max_Nm_per_rad, kd_max_Nm_s_per_rad : float
        KP_MAX, KD_MAX, > 0.
    reply_layout : ReplyLayout
    zero_frame : ZeroFrame or None
        When the set-zero frame is honoured; None takes the vendor default
        (CubeMars ``rest_only`` as Katz's firmware, DAMIAO ``any_mode``).
    """

    model: str
    p_max_rad: float
    v_max_rad_s: float
    t_max_Nm: float
    kp_max_Nm_per_rad: float
    kd_max_Nm_s_per_rad: float
    reply_layout: ReplyLayout
    zero_frame: ZeroFrame | None = None

    def __post_init__(self) -> None:
        for name in ("p_max_rad", "v_max_rad_s", "t_max_Nm", "kp_max_Nm_per_rad",
                     "kd_max_Nm_s_per_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        layout = ReplyLayout(self.reply_layout)
        object.__setattr__(self, "reply_layout", layout)
        if self.zero_frame is None:
            default = ZeroFrame.REST_ONLY if layout is ReplyLayout.CUBEMARS else ZeroFrame.ANY_MODE
            object.__setattr__(self, "zero_frame", default)
        else:
            object.__setattr__(self, "zero_frame", ZeroFrame(self.zero_frame))

    def field_range(self, field: str) -> tuple[float, float, int]:
        """Return ``(lo, hi, bits)`` of command/reply field ``field``."""
        table = {
            "position": (-self.p_max_rad, self.p_max_rad, 16),
            "velocity": (-self.v_max_rad_s, self.v_max_rad_s, 12),
            "kp": (0.0, self.kp_max_Nm_per_rad, 12),
            "kd": (0.0, self.kd_max_Nm_s_per_rad, 12),
            "torque": (-self.t_max_Nm, self.t_max_Nm, 12),
        }
        return table[field]

    def step(self, field: str) -> float:
        """Quantisation step of ``field`` (one LSB) in its unit."""
        lo, hi, bits = self.field_range(field)
        return (hi - lo) / ((1 << bits) - 1)


COMMAND_FIELDS = ("position", "velocity", "kp", "kd", "torque")


def float_to_uint(x: float, lo: float, hi: float, bits: int) -> tuple[int, bool]:
    """Map ``x`` onto ``bits``-bit unsigned over [lo, hi], rounding to nearest.

    Returns
    -------
    value : int
    clamped : bool
        True if ``x`` lay outside [lo, hi] and was clamped.

    Raises
    ------
    ValueError
        ``x`` is NaN or infinite.
    """
    if not math.isfinite(x):
        raise ValueError(f"value must be finite, got {x}")
    clamped = x < lo or x > hi
    x = min(max(x, lo), hi)
    top = (1 << bits) - 1
    return min(top, max(0, round((x - lo) * top / (hi - lo)))), clamped


def uint_to_float(u: int, lo: float, hi: float, bits: int) -> float:
    """Inverse of :func:`float_to_uint`."""
    top = (1 << bits) - 1
    if not 0 <= u <= top:
        raise ValueError(f"expected a {bits}-bit unsigned value, got {u}")
    return lo + u * (hi - lo) / top


def _check_id(motor_id: int) -> int:
    if isinstance(motor_id, bool) or not isinstance(motor_id, int):
        raise ValueError(f"motor_id must be an int, got {motor_id!r}")
    if not 0 <= motor_id <= MIT_ID_MAX:
        raise ValueError(f"motor_id must be in [0, {MIT_ID_MAX}], got {motor_id}")
    return motor_id


def _special(motor_id: int, cmd: SpecialCommand) -> can.Message:
    return can.Message(
        arbitration_id=_check_id(motor_id),
        is_extended_id=False,
        dlc=COMMAND_DLC,
        data=SPECIAL_PREFIX + bytes([int(cmd)]),
    )


def encode_enter(motor_id: int) -> can.Message:
    """Enter motor mode (enable): ``FF×7 FC``."""
    return _special(motor_id, SpecialCommand.ENTER_MOTOR_MODE)


def encode_exit(motor_id: int) -> can.Message:
    """Exit motor mode (disable): ``FF×7 FD``."""
    return _special(motor_id, SpecialCommand.EXIT_MOTOR_MODE)


def encode_set_zero(motor_id: int) -> can.Message:
    """Set the current position as zero: ``FF×7 FE`` (see :class:`ZeroFrame` for when)."""
    return _special(motor_id, SpecialCommand.SET_ZERO)


def encode_clear_error(motor_id: int) -> can.Message:
    """Clear a DAMIAO fault (e.g. COMMUNICATION_LOST): ``FF×7 FB``.

    The motor is left disabled; enter motor mode afterwards.  CubeMars firmware has
    no such frame (to it these bytes are a command).
    """
    return _special(motor_id, SpecialCommand.CLEAR_ERROR)


def special_command(data: bytes, layout: ReplyLayout | str) -> SpecialCommand | None:
    """The special frame ``data`` is to a motor of ``layout``, or None for a command."""
    if len(data) == 8 and data[:7] == SPECIAL_PREFIX and data[7] in _SPECIALS[ReplyLayout(layout)]:
        return SpecialCommand(data[7])
    return None


def decode_special(msg: can.Message) -> SpecialCommand:
    """Return which special frame ``msg`` is; ValueError if it is none.

    ``FF×8`` is no special frame: it is a command with every field at its maximum.
    """
    data = bytes(msg.data)
    if msg.dlc != COMMAND_DLC or len(data) != COMMAND_DLC or data[:7] != SPECIAL_PREFIX:
        raise ValueError(f"expected 8 bytes FF×7 then FB/FC/FD/FE, got {data.hex(' ')}")
    try:
        return SpecialCommand(data[7])
    except ValueError:
        raise ValueError(f"unknown special command byte 0x{data[7]:02X}") from None


@dataclass(frozen=True)
class MitCommand:
    """The five command fields [rad, rad/s, N·m/rad, N·m·s/rad, N·m]."""

    motor_id: int
    position_rad: float
    velocity_rad_s: float
    kp_Nm_per_rad: float
    kd_Nm_s_per_rad: float
    torque_ff_Nm: float


@dataclass(frozen=True)
class MitCommandEncoding:
    """An encoded command frame, the fields that were clamped and those nudged.

    ``nudged`` names the field moved one LSB so that the frame is not a special
    frame (only ever ``("position",)``).
    """

    message: can.Message
    clamped: tuple[str, ...]
    nudged: tuple[str, ...] = ()


ALIAS_POLICIES = ("nudge", "refuse")


def _pack_command(p: int, v: int, kp: int, kd: int, t: int) -> bytes:
    # 16 + 4 × 12 bits, big-endian: p(16) v(12) kp(12) kd(12) t(12).
    return _COMMAND_WORD.pack((p << 48) | (v << 36) | (kp << 24) | (kd << 12) | t)


_COMMAND_WORD = struct.Struct(">Q")


@functools.lru_cache(maxsize=64)
def _command_ranges(ranges: MitRanges) -> tuple[tuple[float, float, int], ...]:
    """``field_range`` of every command field, in :data:`COMMAND_FIELDS` order (once
    per model: the table is rebuilt on every ``field_range`` call)."""
    return tuple(ranges.field_range(n) for n in COMMAND_FIELDS)


def encode_command(
    motor_id: int,
    ranges: MitRanges,
    position_rad: float,
    velocity_rad_s: float,
    kp_Nm_per_rad: float,
    kd_Nm_s_per_rad: float,
    torque_ff_Nm: float,
    *,
    on_alias: str = "nudge",
) -> MitCommandEncoding:
    """Pack one MIT command.

    Parameters
    ----------
    motor_id : int
        The motor's CAN id.
    ranges : MitRanges
        The model's packing ranges.
    position_rad, velocity_rad_s : float
        Setpoint at the motor output [rad], [rad/s].
    kp_Nm_per_rad, kd_Nm_s_per_rad : float
        Stiffness and damping gains.
    torque_ff_Nm : float
        Feed-forward torque [N·m].
    on_alias : {"nudge", "refuse"}
        What to do with a command whose bytes are a special frame of the model's
        vendor (every field at its maximum but a torque that encodes to
        0xFFC..0xFFE, or 0xFFB for DAMIAO): lower the position by one LSB
        (0xFFFF → 0xFFFE, named in ``nudged``) or raise ValueError.

    Returns
    -------
    MitCommandEncoding
        The frame, the names of clamped fields (empty when all were in range) and of
        nudged fields.

    Raises
    ------
    ValueError
        A value is NaN or infinite, or the command aliases a special frame and
        ``on_alias == "refuse"``.
    """
    if on_alias not in ALIAS_POLICIES:
        raise ValueError(f"on_alias must be one of {ALIAS_POLICIES}, got {on_alias!r}")
    raw: list[int] = []
    clamped: list[str] = []
    values = (position_rad, velocity_rad_s, kp_Nm_per_rad, kd_Nm_s_per_rad, torque_ff_Nm)
    for name, x, (lo, hi, bits) in zip(COMMAND_FIELDS, values, _command_ranges(ranges),
                                       strict=True):
        if not math.isfinite(float(x)):
            raise ValueError(f"{name} must be finite, got {x}")
        u, was_clamped = float_to_uint(float(x), lo, hi, bits)
        raw.append(u)
        if was_clamped:
            clamped.append(name)
    data = _pack_command(*raw)
    nudged: tuple[str, ...] = ()
    alias = special_command(data, ranges.reply_layout)
    if alias is not None:
        if on_alias == "refuse":
            raise ValueError(
                f"command to motor {motor_id} encodes to {data.hex(' ').upper()}, the "
                f"{alias.name} frame of {ReplyLayout(ranges.reply_layout).value} firmware; "
                f"lower any field by one step"
            )
        raw[0] -= 1  # position 0xFFFF -> 0xFFFE: one position LSB, the least effect
        data = _pack_command(*raw)
        nudged = ("position",)
    msg = can.Message(arbitration_id=_check_id(motor_id), is_extended_id=False, dlc=COMMAND_DLC,
                      data=data)
    return MitCommandEncoding(msg, tuple(clamped), nudged)


def decode_command(msg: can.Message, ranges: MitRanges) -> MitCommand:
    """Unpack an MIT command frame (what a simulated motor receives).

    Every 8-byte data frame that is not a special frame of the model's vendor is a
    command, ``FF×8`` included.
    """
    data = bytes(msg.data)
    if msg.is_remote_frame or msg.dlc != COMMAND_DLC or len(data) != COMMAND_DLC:
        raise ValueError(f"expected an 8-byte MIT command data frame, got DLC {msg.dlc}")
    special = special_command(data, ranges.reply_layout)
    if special is not None:
        raise ValueError(f"this is the special {special.name} frame, not a command")
    p = (data[0] << 8) | data[1]
    v = (data[2] << 4) | (data[3] >> 4)
    kp = ((data[3] & 0xF) << 8) | data[4]
    kd = (data[5] << 4) | (data[6] >> 4)
    t = ((data[6] & 0xF) << 8) | data[7]
    out = [uint_to_float(u, *ranges.field_range(n)) for u, n in zip(
        (p, v, kp, kd, t), COMMAND_FIELDS, strict=True)]
    return MitCommand(msg.arbitration_id, *out)


@dataclass(frozen=True)
class MitReply:
    """A decoded reply.

    Attributes
    ----------
    motor_id : int
        From byte 0 (the low nibble only for the DAMIAO layout).
    position_rad, velocity_rad_s, torque_Nm : float
    status : DamiaoStatus or int or None
        DAMIAO status nibble; None for CubeMars.
    mos_temperature_C, rotor_temperature_C : float or None
        DAMIAO temperatures; None for CubeMars.
    temperature_C : float or None
        CubeMars driver temperature (byte 6 − 40); None in a 6-byte reply and for DAMIAO.
    error : CubeMarsError or int or None
        CubeMars error code (byte 7); None in a 6- or 7-byte reply and for DAMIAO.
    extra : bytes
        CubeMars bytes after the torque field, raw.
    """

    motor_id: int
    position_rad: float
    velocity_rad_s: float
    torque_Nm: float
    status: DamiaoStatus | int | None = None
    mos_temperature_C: float | None = None
    rotor_temperature_C: float | None = None
    extra: bytes = b""
    temperature_C: float | None = None
    error: CubeMarsError | int | None = None

    @property
    def faulted(self) -> bool:
        """The reply reports a fault (DAMIAO fault status or a non-zero CubeMars code)."""
        return self.status in DAMIAO_FAULTS or bool(self.error)


def reply_motor_id(msg: can.Message, layout: ReplyLayout) -> int:
    """Return the motor id a reply carries in byte 0 (without decoding the rest)."""
    if len(msg.data) < 1:
        raise ValueError("an MIT reply has at least 6 bytes, got 0")
    b0 = msg.data[0]
    return b0 & DAMIAO_REPLY_ID_MASK if ReplyLayout(layout) is ReplyLayout.DAMIAO else b0


def decode_reply(msg: can.Message, ranges: MitRanges) -> MitReply:
    """Decode a reply frame.

    Raises
    ------
    ValueError
        Remote frame, or a DLC other than 6–8 (CubeMars) or 8 (DAMIAO).
    """
    data = bytes(msg.data)
    layout = ReplyLayout(ranges.reply_layout)
    ok = (len(data) == 8) if layout is ReplyLayout.DAMIAO else (6 <= len(data) <= 8)
    if msg.is_remote_frame or not ok or msg.dlc != len(data):
        want = "8" if layout is ReplyLayout.DAMIAO else "6 to 8"
        raise ValueError(f"expected an MIT {layout.value} reply of DLC {want}, got DLC {msg.dlc}")
    p = (data[1] << 8) | data[2]
    v = (data[3] << 4) | (data[4] >> 4)
    t = ((data[4] & 0xF) << 8) | data[5]
    pos = uint_to_float(p, *ranges.field_range("position"))
    vel = uint_to_float(v, *ranges.field_range("velocity"))
    trq = uint_to_float(t, *ranges.field_range("torque"))
    if layout is ReplyLayout.DAMIAO:
        nibble = data[0] >> 4
        try:
            status: DamiaoStatus | int = DamiaoStatus(nibble)
        except ValueError:
            status = nibble
        return MitReply(data[0] & DAMIAO_REPLY_ID_MASK, pos, vel, trq, status, float(data[6]),
                        float(data[7]))
    temperature = (float(data[6] - CUBEMARS_TEMPERATURE_OFFSET_C) if len(data) >= 7 else None)
    error: CubeMarsError | int | None = None
    if len(data) == 8:
        try:
            error = CubeMarsError(data[7])
        except ValueError:
            error = data[7]
    return MitReply(data[0], pos, vel, trq, extra=data[6:], temperature_C=temperature,
                    error=error)


@dataclass(frozen=True)
class MitReplyEncoding:
    """An encoded reply (for simulated motors) and the fields that were clamped."""

    message: can.Message
    clamped: tuple[str, ...]


def encode_reply(
    host_id: int,
    motor_id: int,
    ranges: MitRanges,
    position_rad: float,
    velocity_rad_s: float,
    torque_Nm: float,
    *,
    status: int = DamiaoStatus.ENABLED,
    mos_temperature_C: float = 25,
    rotor_temperature_C: float = 25,
    temperature_C: float = 25,
    error: int = CubeMarsError.NONE,
    dlc: int = 8,
) -> MitReplyEncoding:
    """Pack a reply as a motor sends it (used by simulated motors and tests).

    Parameters
    ----------
    status, mos_temperature_C, rotor_temperature_C
        DAMIAO layout only: status nibble and temperatures [°C] (bytes 6, 7; 0..255).
    temperature_C, error
        CubeMars layout only: driver temperature [°C] (byte 6 = T + 40, −40..215) and
        error code (byte 7).
    dlc : int
        CubeMars layout only: 8 (current firmware), or 7 / 6 as older firmware sends.
    """
    layout = ReplyLayout(ranges.reply_layout)
    clamped = []
    raw = []
    for name, x in (("position", position_rad), ("velocity", velocity_rad_s),
                    ("torque", torque_Nm)):
        u, c = float_to_uint(float(x), *ranges.field_range(name))
        raw.append(u)
        if c:
            clamped.append(name)
    p, v, t = raw
    if layout is ReplyLayout.DAMIAO:
        if not (0 <= motor_id <= 0xF and 0 <= int(status) <= 0xF):
            raise ValueError("DAMIAO replies carry a 4-bit id and a 4-bit status")
        head = (int(status) << 4) | motor_id
        tail = bytes([_byte(mos_temperature_C), _byte(rotor_temperature_C)])
    else:
        if not 0 <= motor_id <= 0xFF:
            raise ValueError(f"CubeMars replies carry an 8-bit id, got {motor_id}")
        if dlc not in (6, 7, 8):
            raise ValueError(f"a CubeMars reply has 6, 7 or 8 bytes, got {dlc}")
        if not 0 <= int(error) <= 0xFF:
            raise ValueError(f"the CubeMars error code is one byte, got {error}")
        head = motor_id
        tail = bytes([_byte(temperature_C + CUBEMARS_TEMPERATURE_OFFSET_C), int(error)])[:dlc - 6]
    data = bytes([head, p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (t >> 8), t & 0xFF]) + tail
    msg = can.Message(arbitration_id=_check_id(host_id), is_extended_id=False,
                      dlc=len(data), data=data)
    return MitReplyEncoding(msg, tuple(clamped))


def _byte(x: float) -> int:
    """A temperature byte: rounded and clamped to 0..255."""
    return min(255, max(0, round(float(x))))
