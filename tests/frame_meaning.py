"""Compare CAN frame logs by what their bytes mean, not by their last bits.

A reference frame log pins a simulated run frame by frame.  Its integers, enums,
flags, ids, DLCs and the order of the frames are exact on every machine; its floats
are not: a setpoint or a feedback value is computed through numpy, BLAS and the
compiled statics kernel, whose last bits depend on the CPU, the BLAS kernels, fused
multiply-adds and the libm.  So every frame is decoded with the project's codecs and
each field is compared by its kind:

* integers, enums, flags, booleans, ids, DLCs and undecoded bytes: exactly;
* an IEEE float32 field: within :data:`F32_ABS_TOL` of its unit plus one float32 ULP
  at the larger magnitude.  Two float64 values within the absolute tolerance round to
  float32 values at most that far apart (rounding to nearest moves each by at most
  half an ULP of its binade), so the check holds however the float64 was computed,
  and a near-zero setpoint (``1e-17`` rev on one CPU, ``5e-18`` on another) passes;
* a fixed-point field (ODrive's feed-forward ``int16 × 0.001``, every MIT field):
  within one LSB of the protocol, the most a last-bit difference can move a rounding;
* a frame time: within :data:`TIME_TOL_S` (the ASC log prints microseconds).

A real change of behaviour (a missing, extra or reordered frame, another command, a
state, or a setpoint off by more than rounding) still differs.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import can
import numpy as np

from wristctl.canbus import mit
from wristctl.canbus.odrive import Command, commands, feedback, layout
from wristctl.config.motors import MotorsConfig

#: Absolute tolerance of a float32 field in its own unit (rev, rev/s, A, N·m): far
#: below any resolution of the drives (an ODrive encoder count is 6e-5 rev) and far
#: above what the last bits of a float64 computation can move.
F32_ABS_TOL = 1e-9
#: Tolerance of a frame's time stamp [s].
TIME_TOL_S = 1e-6


@dataclass(frozen=True)
class LoggedFrame:
    """One frame of a log, as written (``line`` is its 0-based line number)."""

    line: int
    t_s: float
    direction: str  # "rx" or "tx", as seen by the log's owner
    arbitration_id: int
    is_extended_id: bool
    is_remote_frame: bool
    dlc: int
    data: bytes

    def message(self) -> can.Message:
        return can.Message(arbitration_id=self.arbitration_id, is_extended_id=self.is_extended_id,
                           is_remote_frame=self.is_remote_frame, dlc=self.dlc, data=self.data)


def parse_asc_line(number: int, line: str) -> LoggedFrame | None:
    """A python-can ASC frame line (``t channel id Rx|Tx d|r dlc bytes…``), or None
    for a header or event line."""
    tokens = line.split()
    if len(tokens) < 6 or tokens[3] not in ("Rx", "Tx") or tokens[4] not in ("d", "r"):
        return None
    ident = tokens[2]
    extended = ident.endswith("x")
    dlc = int(tokens[5], 16)
    remote = tokens[4] == "r"
    data = b"" if remote else bytes(int(b, 16) for b in tokens[6:6 + dlc])
    return LoggedFrame(number, float(tokens[0]), tokens[3].lower(),
                       int(ident.rstrip("x"), 16), extended, remote, dlc, data)


def parse_wrist_line(number: int, line: str) -> LoggedFrame:
    """A line of the virtual wrist's own frame log (``t dir id ER dlc hex``)."""
    t, direction, ident, flags, dlc, *data = line.split()
    return LoggedFrame(number, float(t), direction, int(ident, 16), flags[0] == "1",
                       flags[1] == "1", int(dlc), bytes.fromhex(data[0]) if data else b"")


@dataclass(frozen=True)
class Field:
    """One compared quantity of a frame: ``tol`` 0 means exact."""

    name: str
    value: object
    tol: float = 0.0
    float32: bool = False


def _f32_ulp(x: float) -> float:
    return float(np.spacing(np.float32(abs(x)))) if math.isfinite(x) else 0.0


