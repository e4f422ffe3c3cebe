"""The drives as validated, frozen data (``config/motors.yaml``, ``config/mit_models.yaml``).

``motors.yaml`` names each motor, its protocol and address, its transmission
(capstan gear ratio or screw lead), sign, zero offset, limits in joint units and the
feedback it is expected to send.  ``mit_models.yaml`` holds the packing ranges of the
MIT-protocol motor models.  Both are validated once, at load, and every violation
raises :class:`~wristctl.errors.ConfigError` naming the file, the key and what is
allowed.  The joint ↔ motor conversion these numbers define is the
:class:`MotorSpec` methods (:meth:`MotorSpec.turns_from_joint` and its siblings),
documented in ``docs/canbus.md``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristctl.canbus.mit import MIT_ID_MAX, MitRanges, ReplyLayout, ZeroFrame, id_limit
from wristctl.canbus.odrive import ControlMode, InputMode
from wristctl.canbus.odrive.layout import NODE_ID_MAX
from wristctl.config._schema import (
    Where,
    as_float,
    as_int,
    as_list,
    as_mapping,
    as_str,
    as_vector,
    load_yaml,
)
from wristctl.paths import default_config_file

FloatArray = NDArray[np.float64]

PROTOCOLS = ("odrive", "mit")
TRANSMISSIONS = ("capstan", "screw")
CYCLIC_MESSAGES = ("heartbeat", "encoder_estimates", "iq", "torques", "error")
"""ODrive frames a drive may send on its own, at a configured rate (0 = off)."""


@dataclass(frozen=True)
class MotorSpec:
    """One drive and its transmission.

    Joint units are rad at the capstan (``transmission == "capstan"``) or m of nut
    travel (``"screw"``).  Motor turns on the wire::

        turns = sign · joint · turns_per_joint_unit + zero_offset_turns
        turns_per_joint_unit = gear_ratio / (2π)   (capstan)
                             = 1 / lead_m_per_rev   (screw)

    Attributes
    ----------
    name : str
    protocol : str
        ``"odrive"`` (CANSimple) or ``"mit"``.
    node_id : int
        ODrive node id (0..63) or MIT motor CAN id (CubeMars 0..127, DAMIAO 0..0x7FE).
    transmission : str
        ``"capstan"`` or ``"screw"``.
    gear_ratio : float or None
        Motor turns per capstan turn (capstan only).
    lead_m_per_rev : float or None
        Nut travel per motor turn [m] (screw only).
    sign : int
        +1 or −1: direction of a positive joint value in motor turns.
    zero_offset_turns : float
        Motor position [turns] at joint zero.
    position_min, position_max : float
        Joint position limits [rad or m].
    velocity_limit : float
        Joint speed limit [rad/s or m/s], > 0.
    current_limit_A : float or None
        Sent with ODrive Set_Limits at enable when given.
    feedback_timeout_s : float
        A motor whose newest position feedback is older than this is stale.
    watchdog_timeout_s : float
        The drive disarms when no command arrives for this long, as configured on the
        drive (ODrive ``axis.config.watchdog_timeout``; 0: no watchdog).  The loop must
        send at least two setpoints per window, which bounds ``--rate`` from below.
    cyclic_rates_hz : mapping str -> float
        ODrive cyclic messages and their rates [Hz] (0 = not sent); used for the
        bus-load budget and by ``bus-check``.
    host_id : int or None
        MIT only: arbitration id of the motor's replies (same range as ``node_id``).
    mit_model : MitRanges or None
        MIT only: the model's packing ranges.
    kp_Nm_per_rad, kd_Nm_s_per_rad : float or None
        MIT only: the gains sent with every command.
    """

    name: str
    protocol: str
    node_id: int
    transmission: str
    gear_ratio: float | None
    lead_m_per_rev: float | None
    sign: int
    zero_offset_turns: float
    position_min: float
    position_max: float
    velocity_limit: float
    current_limit_A: float | None
    feedback_timeout_s: float
    cyclic_rates_hz: Mapping[str, float] = field(default_factory=dict)
    watchdog_timeout_s: float = 0.0
    host_id: int | None = None
    mit_model: MitRanges | None = None
    kp_Nm_per_rad: float | None = None
    kd_Nm_s_per_rad: float | None = None

    @property
    def joint_unit(self) -> str:
        """``"rad"`` for a capstan, ``"m"`` for the screw."""
        return "rad" if self.transmission == "capstan" else "m"

    @cached_property  # read for every frame in the control tick
    def turns_per_joint_unit(self) -> float:
        """Motor turns per rad at the capstan, or per m of nut travel (> 0)."""
        if self.transmission == "capstan":
            assert self.gear_ratio is not None
            return self.gear_ratio / (2.0 * math.pi)
        assert self.lead_m_per_rev is not None
        return 1.0 / self.lead_m_per_rev

    # Joint units ↔ motor units (README *Conventions*, ``docs/canbus.md``).  Scalars in,
    # scalars out on the control tick's path; arrays elementwise.  The torque relation
    # is the ideal, lossless one (power in = power out).

    def turns_from_joint(self, joint: ArrayLike) -> float | FloatArray:
        """Motor position [turns] of joint position ``joint`` [rad or m]."""
        if isinstance(joint, float):
            return self.sign * self.turns_per_joint_unit * joint + self.zero_offset_turns
        q = np.asarray(joint, dtype=float)
        return _out(self.sign * self.turns_per_joint_unit * q + self.zero_offset_turns)

    def joint_from_turns(self, turns: ArrayLike) -> float | FloatArray:
        """Joint position [rad or m] of motor position ``turns``."""
        if isinstance(turns, float):
            return self.sign * (turns - self.zero_offset_turns) / self.turns_per_joint_unit
        t = np.asarray(turns, dtype=float)
        return _out(self.sign * (t - self.zero_offset_turns) / self.turns_per_joint_unit)

    def turns_s_from_joint_velocity(self, velocity: ArrayLike) -> float | FloatArray:
        """Motor velocity [rev/s] of joint velocity [rad/s or m/s] (the offset drops out)."""
        if isinstance(velocity, float):
            return self.sign * self.turns_per_joint_unit * velocity
        v = np.asarray(velocity, dtype=float)
        return _out(self.sign * self.turns_per_joint_unit * v)

    def joint_velocity_from_turns_s(self, turns_s: ArrayLike) -> float | FloatArray:
        """Joint velocity [rad/s or m/s] of motor velocity [rev/s]."""
        if isinstance(turns_s, float):
            return self.sign * turns_s / self.turns_per_joint_unit
        v = np.asarray(turns_s, dtype=float)
        return _out(self.sign * v / self.turns_per_joint_unit)

    def torque_from_effort(self, effort: ArrayLike) -> float | FloatArray:
        """Motor torque [N·m] that balances joint effort [N·m at the capstan or N]."""
        if isinstance(effort, float):
            return self.sign * effort / (TWO_PI * self.turns_per_joint_unit)
        e = np.asarray(effort, dtype=float)
        return _out(self.sign * e / (TWO_PI * self.turns_per_joint_unit))

    def effort_from_torque(self, torque_Nm: ArrayLike) -> float | FloatArray:
        """Joint effort [N·m at the capstan or N on the nut] of motor torque [N·m]."""
        if isinstance(torque_Nm, float):
            return self.sign * torque_Nm * TWO_PI * self.turns_per_joint_unit
        t = np.asarray(torque_Nm, dtype=float)
        return _out(self.sign * t * TWO_PI * self.turns_per_joint_unit)


TWO_PI = 2.0 * math.pi
"""One turn [rad]."""


def _out(x: FloatArray) -> float | FloatArray:
    return float(x) if x.ndim == 0 else x


@dataclass(frozen=True)
class MotorsConfig:
    """All drives on one bus.  Build with :func:`load_motors_config`.

    Attributes
    ----------
    source : str
    bitrate_bit_s : int
    max_bus_load : float
        The driver refuses to stream above this fraction of the bus (0 < x ≤ 1).
    send_attempts : int
        Tries per frame before a send failure becomes a CommunicationError.
    send_timeout_s : float
        Timeout passed to each ``bus.send`` (bounds the wait for transmit buffer space).
    enable_timeout_s : float
        Default wait for the heartbeats that confirm closed loop.
    control_mode, input_mode : ControlMode, InputMode
        Sent to every ODrive at enable.
    motors : tuple of MotorSpec
        In file order (the order of positional setpoint arrays).
    """

    source: str
    bitrate_bit_s: int
    max_bus_load: float
    send_attempts: int
    send_timeout_s: float
    enable_timeout_s: float
    control_mode: ControlMode
    input_mode: InputMode
    motors: tuple[MotorSpec, ...]

    @cached_property
    def names(self) -> tuple[str, ...]:
        """Motor names in file order."""
        return tuple(m.name for m in self.motors)

    def motor(self, name: str) -> MotorSpec:
        """Return the motor called ``name``."""
        for m in self.motors:
            if m.name == name:
                return m
        raise KeyError(f"no motor {name!r}; configured: {list(self.names)}")


# ----------------------------------------------------------------------------- MIT models


def load_mit_models(path: str | Path | None = None) -> dict[str, MitRanges]:
    """Load the MIT model ranges (built-in ``mit_models.yaml`` when ``path`` is None).

    Returns
    -------
    dict str -> MitRanges
        Keyed by model name.
    """
    data, where = load_yaml(default_config_file("mit_models.yaml") if path is None else path)
    return parse_mit_models(data, where)


def parse_mit_models(data: Any, where: Where) -> dict[str, MitRanges]:
    """Validate a parsed ``mit_models.yaml`` document."""
    top = as_mapping(data, where, required=("models",))
    models_w = where.key("models")
    out: dict[str, MitRanges] = {}
    for name, spec in as_mapping(top["models"], models_w, open_keys=True).items():
        w = models_w.key(name)
        spec = as_mapping(
            spec, w,
            required=("p_max_rad", "v_max_rad_s", "t_max_Nm", "kp_max_Nm_per_rad",
                      "kd_max_Nm_s_per_rad", "reply_layout"),
            optional=("zero_frame",),
        )
        out[name] = MitRanges(
            model=name,
            p_max_rad=as_float(spec["p_max_rad"], w.key("p_max_rad"), positive=True),
            v_max_rad_s=as_float(spec["v_max_rad_s"], w.key("v_max_rad_s"), positive=True),
            t_max_Nm=as_float(spec["t_max_Nm"], w.key("t_max_Nm"), positive=True),
            kp_max_Nm_per_rad=as_float(spec["kp_max_Nm_per_rad"], w.key("kp_max_Nm_per_rad"),
                                       positive=True),
            kd_max_Nm_s_per_rad=as_float(spec["kd_max_Nm_s_per_rad"],
                                         w.key("kd_max_Nm_s_per_rad"), positive=True),
            reply_layout=ReplyLayout(
                as_str(spec["reply_layout"], w.key("reply_layout"),
                       choices=[r.value for r in ReplyLayout])
            ),
            zero_frame=(ZeroFrame(as_str(spec["zero_frame"], w.key("zero_frame"),
                                         choices=[z.value for z in ZeroFrame]))
                        if "zero_frame" in spec else None),
        )
    if not out:
        raise models_w.error("at least one model is required")
    return out


# ----------------------------------------------------------------------------- motors


def load_motors_config(
    path: str | Path | None = None,
    mit_models_path: str | Path | None = None,
) -> MotorsConfig:
    """Load and validate the drive configuration.

    Parameters
    ----------
    path : str or Path, optional
        The motors file; the built-in ``motors.yaml`` when None.
    mit_models_path : str or Path, optional
        The MIT model ranges; the built-in ``mit_models.yaml`` when None.  Read only
        if a motor uses the MIT protocol.

    Raises
    ------
    ConfigError
        Naming the file, the key and what is allowed.
    """
    data, where = load_yaml(default_config_file("motors.yaml") if path is None else path)
    uses_mit = isinstance(data, Mapping) and any(
        isinstance(m, Mapping) and m.get("protocol") == "mit" for m in data.get("motors") or []
    )
    models = load_mit_models(mit_models_path) if uses_mit else {}
    return parse_motors_config(data, where, models)


def parse_motors_config(
    data: Any, where: Where, mit_models: Mapping[str, MitRanges] | None = None
) -> MotorsConfig:
    """Validate a parsed ``motors.yaml`` document (see :func:`load_motors_config`)."""
    top = as_mapping(data, where, required=("bus", "motors"), optional=("enable",))
    bus_w = where.key("bus")
    bus = as_mapping(
        top["bus"], bus_w, required=("bitrate_bit_s",),
        optional=("max_bus_load", "send_attempts", "send_timeout_s"),
    )
    enable_w = where.key("enable")
    enable = as_mapping(
        top.get("enable", {}), enable_w, optional=("timeout_s", "control_mode", "input_mode")
    )
    control_mode = ControlMode[as_str(
        enable.get("control_mode", "POSITION_CONTROL"), enable_w.key("control_mode"),
        choices=[m.name for m in ControlMode],
    )]
    if control_mode is not ControlMode.POSITION_CONTROL:
        # The driver streams Set_Input_Pos; any other mode would ignore it.
        raise enable_w.key("control_mode").error(
            "the driver streams position setpoints; only POSITION_CONTROL is supported"
        )
    input_mode = InputMode[as_str(
        enable.get("input_mode", "PASSTHROUGH"), enable_w.key("input_mode"),
        choices=[m.name for m in InputMode],
    )]
    motors_w = where.key("motors")
    items = as_list(top["motors"], motors_w, min_items=1)
    motors = tuple(
        _parse_motor(item, motors_w.key(i), mit_models or {}) for i, item in enumerate(items)
    )
    _check_unique(motors, motors_w)
    return MotorsConfig(
        source=where.source,
        bitrate_bit_s=as_int(bus["bitrate_bit_s"], bus_w.key("bitrate_bit_s"), low=10_000,
                             high=1_000_000),
        max_bus_load=as_float(bus.get("max_bus_load", 0.8), bus_w.key("max_bus_load"),
                              positive=True, high=1.0),
        send_attempts=as_int(bus.get("send_attempts", 3), bus_w.key("send_attempts"),
                             low=1, high=100),
        send_timeout_s=as_float(bus.get("send_timeout_s", 0.001), bus_w.key("send_timeout_s"),
                                positive=True, high=1.0),
        enable_timeout_s=as_float(enable.get("timeout_s", 1.0), enable_w.key("timeout_s"),
                                  positive=True, high=60.0),
        control_mode=control_mode,
        input_mode=input_mode,
        motors=motors,
    )


_COMMON_REQUIRED = ("name", "protocol", "node_id", "transmission", "sign",
                    "feedback_timeout_s")
_COMMON_OPTIONAL = ("zero_offset_turns", "watchdog_timeout_s")
_KIND_KEYS = {
    "capstan": ("gear_ratio", "position_limits_rad", "velocity_limit_rad_s"),
    "screw": ("lead_m_per_rev", "position_limits_m", "velocity_limit_m_s"),
}
_PROTOCOL_REQUIRED = {"odrive": (), "mit": ("host_id", "model", "kp_Nm_per_rad",
                                           "kd_Nm_s_per_rad")}
_PROTOCOL_OPTIONAL = {"odrive": ("current_limit_A", "cyclic_rates_hz"), "mit": ()}


def _parse_motor(value: Any, w: Where, mit_models: Mapping[str, MitRanges]) -> MotorSpec:
    # Read the discriminating keys first so the allowed-key list is exact.
    pre = as_mapping(value, w, open_keys=True)
    for k in ("protocol", "transmission"):
        if k not in pre:
            raise w.error(f"missing required key(s) {[k]}")
    protocol = as_str(pre["protocol"], w.key("protocol"), choices=PROTOCOLS)
    kind = as_str(pre["transmission"], w.key("transmission"), choices=TRANSMISSIONS)
    spec = as_mapping(
        value, w,
        required=_COMMON_REQUIRED + _KIND_KEYS[kind] + _PROTOCOL_REQUIRED[protocol],
        optional=_COMMON_OPTIONAL + _PROTOCOL_OPTIONAL[protocol],
    )
    gear_key, limits_key, vel_key = _KIND_KEYS[kind]
    name = as_str(spec["name"], w.key("name"))
    # MIT ids are checked against the vendor's range once the model is known.
    id_max = NODE_ID_MAX if protocol == "odrive" else MIT_ID_MAX
    node_id = as_int(spec["node_id"], w.key("node_id"), low=0, high=id_max)
    sign = as_int(spec["sign"], w.key("sign"), low=-1, high=1)
    if sign == 0:
        raise w.key("sign").error("must be +1 or -1, got 0")
    ratio = as_float(spec[gear_key], w.key(gear_key), positive=True)
    lo, hi = as_vector(spec[limits_key], w.key(limits_key), 2)
    if not lo < hi:
        raise w.key(limits_key).error(f"expected [min, max] with min < max, got [{lo}, {hi}]")
    cyclic = _parse_cyclic(spec.get("cyclic_rates_hz", {}), w.key("cyclic_rates_hz"),
                           protocol)
    motor = MotorSpec(
        name=name,
        protocol=protocol,
        node_id=node_id,
        transmission=kind,
        gear_ratio=ratio if kind == "capstan" else None,
        lead_m_per_rev=ratio if kind == "screw" else None,
        sign=sign,
        zero_offset_turns=as_float(spec.get("zero_offset_turns", 0.0),
                                   w.key("zero_offset_turns")),
        position_min=lo,
        position_max=hi,
        velocity_limit=as_float(spec[vel_key], w.key(vel_key), positive=True),
        current_limit_A=(as_float(spec["current_limit_A"], w.key("current_limit_A"),
                                  positive=True) if "current_limit_A" in spec else None),
        feedback_timeout_s=as_float(spec["feedback_timeout_s"], w.key("feedback_timeout_s"),
                                    positive=True, high=10.0),
        cyclic_rates_hz=cyclic,
        watchdog_timeout_s=as_float(spec.get("watchdog_timeout_s", 0.0),
                                    w.key("watchdog_timeout_s"), low=0.0, high=60.0),
    )
    heartbeat_hz = cyclic.get("heartbeat", 0.0)
    if motor.watchdog_timeout_s > 0.0 and heartbeat_hz > 0.0 \
            and 1.0 / heartbeat_hz >= motor.watchdog_timeout_s:
        # Entering closed loop starts the drive's watchdog; the host streams only once
        # a heartbeat has confirmed closed loop, which can take a heartbeat period.
        raise w.key("watchdog_timeout_s").error(
            f"{motor.watchdog_timeout_s:g} s expires before the heartbeat that confirms "
            f"closed loop can arrive (every {1.0 / heartbeat_hz:g} s at cyclic_rates_hz."
            f"heartbeat {heartbeat_hz:g} Hz): make the heartbeat period shorter than the "
            "watchdog timeout")
    if protocol == "mit":
        motor = _with_mit(motor, spec, w, mit_models)
    return motor


def _parse_cyclic(value: Any, w: Where, protocol: str) -> dict[str, float]:
    if protocol != "odrive":
        return {}
    spec = as_mapping(value, w, optional=CYCLIC_MESSAGES)
    rates = {k: as_float(spec.get(k, 0.0), w.key(k), nonnegative=True, high=10_000.0)
             for k in CYCLIC_MESSAGES}
    if rates["encoder_estimates"] <= 0.0:
        raise w.key("encoder_estimates").error(
            "must be > 0 Hz: the driver gets positions only from the cyclic encoder message"
        )
    return rates


def _with_mit(motor: MotorSpec, spec: Mapping[str, Any], w: Where,
              mit_models: Mapping[str, MitRanges]) -> MotorSpec:
    model_name = as_str(spec["model"], w.key("model"), choices=sorted(mit_models))
    model = mit_models[model_name]
    _check_mit_id(motor.node_id, model, w.key("node_id"), "motor")
    kp = as_float(spec["kp_Nm_per_rad"], w.key("kp_Nm_per_rad"), nonnegative=True,
                  high=model.kp_max_Nm_per_rad)
    kd = as_float(spec["kd_Nm_s_per_rad"], w.key("kd_Nm_s_per_rad"), nonnegative=True,
                  high=model.kd_max_Nm_s_per_rad)
    host_id = as_int(spec["host_id"], w.key("host_id"), low=0, high=MIT_ID_MAX)
    _check_mit_id(host_id, model, w.key("host_id"), "host")
    if host_id == motor.node_id:
        raise w.key("host_id").error(f"must differ from node_id ({motor.node_id})")
    # The whole joint range must be representable on the wire, or positions would clamp.
    k = motor.turns_per_joint_unit * 2.0 * math.pi
    ends = [abs(motor.sign * x * k + motor.zero_offset_turns * 2.0 * math.pi)
            for x in (motor.position_min, motor.position_max)]
    if max(ends) > model.p_max_rad:
        raise w.error(
            f"the position limits map to ±{max(ends):.4g} rad at the motor, beyond the "
            f"{model_name} range ±{model.p_max_rad} rad"
        )
    if motor.velocity_limit * k > model.v_max_rad_s:
        raise w.error(
            f"the velocity limit maps to {motor.velocity_limit * k:.4g} rad/s at the motor, "
            f"beyond the {model_name} range ±{model.v_max_rad_s} rad/s"
        )
    return replace(motor, host_id=host_id, mit_model=model, kp_Nm_per_rad=kp,
                   kd_Nm_s_per_rad=kd)


_VENDOR = {ReplyLayout.CUBEMARS: "CubeMars", ReplyLayout.DAMIAO: "DAMIAO"}
_WHY = {
    ReplyLayout.CUBEMARS: "the firmware takes ids 0..127 and the reply carries the motor id "
                          "in one byte",
    ReplyLayout.DAMIAO: "the ESC_ID/MST_ID registers take 0..0x7FF and 0x7FF is the "
                        "register-frame id every DAMIAO motor listens on",
}


def _check_mit_id(value: int, model: MitRanges, w: Where, what: str) -> None:
    layout = ReplyLayout(model.reply_layout)
    high = id_limit(layout)
    if not 0 <= value <= high:
        raise w.error(
            f"{_VENDOR[layout]} ({model.model}) {what} ids are 0..{high} (0x{high:03X}), got "
            f"{value} (0x{value:03X}): {_WHY[layout]}"
        )


def _check_unique(motors: tuple[MotorSpec, ...], w: Where) -> None:
    names = [m.name for m in motors]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise w.error(f"motor names must be unique; repeated: {dup}")
    # Every arbitration id a motor uses must belong to it alone.
    owner: dict[int, str] = {}
    for i, m in enumerate(motors):
        if m.protocol == "odrive":
            ids = range(m.node_id << 5, (m.node_id << 5) + 32)
        else:
            assert m.host_id is not None
            ids = [m.node_id]
        for a in ids:
            if a in owner and owner[a] != m.name:
                raise w.key(i).key("node_id").error(
                    f"arbitration id 0x{a:03X} of {m.name} is also used by {owner[a]}"
                )
            owner[a] = m.name
    # Replies of MIT motors come on their host id: no motor may use it.
    for i, m in enumerate(motors):
        if m.protocol == "mit" and m.host_id in owner:
            raise w.key(i).key("host_id").error(
                f"host id 0x{m.host_id:03X} is an arbitration id of {owner[m.host_id]}"
            )
    # Replies sharing a host id are told apart by byte 0 alone: the whole id for
    # CubeMars, its low nibble for DAMIAO.  They must be of one layout and distinct.
    seen: dict[tuple[int, int], str] = {}
    layouts: dict[int, tuple[ReplyLayout, str]] = {}
    for i, m in enumerate(motors):
        if m.protocol != "mit":
            continue
        assert m.host_id is not None and m.mit_model is not None
        layout = ReplyLayout(m.mit_model.reply_layout)
        first = layouts.setdefault(m.host_id, (layout, m.name))
        if first[0] is not layout:
            raise w.key(i).key("host_id").error(
                f"host id 0x{m.host_id:03X} is shared with {first[1]}, a {first[0].value} motor; "
                f"{layout.value} and {first[0].value} replies cannot be told apart on one id"
            )
        key = (m.host_id, m.node_id & 0x0F if layout is ReplyLayout.DAMIAO else m.node_id)
        if key in seen:
            raise w.key(i).key("node_id").error(
                f"node id 0x{m.node_id:03X} has the same low 4 bits as {seen[key]}'s on host id "
                f"0x{m.host_id:03X}: DAMIAO replies carry only those bits, so the two "
                f"cannot be told apart"
            )
        seen[key] = m.name