def _fields_equal(a: Field, b: Field) -> bool:
    if a.name != b.name:
        return False
    if a.tol == 0.0:
        return a.value == b.value
    x, y = float(a.value), float(b.value)  # type: ignore[arg-type]
    if not (math.isfinite(x) and math.isfinite(y)):
        return x == y or (math.isnan(x) and math.isnan(y))
    slack = max(_f32_ulp(x), _f32_ulp(y)) if a.float32 else 0.0
    return abs(x - y) <= a.tol + slack


def _f32(name: str, value: float) -> Field:
    return Field(name, value, F32_ABS_TOL, float32=True)


def _dataclass_fields(decoded: object, tolerances: dict[str, Callable[[str, float], Field]]
                      ) -> tuple[Field, ...]:
    out = []
    for f in dataclasses.fields(decoded):  # type: ignore[arg-type]
        value = getattr(decoded, f.name)
        out.append(tolerances[f.name](f.name, value) if f.name in tolerances
                   else Field(f.name, value))
    return tuple(out)


def _ff(name: str, value: float) -> Field:
    return Field(name, value, layout.FF_SCALE * (1 + 1e-9))


_ODRIVE: dict[Command, tuple[Callable[[can.Message], object],
                             dict[str, Callable[[str, float], Field]]]] = {
    Command.HEARTBEAT: (feedback.decode_heartbeat, {}),
    Command.GET_ERROR: (feedback.decode_error_status, {}),
    Command.SET_AXIS_STATE: (commands.decode_set_axis_state, {}),
    Command.SET_CONTROLLER_MODE: (commands.decode_set_controller_mode, {}),
    Command.CLEAR_ERRORS: (commands.decode_clear_errors, {}),
    Command.ESTOP: (commands.decode_estop, {}),
    Command.SET_INPUT_POS: (commands.decode_set_input_pos,
                            {"position_rev": _f32, "velocity_ff_rev_s": _ff,
                             "torque_ff_Nm": _ff}),
    Command.GET_ENCODER_ESTIMATES: (feedback.decode_encoder_estimates,
                                    {"position_rev": _f32, "velocity_rev_s": _f32}),
    Command.GET_IQ: (feedback.decode_iq, {"iq_setpoint_A": _f32, "iq_measured_A": _f32}),
    Command.GET_TORQUES: (feedback.decode_torques,
                          {"torque_target_Nm": _f32, "torque_estimate_Nm": _f32}),
    Command.SET_LIMITS: (commands.decode_set_limits,
                         {"velocity_limit_rev_s": _f32, "current_limit_A": _f32}),
}


def _mit_fields(decoded: object, ranges: mit.MitRanges, names: Iterable[str]
                ) -> tuple[Field, ...]:
    out: list[Field] = []
    steps = {"position_rad": "position", "velocity_rad_s": "velocity", "kp_Nm_per_rad": "kp",
             "kd_Nm_s_per_rad": "kd", "torque_Nm": "torque", "torque_ff_Nm": "torque"}
    for f in dataclasses.fields(decoded):  # type: ignore[arg-type]
        value = getattr(decoded, f.name)
        if f.name in names and f.name in steps:
            out.append(Field(f.name, value, ranges.step(steps[f.name]) * (1 + 1e-9)))
        else:
            out.append(Field(f.name, value))
    return tuple(out)


class FrameMeaning:
    """Decodes frames of a rig with the project's codecs (``motors`` says which id is
    which drive and protocol)."""

    def __init__(self, motors: MotorsConfig) -> None:
        self._odrive_nodes = {m.node_id for m in motors.motors if m.protocol == "odrive"}
        self._mit_by_id = {m.node_id: m for m in motors.motors if m.protocol == "mit"}
        self._mit_by_host: dict[int, list] = {}
        for m in self._mit_by_id.values():
            self._mit_by_host.setdefault(m.host_id, []).append(m)

    def decode(self, frame: LoggedFrame) -> tuple[str, tuple[Field, ...]]:
        """``(kind, fields)`` of one frame: the kind is compared exactly, each field by
        its own rule."""
        msg = frame.message()
        head = (f"{frame.direction} id=0x{frame.arbitration_id:X} ext={frame.is_extended_id} "
                f"rtr={frame.is_remote_frame} dlc={frame.dlc}")
        raw = (Field("data", frame.data),)
        if frame.is_extended_id or frame.is_remote_frame:
            return head, raw
        mit_motor = self._mit_by_id.get(frame.arbitration_id)
        if mit_motor is not None and frame.dlc == mit.COMMAND_DLC:
            ranges = mit_motor.mit_model
            special = mit.special_command(frame.data, ranges.reply_layout)
            if special is not None:
                return f"{head} MIT {special.name}", ()
            return f"{head} MIT command", _mit_fields(
                mit.decode_command(msg, ranges), ranges,
                ("position_rad", "velocity_rad_s", "kp_Nm_per_rad", "kd_Nm_s_per_rad",
                 "torque_ff_Nm"))
        for m in self._mit_by_host.get(frame.arbitration_id, ()):
            ranges = m.mit_model
            if frame.data and mit.reply_motor_id(msg, ranges.reply_layout) == (
                    m.node_id & mit.DAMIAO_REPLY_ID_MASK
                    if ranges.reply_layout == mit.ReplyLayout.DAMIAO else m.node_id):
                return f"{head} MIT reply of {m.name}", _mit_fields(
                    mit.decode_reply(msg, ranges), ranges,
                    ("position_rad", "velocity_rad_s", "torque_Nm"))
        node, cmd_id = layout.split_arbitration_id(frame.arbitration_id)
        if node in self._odrive_nodes:
            try:
                cmd = Command(cmd_id)
            except ValueError:
                return head, raw
            if cmd in _ODRIVE and frame.dlc > 0:
                decoder, tolerances = _ODRIVE[cmd]
                return f"{head} ODrive {cmd.name}", _dataclass_fields(decoder(msg), tolerances)
        return head, raw


def differences(got: Sequence[str], want: Sequence[str], meaning: FrameMeaning,
                parse: Callable[[int, str], LoggedFrame | None], *, limit: int = 5
                ) -> list[str]:
    """Where the log ``got`` means something else than the reference ``want``.

    Returns up to ``limit`` descriptions (line, field, both values); empty when the
    logs agree.  Lines that are not frames compare exactly.
    """
    out: list[str] = []
    for i, (g, w) in enumerate(zip(got, want, strict=False)):
        fg, fw = parse(i, g), parse(i, w)
        if fg is None or fw is None:
            if g != w:
                out.append(f"line {i}: {g!r} != {w!r}")
        else:
            out.extend(_frame_differences(i, fg, fw, meaning, g, w))
        if len(out) >= limit:
            return out[:limit]
    if len(got) != len(want):
        out.append(f"{len(got)} lines, the reference has {len(want)}")
    return out[:limit]


def _frame_differences(i: int, fg: LoggedFrame, fw: LoggedFrame, meaning: FrameMeaning,
                       g: str, w: str) -> list[str]:
    if abs(fg.t_s - fw.t_s) > TIME_TOL_S:
        return [f"line {i}: time {fg.t_s} s != {fw.t_s} s\n got  {g}\n want {w}"]
    kind_g, fields_g = meaning.decode(fg)
    kind_w, fields_w = meaning.decode(fw)
    if kind_g != kind_w or len(fields_g) != len(fields_w):
        return [f"line {i}: {kind_g} != {kind_w}\n got  {g}\n want {w}"]
    return [f"line {i} ({kind_g}): {a.name} {a.value!r} != {b.value!r} (tolerance {b.tol:g})"
            f"\n got  {g}\n want {w}"
            for a, b in zip(fields_g, fields_w, strict=True) if not _fields_equal(a, b)][:1]
