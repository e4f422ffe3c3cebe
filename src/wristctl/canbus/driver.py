"""The motor driver: the three drives of ``config/motors.yaml`` over any ``can.BusABC``.

The driver is a thin layer over the pure codecs (:mod:`~wristctl.canbus.odrive`,
:mod:`~wristctl.canbus.mit`) and the joint ↔ motor conversion
(:mod:`~wristctl.canbus.units`).  It holds no bus of its own: the caller opens the
bus (in a ``with`` block) and passes it in.

Two layers:

* a **non-blocking core** a controller on a simulated clock can drive:
  :meth:`MotorDriver.handle` parses one received frame, :meth:`~MotorDriver.poll`
  drains the bus with ``recv(timeout=0)``, :meth:`~MotorDriver.request_enable` and
  :meth:`~MotorDriver.enable_status` split the enable sequence,
  :meth:`~MotorDriver.send_setpoints` streams one cycle, :meth:`~MotorDriver.state`
  returns per-motor :class:`MotorState` stamped by the injectable ``clock``;
* **blocking conveniences** (:meth:`~MotorDriver.enable`, :meth:`~MotorDriver.listen`)
  that wait only inside ``bus.recv(timeout=...)``, never ``time.sleep``.  Their
  deadlines are wall-clock (``time.monotonic``) because ``recv`` blocks in wall time,
  whatever clock stamps the state.

Malformed or unexpected frames are counted in :class:`DriverCounters` and ignored;
they are never fatal.  A send that fails with ``can.CanOperationError`` (which is
what python-can raises for a full transmit buffer) or ``can.CanTimeoutError`` is
retried up to ``send_attempts`` times, each bounded by ``send_timeout_s``, then
raised as :class:`~wristctl.errors.CommunicationError` carrying the underlying error.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import can
import numpy as np

from wristctl.canbus import mit, odrive
from wristctl.canbus.busload import FrameSpec, bus_load, max_rate_for_load
from wristctl.canbus.endpoints import EndpointTable, load_endpoints
from wristctl.canbus.odrive import AxisError, AxisState, Command
from wristctl.canbus.units import (
    TWO_PI,
    joint_effort_from_motor_torque,
    joint_from_motor_turns,
    joint_velocity_from_motor_turns_s,
    motor_torque_from_joint_effort,
    motor_turns_from_joint,
    motor_turns_s_from_joint_velocity,
)
from wristctl.config.motors import MotorsConfig, MotorSpec
from wristctl.errors import CommunicationError, DriveFault, InputError

# The first heartbeat after a request may have left the drive before the request
# arrived; only later ones are evidence.
_HEARTBEATS_BEFORE_VERDICT = 2

class BusLoadError(CommunicationError):
    """Streaming at the requested rate would load the bus above the configured limit.

    Attributes
    ----------
    load : float
        Worst-case load at ``rate_hz`` (fraction of the bus).
    limit : float
        The configured ``max_bus_load``.
    rate_hz : float
        The requested loop rate.
    max_rate_hz : float
        The highest loop rate that fits under ``limit``.
    """

    def __init__(self, load: float, limit: float, rate_hz: float, max_rate_hz: float,
                 bitrate: int) -> None:
        self.load = load
        self.limit = limit
        self.rate_hz = rate_hz
        self.max_rate_hz = max_rate_hz
        super().__init__(
            f"refusing to stream at {rate_hz:g} Hz: worst-case bus load {load:.1%} exceeds "
            f"the limit {limit:.0%} at {bitrate} bit/s; at most {math.floor(max_rate_hz):d} Hz fits"
        )


class LoopRateError(InputError):
    """A loop rate the drives or the bus cannot work at (checked before any frame is sent).

    Attributes
    ----------
    rate_hz : float
        The rate asked for.
    min_rate_hz, max_rate_hz : float
        The allowed range: the drives' watchdogs need at least ``min_rate_hz``, the
        bus load limit allows at most ``max_rate_hz``.
    """

    def __init__(self, rate_hz: float, min_rate_hz: float, max_rate_hz: float,
                 why: str) -> None:
        self.rate_hz = rate_hz
        self.min_rate_hz = min_rate_hz
        self.max_rate_hz = max_rate_hz
        super().__init__(f"loop rate {rate_hz:g} Hz: {why}; allowed: {min_rate_hz:g} .. "
                         f"{math.floor(max_rate_hz):d} Hz")


# Setpoints per watchdog window: one late cycle must not disarm a drive.
_CYCLES_PER_WATCHDOG = 2


def stream_schedule(config: MotorsConfig) -> tuple[list[FrameSpec], list[tuple[float, FrameSpec]]]:
    """Frames per control cycle and cyclic background frames ``(rate_hz, frame)``.

    Pure: the bus budget of streaming to ``config``'s motors, known before any bus opens.
    """
    per_cycle: list[FrameSpec] = []
    background: list[tuple[float, FrameSpec]] = []
    for m in config.motors:
        if m.protocol == "odrive":
            per_cycle.append(FrameSpec(odrive.DLC[Command.SET_INPUT_POS]))
            for kind, rate in m.cyclic_rates_hz.items():
                if rate > 0.0:
                    dlc = odrive.DLC[odrive.CYCLIC_COMMANDS[kind]]
                    background.append((rate, FrameSpec(dlc)))
        else:
            per_cycle.append(FrameSpec(mit.COMMAND_DLC))
            per_cycle.append(FrameSpec(mit.REPLY_DLC_MAX))  # its reply
    return per_cycle, background


def loop_rate_range(config: MotorsConfig) -> tuple[float, float]:
    """The loop rates [Hz] streaming to ``config``'s motors can run at.

    Returns
    -------
    min_rate_hz : float
        ``2 / watchdog_timeout_s`` of the strictest drive (0 when no drive has a
        watchdog): two setpoints per watchdog window.
    max_rate_hz : float
        The highest rate whose worst-case bus load stays within ``max_bus_load``.
    """
    frames, background = stream_schedule(config)
    high = max_rate_for_load(frames, config.bitrate_bit_s, config.max_bus_load,
                             background=background)
    watchdogs = [m.watchdog_timeout_s for m in config.motors if m.watchdog_timeout_s > 0.0]
    low = _CYCLES_PER_WATCHDOG / min(watchdogs) if watchdogs else 0.0
    return low, high


def check_loop_rate(config: MotorsConfig, rate_hz: float) -> float:
    """Refuse a loop rate before anything is sent; returns the worst-case bus load.

    Raises
    ------
    LoopRateError
        ``rate_hz`` is not finite and positive, too slow for a drive's watchdog, or
        loads the bus above ``max_bus_load``; the message gives the allowed range.
    """
    r = float(rate_hz)
    low, high = loop_rate_range(config)
    if not (math.isfinite(r) and r > 0.0):
        raise LoopRateError(r, low, high, "must be a finite number > 0")
    frames, background = stream_schedule(config)
    load = bus_load(r, frames, config.bitrate_bit_s, background=background)
    if load > config.max_bus_load:
        raise LoopRateError(
            r, low, high, f"worst-case bus load {load:.1%} exceeds max_bus_load "
            f"{config.max_bus_load:.0%} at {config.bitrate_bit_s} bit/s ({config.source})")
    if r < low:
        strict = min((m for m in config.motors if m.watchdog_timeout_s > 0.0),
                     key=lambda m: m.watchdog_timeout_s)
        window = strict.watchdog_timeout_s
        raise LoopRateError(
            r, low, high, f"{strict.name}'s watchdog_timeout_s {window:g} s needs a setpoint "
            f"at least every {window / _CYCLES_PER_WATCHDOG:g} s ({config.source})")
    return load


@dataclass
class DriverCounters:
    """Counts of everything the driver ignored, retried or clamped.

    Attributes
    ----------
    frames_received : int
        Every frame passed to :meth:`MotorDriver.handle`.
    unknown_id : int
        Extended ids, ids of no configured motor, unknown command ids.
    wrong_dlc : int
        Known frames whose DLC (or content) the codec rejected.
    unrequested_rtr : int
        Remote frames received (the host never answers them).
    foreign_commands : int
        Host → drive commands seen on the bus (another host, or an echo).
    unhandled : int
        Drive → host frames the driver does not parse (e.g. Get_Version).
    error_frames : int
        CAN error frames.
    send_retries : int
        Sends that failed and were tried again.
    send_failures : int
        Frames given up after ``send_attempts`` tries.
    mit_clamps : dict (motor, field) -> int
        MIT command fields clamped to the model's range.
    mit_nudges : dict (motor, field) -> int
        MIT command fields moved one LSB so that the command is not a special frame.
    """

    frames_received: int = 0
    unknown_id: int = 0
    wrong_dlc: int = 0
    unrequested_rtr: int = 0
    foreign_commands: int = 0
    unhandled: int = 0
    error_frames: int = 0
    send_retries: int = 0
    send_failures: int = 0
    mit_clamps: dict[tuple[str, str], int] = field(default_factory=dict)
    mit_nudges: dict[tuple[str, str], int] = field(default_factory=dict)

    @property
    def ignored(self) -> int:
        """All frames counted and dropped."""
        return (self.unknown_id + self.wrong_dlc + self.unrequested_rtr
                + self.foreign_commands + self.unhandled + self.error_frames)


@dataclass(frozen=True)
class MotorState:
    """A snapshot of one motor's feedback.

    Joint quantities are in joint units (rad or m, see :mod:`wristctl.canbus.units`);
    ``*_turns`` and ``*_Nm`` are motor-side.  ``t_*`` are the driver clock's time of
    the last frame of each kind [s] (None: never received).

    Attributes
    ----------
    name, protocol : str
    position, velocity : float or None
        Joint position and velocity.
    position_turns, velocity_turns_s : float or None
        Motor position [turns] and velocity [rev/s] as received (MIT: converted from rad).
    iq_setpoint_A, iq_measured_A : float or None
    torque_target_Nm, torque_estimate_Nm : float or None
        Motor torque [N·m] (MIT: the reply's torque).
    effort : float or None
        ``torque_estimate_Nm`` at the joint [N·m at the capstan or N on the nut].
    axis_state : AxisState or int or None
        ODrive heartbeat state.
    axis_error : AxisError
        ODrive heartbeat error bits.
    procedure_result : ProcedureResult or int or None
    trajectory_done : bool or None
    active_errors, disarm_reason : AxisError or None
        From the last Get_Error answer.
    mit_status : DamiaoStatus or int or None
        DAMIAO status nibble.
    mit_error : CubeMarsError or int or None
        CubeMars error code (None until an 8-byte reply arrives; older firmware sends none).
    temperature_C : float or None
        CubeMars driver temperature [°C] (7- and 8-byte replies).
    mos_temperature_C, rotor_temperature_C : float or None
        DAMIAO temperatures [°C].
    frames : int
        Frames from this motor the driver parsed.
    heartbeats, position_updates : int
        Frames received of each kind.
    stale : bool
        No position feedback yet, or the newest is older than ``feedback_timeout_s``.
    """

    name: str
    protocol: str
    position: float | None = None
    velocity: float | None = None
    position_turns: float | None = None
    velocity_turns_s: float | None = None
    iq_setpoint_A: float | None = None
    iq_measured_A: float | None = None
    torque_target_Nm: float | None = None
    torque_estimate_Nm: float | None = None
    effort: float | None = None
    axis_state: AxisState | int | None = None
    axis_error: AxisError = AxisError.NONE
    procedure_result: odrive.ProcedureResult | int | None = None
    trajectory_done: bool | None = None
    active_errors: AxisError | None = None
    disarm_reason: AxisError | None = None
    mit_status: mit.DamiaoStatus | int | None = None
    mit_error: mit.CubeMarsError | int | None = None
    temperature_C: float | None = None
    mos_temperature_C: float | None = None
    rotor_temperature_C: float | None = None
    frames: int = 0
    heartbeats: int = 0
    position_updates: int = 0
    t_position: float | None = None
    t_heartbeat: float | None = None
    t_iq: float | None = None
    t_torques: float | None = None
    t_error: float | None = None
    stale: bool = True

    @property
    def faulted(self) -> bool:
        """The drive reports an error (ODrive error bits, a DAMIAO fault status, an AK code)."""
        return (bool(self.axis_error) or self.mit_status in mit.DAMIAO_FAULTS
                or bool(self.mit_error))

    @property
    def error_text(self) -> str:
        """Decoded errors.

        ODrive: heartbeat bits, Get_Error's active errors and disarm reason.  MIT: the
        DAMIAO status or the CubeMars error code, with the temperatures the reply
        carries, e.g. ``"error 1: over temperature (driver 92 °C)"``.
        """
        if self.protocol == "mit":
            return self._mit_error_text()
        parts = [odrive.describe_errors(int(self.axis_error))]
        if self.active_errors is not None and self.active_errors != self.axis_error:
            parts.append(f"active: {odrive.describe_errors(int(self.active_errors))}")
        if self.disarm_reason:
            parts.append(f"disarm reason: {odrive.describe_errors(int(self.disarm_reason))}")
        return "; ".join(parts)

    def _mit_error_text(self) -> str:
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


class _Axis:
    """Mutable per-motor record behind :class:`MotorState`."""

    def __init__(self, spec: MotorSpec) -> None:
        self.spec = spec
        self.state = MotorState(spec.name, spec.protocol)
        self.enable_mark: int | None = None  # heartbeats (ODrive) / replies (MIT) at request
        self.last_send_s: float | None = None

    def update(self, **changes: Any) -> None:
        # The record is private to the driver and every snapshot handed out is a copy
        # (state(), states(), feedback_into() copies the values), so it is updated in
        # place: a dataclasses.replace of this 30-field record per received frame was
        # most of the receive path's cost (48 µs of a 50 µs frame, measured).
        record = self.state
        for name, value in changes.items():
            object.__setattr__(record, name, value)


def _where(spec: MotorSpec) -> str:
    return f"{spec.name} ({spec.protocol} id {spec.node_id})"


class MotorDriver:
    """Drive the motors of a :class:`~wristctl.config.motors.MotorsConfig` over a bus.

    Parameters
    ----------
    bus : can.BusABC
        An open bus; the driver never closes it.
    config : MotorsConfig
        The motors, in the order of positional setpoint arrays.
    clock : callable, optional
        Returns the current time [s]; stamps feedback and judges staleness.
        Defaults to ``time.monotonic``; pass a simulated clock in tests and
        simulations.
    endpoints : EndpointTable, optional
        The drives' SDO endpoint ids (``config/odrive_endpoints.json``, the virtual
        ODrive's, when None: its ids lie above any firmware's, so on a real drive the
        writes address nothing and are dropped); against real drives pass their
        firmware's ``flat_endpoints.json`` (:func:`~wristctl.canbus.endpoints.load_endpoints`)
        to have the watchdog enabled.

    Notes
    -----
    The enable sequence turns each ODrive's watchdog on over SDO with the motor's
    ``watchdog_timeout_s`` from ``motors.yaml`` (the firmware ships it off):
    ``axis0.config.watchdog_timeout`` then ``axis0.config.enable_watchdog``; a motor
    with ``watchdog_timeout_s: 0`` keeps the drive's own setting.  The same value
    bounds the loop rate from below (:func:`loop_rate_range`).

    Typical use by a controller::

        drv = MotorDriver(bus, cfg)
        drv.enable()                     # or request_enable() + poll()/enable_status()
        drv.start_streaming(rate_hz)     # refuses above max_bus_load (BusLoadError)
        every tick:
            drv.poll()
            states = drv.states()        # check .stale / .faulted
            drv.send_setpoints(q, qd, effort)
        drv.disable()                    # or drv.estop()
    """

    def __init__(
        self,
        bus: can.BusABC,
        config: MotorsConfig,
        *,
        clock: Callable[[], float] = time.monotonic,
        endpoints: EndpointTable | None = None,
    ) -> None:
        self._bus = bus
        self.config = config
        self._clock = clock
        # Per ODrive node: the SDO writes that turn its watchdog on at enable.
        self._watchdog_frames: dict[int, list[can.Message]] = {}
        watched = [m for m in config.motors
                   if m.protocol == "odrive" and m.watchdog_timeout_s > 0.0]
        if watched:
            table = load_endpoints() if endpoints is None else endpoints
            timeout_ep = table["axis0.config.watchdog_timeout"]
            enable_ep = table["axis0.config.enable_watchdog"]
            enable_value = odrive.pack_sdo_value(True, enable_ep.type)
            for m in watched:
                timeout_value = odrive.pack_sdo_value(m.watchdog_timeout_s, timeout_ep.type)
                self._watchdog_frames[m.node_id] = [
                    odrive.encode_rx_sdo(m.node_id, odrive.SdoOpcode.WRITE, timeout_ep.id,
                                         timeout_value),
                    odrive.encode_rx_sdo(m.node_id, odrive.SdoOpcode.WRITE, enable_ep.id,
                                         enable_value)]
        self._axes = {m.name: _Axis(m) for m in config.motors}
        self._odrive_by_node = {m.node_id: self._axes[m.name]
                                for m in config.motors if m.protocol == "odrive"}
        self._mit_by_host: dict[int, list[_Axis]] = {}
        self._mit_ids: set[int] = set()
        for m in config.motors:
            if m.protocol == "mit":
                assert m.host_id is not None
                self._mit_by_host.setdefault(m.host_id, []).append(self._axes[m.name])
                self._mit_ids.add(m.node_id)
        self._counters = DriverCounters()
        self._stream_rate_hz: float | None = None

    # ------------------------------------------------------------------ state

    @property
    def names(self) -> tuple[str, ...]:
        """Motor names in configuration order."""
        return self.config.names

    @property
    def counters(self) -> DriverCounters:
        """A copy of the ignore/retry/clamp counters."""
        return replace(self._counters, mit_clamps=dict(self._counters.mit_clamps),
                       mit_nudges=dict(self._counters.mit_nudges))

    def state(self, name: str, now: float | None = None) -> MotorState:
        """Snapshot of motor ``name``, with ``stale`` judged at ``now`` (default: clock)."""
        axis = self._axis(name)
        t = self._clock() if now is None else now
        s = axis.state
        stale = s.t_position is None or (t - s.t_position) > axis.spec.feedback_timeout_s
        return replace(s, stale=stale)

    def states(self, now: float | None = None) -> dict[str, MotorState]:
        """Snapshots of every motor, in configuration order."""
        t = self._clock() if now is None else now
        return {n: self.state(n, t) for n in self.names}

    def stale(self, now: float | None = None) -> tuple[str, ...]:
        """Names of the motors whose position feedback is missing or too old."""
        return tuple(n for n, s in self.states(now).items() if s.stale)

    def feedback_into(self, position: np.ndarray, velocity: np.ndarray, iq: np.ndarray,
                      now: float | None = None) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """Fill preallocated arrays with the newest feedback (the control tick's fast path).

        Parameters
        ----------
        position, velocity, iq : ndarray, shape (n_motors,)
            Written in place, configuration order: joint position, joint velocity,
            measured Iq [A] (NaN where never received).
        now : float, optional
            Time for the staleness judgement (default: the clock).

        Returns
        -------
        stale : tuple of str
            Motors without position feedback newer than their timeout.
        faulted : tuple of str
            Motors reporting an error.
        """
        t = self._clock() if now is None else now
        stale: list[str] = []
        faulted: list[str] = []
        for j, axis in enumerate(self._axes.values()):
            s = axis.state  # a frozen snapshot: read it without copying
            if s.t_position is None or (t - s.t_position) > axis.spec.feedback_timeout_s:
                stale.append(s.name)
            if s.faulted:
                faulted.append(s.name)
            position[j] = np.nan if s.position is None else s.position
            velocity[j] = np.nan if s.velocity is None else s.velocity
            iq[j] = np.nan if s.iq_measured_A is None else s.iq_measured_A
        return tuple(stale), tuple(faulted)

    def check_faults(self) -> None:
        """Raise :class:`DriveFault` naming every motor that reports an error."""
        bad = [f"{_where(a.spec)}: {a.state.error_text}"
               for a in self._axes.values() if a.state.faulted]
        if bad:
            raise DriveFault("drive fault: " + " | ".join(bad))

    def _axis(self, name: str) -> _Axis:
        try:
            return self._axes[name]
        except KeyError:
            raise KeyError(f"no motor {name!r}; configured: {list(self.names)}") from None

    # ------------------------------------------------------------------ receive

    def handle(self, msg: can.Message) -> str | None:
        """Parse one received frame into the motors' state.

        Returns
        -------
        str or None
            The motor whose state changed, or None if the frame was counted and ignored.
        """
        c = self._counters
        c.frames_received += 1
        if msg.is_error_frame:
            c.error_frames += 1
            return None
        if msg.is_extended_id:
            c.unknown_id += 1
            return None
        if msg.is_remote_frame:
            c.unrequested_rtr += 1
            return None
        aid = msg.arbitration_id
        if aid in self._mit_by_host:
            return self._handle_mit(msg, self._mit_by_host[aid])
        if aid in self._mit_ids:
            c.foreign_commands += 1
            return None
        axis = self._odrive_by_node.get(aid >> odrive.CMD_ID_BITS)
        if axis is None:
            c.unknown_id += 1
            return None
        try:
            cmd = Command(aid & odrive.CMD_ID_MASK)
        except ValueError:
            c.unknown_id += 1
            return None
        if cmd not in odrive.DRIVE_TO_HOST:
            c.foreign_commands += 1
            return None
        if cmd not in _ODRIVE_HANDLERS:
            c.unhandled += 1
            return None
        try:
            _ODRIVE_HANDLERS[cmd](self, axis, msg)
        except ValueError:
            c.wrong_dlc += 1
            return None
        axis.update(frames=axis.state.frames + 1)
        return axis.spec.name

    def _on_heartbeat(self, axis: _Axis, msg: can.Message) -> None:
        hb = odrive.decode_heartbeat(msg)
        axis.update(axis_state=hb.axis_state, axis_error=hb.axis_error,
                    procedure_result=hb.procedure_result, trajectory_done=hb.trajectory_done,
                    heartbeats=axis.state.heartbeats + 1, t_heartbeat=self._clock())

    def _on_encoder(self, axis: _Axis, msg: can.Message) -> None:
        est = odrive.decode_encoder_estimates(msg)
        self._set_position(axis, est.position_rev, est.velocity_rev_s)

    def _set_position(self, axis: _Axis, turns: float, turns_s: float, **extra: Any) -> None:
        spec = axis.spec
        axis.update(
            position_turns=turns, velocity_turns_s=turns_s,
            position=joint_from_motor_turns(spec, turns),
            velocity=joint_velocity_from_motor_turns_s(spec, turns_s),
            position_updates=axis.state.position_updates + 1, t_position=self._clock(),
            **extra,
        )

    def _on_error(self, axis: _Axis, msg: can.Message) -> None:
        err = odrive.decode_error_status(msg)
        axis.update(active_errors=err.active_errors, disarm_reason=err.disarm_reason,
                    t_error=self._clock())

    def _on_iq(self, axis: _Axis, msg: can.Message) -> None:
        iq = odrive.decode_iq(msg)
        axis.update(iq_setpoint_A=iq.iq_setpoint_A, iq_measured_A=iq.iq_measured_A,
                    t_iq=self._clock())

    def _on_torques(self, axis: _Axis, msg: can.Message) -> None:
        tq = odrive.decode_torques(msg)
        axis.update(torque_target_Nm=tq.torque_target_Nm,
                    torque_estimate_Nm=tq.torque_estimate_Nm,
                    effort=joint_effort_from_motor_torque(axis.spec, tq.torque_estimate_Nm),
                    t_torques=self._clock())

    def _handle_mit(self, msg: can.Message, candidates: list[_Axis]) -> str | None:
        for axis in candidates:
            model = axis.spec.mit_model
            assert model is not None
            try:
                rid = mit.reply_motor_id(msg, model.reply_layout)
            except ValueError:
                self._counters.wrong_dlc += 1
                return None
            want = axis.spec.node_id
            if model.reply_layout is mit.ReplyLayout.DAMIAO:
                want &= mit.DAMIAO_REPLY_ID_MASK
            if rid != want:
                continue
            try:
                reply = mit.decode_reply(msg, model)
            except ValueError:
                self._counters.wrong_dlc += 1
                return None
            self._set_position(
                axis, reply.position_rad / TWO_PI, reply.velocity_rad_s / TWO_PI,
                torque_estimate_Nm=reply.torque_Nm,
                effort=joint_effort_from_motor_torque(axis.spec, reply.torque_Nm),
                mit_status=reply.status,
                mit_error=reply.error,
                temperature_C=reply.temperature_C,
                mos_temperature_C=reply.mos_temperature_C,
                rotor_temperature_C=reply.rotor_temperature_C,
                t_torques=self._clock(),
                frames=axis.state.frames + 1,
            )
            return axis.spec.name
        self._counters.unknown_id += 1
        return None

    def poll(self, max_frames: int = 256) -> int:
        """Handle up to ``max_frames`` frames already waiting; never blocks.

        Returns
        -------
        int
            Frames taken from the bus (handled or counted as ignored).
        """
        n = 0
        while n < max_frames:
            msg = self._bus.recv(timeout=0.0)
            if msg is None:
                break
            self.handle(msg)
            n += 1
        return n

    def listen(self, duration_s: float) -> int:
        """Handle every frame for ``duration_s`` of wall time (bounded ``recv`` waits)."""
        deadline = time.monotonic() + duration_s
        n = 0
        while (remaining := deadline - time.monotonic()) > 0.0:
            msg = self._bus.recv(timeout=remaining)
            if msg is not None:
                self.handle(msg)
                n += 1
        return n

    # ------------------------------------------------------------------ send

    def _send(self, msg: can.Message, what: str) -> None:
        attempts = self.config.send_attempts
        last: can.CanError | None = None
        for i in range(attempts):
            try:
                self._bus.send(msg, timeout=self.config.send_timeout_s)
                return
            except (can.CanOperationError, can.CanTimeoutError) as exc:
                last = exc
                if i + 1 < attempts:
                    self._counters.send_retries += 1
        self._counters.send_failures += 1
        raise CommunicationError(
            f"could not send {what} (id 0x{msg.arbitration_id:03X}) after {attempts} "
            f"attempt(s) of {self.config.send_timeout_s:g} s: {type(last).__name__}: {last}"
        ) from last

    def _selected(self, names: Iterable[str] | None) -> list[_Axis]:
        return [self._axis(n) for n in (self.names if names is None else names)]

    def request_feedback(self, kinds: Iterable[str] = ("error",),
                         names: Iterable[str] | None = None) -> None:
        """Send RTR requests to ODrive motors.

        Parameters
        ----------
        kinds : iterable of str
            Any of ``heartbeat``, ``error``, ``encoder_estimates``, ``iq``, ``torques``.
        names : iterable of str, optional
            Motors to ask (default all ODrive motors; MIT motors have no requests).
        """
        cmds = []
        for k in kinds:
            if k not in odrive.CYCLIC_COMMANDS:
                raise ValueError(
                    f"unknown feedback {k!r}; choose from {sorted(odrive.CYCLIC_COMMANDS)}"
                )
            cmds.append(odrive.CYCLIC_COMMANDS[k])
        for axis in self._selected(names):
            if axis.spec.protocol != "odrive":
                continue
            for cmd in cmds:
                self._send(odrive.encode_request(axis.spec.node_id, cmd),
                           f"{cmd.name} request to {_where(axis.spec)}")

    # ------------------------------------------------------------------ enable / disable

    def request_enable(self, names: Iterable[str] | None = None) -> None:
        """Send the enable sequence without waiting.

        ODrive: Clear_Errors → Set_Controller_Mode (config modes) → Set_Limits (when
        ``current_limit_A`` is set; velocity limit from the joint limit) → RxSdo
        writes of the motor's ``watchdog_timeout_s`` and the watchdog enable (unless
        it is 0) → Set_Axis_State(CLOSED_LOOP_CONTROL).  MIT: enter motor mode, DAMIAO
        after a clear-error frame (a DAMIAO fault, e.g. COMMUNICATION_LOST after a CAN
        timeout, survives the enter frame; CubeMars has no clear frame and re-arms on
        enter).  Progress is judged by :meth:`enable_status` from feedback received
        afterwards.
        """
        for axis in self._selected(names):
            spec = axis.spec
            where = _where(spec)
            if spec.protocol == "odrive":
                axis.enable_mark = axis.state.heartbeats
                frames = [
                    (odrive.encode_clear_errors(spec.node_id), "Clear_Errors"),
                    (odrive.encode_set_controller_mode(
                        spec.node_id, self.config.control_mode, self.config.input_mode),
                     "Set_Controller_Mode"),
                ]
                if spec.current_limit_A is not None:
                    vel = abs(motor_turns_s_from_joint_velocity(spec, spec.velocity_limit))
                    frames.append((odrive.encode_set_limits(spec.node_id, vel,
                                                            spec.current_limit_A),
                                   "Set_Limits"))
                frames.extend((m, "watchdog RxSdo")
                              for m in self._watchdog_frames.get(spec.node_id, ()))
                frames.append((odrive.encode_set_axis_state(
                    spec.node_id, AxisState.CLOSED_LOOP_CONTROL), "Set_Axis_State"))
                for msg, what in frames:
                    self._send(msg, f"{what} to {where}")
            else:
                axis.enable_mark = axis.state.position_updates
                if _is_damiao(spec):
                    self._send(mit.encode_clear_error(spec.node_id), f"clear error to {where}")
                self._send(mit.encode_enter(spec.node_id), f"enter motor mode to {where}")

    def clear_faults(self, names: Iterable[str] | None = None) -> None:
        """Ask the drives to clear their errors, without enabling them.

        ODrive: Clear_Errors.  DAMIAO: ``FF×7 FB`` (the motor stays disabled).
        CubeMars firmware has no clear frame; its error code is cleared by the next
        enter frame, so nothing is sent to it.  The replies update the state.
        """
        for axis in self._selected(names):
            spec = axis.spec
            if spec.protocol == "odrive":
                self._send(odrive.encode_clear_errors(spec.node_id),
                           f"Clear_Errors to {_where(spec)}")
            elif _is_damiao(spec):
                self._send(mit.encode_clear_error(spec.node_id), f"clear error to {_where(spec)}")

    def enable_status(self) -> dict[str, bool]:
        """Which motors with a pending enable request are confirmed enabled.

        An ODrive is enabled when a heartbeat received after the request reports
        CLOSED_LOOP_CONTROL with no error; an MIT motor when a reply arrives after the
        enter frame without a fault (DAMIAO: with status ENABLED; CubeMars: error code 0
        or none).

        Raises
        ------
        DriveFault
            A motor reports errors in the heartbeats after the request.
        """
        out = {}
        for axis in self._axes.values():
            if axis.enable_mark is None:
                continue
            s = axis.state
            spec = axis.spec
            if spec.protocol == "odrive":
                seen = s.heartbeats - axis.enable_mark
                if seen >= _HEARTBEATS_BEFORE_VERDICT and s.axis_error:
                    raise DriveFault(
                        f"{_where(spec)} did not enter closed loop: {s.error_text}"
                    )
                out[spec.name] = (seen >= 1 and s.axis_state == AxisState.CLOSED_LOOP_CONTROL
                                  and not s.axis_error)
            else:
                seen = s.position_updates - axis.enable_mark
                if seen >= 1 and s.faulted:
                    raise DriveFault(f"{_where(spec)} did not enable: {s.error_text}")
                out[spec.name] = seen >= 1 and s.mit_status in (None, mit.DamiaoStatus.ENABLED)
        return out

    def enable(self, timeout_s: float | None = None, names: Iterable[str] | None = None) -> None:
        """Enable the motors and wait, within ``timeout_s`` of wall time, for confirmation.

        Parameters
        ----------
        timeout_s : float, optional
            Default ``config.enable_timeout_s``.
        names : iterable of str, optional
            Default all motors.

        Raises
        ------
        CommunicationError
            A motor sent no feedback after the request within the timeout.
        DriveFault
            A motor answered but reported errors or did not reach closed loop.
        """
        timeout = self.config.enable_timeout_s if timeout_s is None else float(timeout_s)
        selected = [a.spec.name for a in self._selected(names)]
        self.request_enable(selected)
        deadline = time.monotonic() + timeout
        while True:
            status = self.enable_status()
            if all(status.get(n, False) for n in selected):
                for n in selected:
                    self._axes[n].enable_mark = None
                return
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                break
            msg = self._bus.recv(timeout=remaining)
            if msg is not None:
                self.handle(msg)
        pending = [self._axes[n] for n in selected if not status.get(n, False)]
        silent = [a for a in pending if self._feedback_since_mark(a) == 0]
        for a in self._selected(selected):
            a.enable_mark = None
        if silent:
            who = ", ".join(_where(a.spec) for a in silent)
            raise CommunicationError(
                f"no feedback within {timeout:.3g} s after the enable request from: {who}"
            )
        why = " | ".join(
            f"{_where(a.spec)} in state {_state_name(a.state.axis_state)}, {a.state.error_text}"
            for a in pending
        )
        raise DriveFault(f"not enabled within {timeout:.3g} s: {why}")

    @staticmethod
    def _feedback_since_mark(axis: _Axis) -> int:
        s = axis.state
        count = s.heartbeats if axis.spec.protocol == "odrive" else s.position_updates
        return count - (axis.enable_mark or 0)

    def disable(self, names: Iterable[str] | None = None) -> None:
        """Put the motors in IDLE (ODrive) or exit motor mode (MIT); stops streaming."""
        self._stream_rate_hz = None
        for axis in self._selected(names):
            spec = axis.spec
            if spec.protocol == "odrive":
                msg = odrive.encode_set_axis_state(spec.node_id, AxisState.IDLE)
            else:
                msg = mit.encode_exit(spec.node_id)
            self._send(msg, f"disable to {_where(spec)}")

    def estop(self) -> None:
        """Emergency stop every motor (ODrive Estop, MIT exit); tries all before raising.

        Raises
        ------
        CommunicationError
            Listing every motor the stop could not be sent to.
        """
        self._stream_rate_hz = None
        failures = []
        for axis in self._axes.values():
            spec = axis.spec
            msg = (odrive.encode_estop(spec.node_id) if spec.protocol == "odrive"
                   else mit.encode_exit(spec.node_id))
            try:
                self._send(msg, f"e-stop to {_where(spec)}")
            except CommunicationError as exc:
                failures.append(str(exc))
        if failures:
            raise CommunicationError("e-stop incomplete: " + " | ".join(failures))

    # ------------------------------------------------------------------ streaming

    def schedule(self) -> tuple[list[FrameSpec], list[tuple[float, FrameSpec]]]:
        """Frames per control cycle and cyclic background frames (:func:`stream_schedule`)."""
        return stream_schedule(self.config)

    def bus_load(self, rate_hz: float) -> float:
        """Worst-case bus load when streaming at ``rate_hz`` (fraction of the bus)."""
        frames, background = self.schedule()
        return bus_load(rate_hz, frames, self.config.bitrate_bit_s, background=background)

    def max_rate_hz(self) -> float:
        """The highest loop rate whose worst-case load stays within ``max_bus_load``."""
        frames, background = self.schedule()
        return max_rate_for_load(frames, self.config.bitrate_bit_s, self.config.max_bus_load,
                                 background=background)

    def start_streaming(self, rate_hz: float) -> float:
        """Allow :meth:`send_setpoints` at ``rate_hz`` if the bus can carry it.

        Returns
        -------
        float
            The worst-case bus load at ``rate_hz``.

        Raises
        ------
        BusLoadError
            The load exceeds ``max_bus_load``; the message states the load and the
            highest rate that fits.
        """
        r = float(rate_hz)
        if not (math.isfinite(r) and r > 0.0):
            raise ValueError(f"rate_hz must be finite and > 0, got {rate_hz!r}")
        load = self.bus_load(r)
        if load > self.config.max_bus_load:
            raise BusLoadError(load, self.config.max_bus_load, r, self.max_rate_hz(),
                               self.config.bitrate_bit_s)
        self._stream_rate_hz = r
        return load

    def stop_streaming(self) -> None:
        """Forbid further :meth:`send_setpoints` until :meth:`start_streaming`."""
        self._stream_rate_hz = None

    @property
    def streaming_rate_hz(self) -> float | None:
        """The accepted loop rate, or None when not streaming."""
        return self._stream_rate_hz

    def _per_motor(self, values: Mapping[str, float] | Sequence[float] | None,
                   what: str) -> dict[str, float]:
        if values is None:
            return dict.fromkeys(self.names, 0.0)
        if isinstance(values, np.ndarray) and values.shape == (len(self.names),):
            # The control tick's path: one vectorised finiteness check.
            if not np.all(np.isfinite(values)):
                bad = [n for n, v in zip(self.names, values, strict=True) if not math.isfinite(v)]
                raise ValueError(f"{what} of {bad} must be finite, got {values.tolist()}")
            return dict(zip(self.names, values.tolist(), strict=True))
        if isinstance(values, Mapping):
            unknown = set(values) - set(self.names)
            missing = set(self.names) - set(values)
            if unknown or missing:
                raise ValueError(
                    f"{what}: expected one value per motor {list(self.names)}; "
                    f"unknown {sorted(unknown)}, missing {sorted(missing)}"
                )
            items = {n: values[n] for n in self.names}
        else:
            seq = list(values)
            if len(seq) != len(self.names):
                raise ValueError(
                    f"{what}: expected {len(self.names)} values (order {list(self.names)}), "
                    f"got {len(seq)}"
                )
            items = dict(zip(self.names, seq, strict=True))
        out = {}
        for n, v in items.items():
            x = float(v)
            if not math.isfinite(x):
                raise ValueError(f"{what} of {n} must be finite, got {x}")
            out[n] = x
        return out

    def send_setpoints(
        self,
        positions: Mapping[str, float] | Sequence[float],
        velocities: Mapping[str, float] | Sequence[float] | None = None,
        efforts: Mapping[str, float] | Sequence[float] | None = None,
    ) -> dict[str, tuple[str, ...]]:
        """Send one cycle of setpoints, in joint units.

        Parameters
        ----------
        positions : mapping name -> float, or sequence in configuration order
            Joint positions [rad at the capstan, m of nut travel].
        velocities : same shape, optional
            Velocity feed-forward [rad/s, m/s]; default 0.
        efforts : same shape, optional
            Effort feed-forward [N·m at the capstan, N on the nut]; default 0.

        Returns
        -------
        dict str -> tuple of str
            Per MIT motor, the command fields that were clamped (also counted in
            :attr:`counters`); empty when nothing was clamped.

        Raises
        ------
        RuntimeError
            :meth:`start_streaming` has not accepted a rate.
        ValueError
            A value is not finite, outside the motor's position or velocity limit, or
            overflows a fixed-point field.  Nothing is sent then.
        CommunicationError
            A frame could not be sent within the retry budget.
        """
        if self._stream_rate_hz is None:
            raise RuntimeError("call start_streaming(rate_hz) before send_setpoints()")
        pos = self._per_motor(positions, "positions")
        vel = self._per_motor(velocities, "velocities")
        eff = self._per_motor(efforts, "efforts")
        frames: list[tuple[can.Message, str]] = []
        clamps: dict[str, tuple[str, ...]] = {}
        nudges: list[tuple[str, str]] = []
        for spec in self.config.motors:
            p, v, e = pos[spec.name], vel[spec.name], eff[spec.name]
            u = spec.joint_unit
            if not spec.position_min <= p <= spec.position_max:
                raise ValueError(
                    f"position of {spec.name} = {p} {u} is outside its limits "
                    f"[{spec.position_min}, {spec.position_max}] {u}"
                )
            if abs(v) > spec.velocity_limit:
                raise ValueError(
                    f"velocity of {spec.name} = {v} {u}/s exceeds its limit "
                    f"±{spec.velocity_limit} {u}/s"
                )
            turns = float(motor_turns_from_joint(spec, p))
            turns_s = float(motor_turns_s_from_joint_velocity(spec, v))
            torque = float(motor_torque_from_joint_effort(spec, e))
            if spec.protocol == "odrive":
                msg = odrive.encode_set_input_pos(spec.node_id, turns, turns_s, torque)
            else:
                assert spec.mit_model is not None
                assert spec.kp_Nm_per_rad is not None
                assert spec.kd_Nm_s_per_rad is not None
                enc = mit.encode_command(
                    spec.node_id, spec.mit_model, turns * TWO_PI, turns_s * TWO_PI,
                    spec.kp_Nm_per_rad, spec.kd_Nm_s_per_rad, torque,
                )
                msg = enc.message
                if enc.clamped:
                    clamps[spec.name] = enc.clamped
                nudges.extend((spec.name, f) for f in enc.nudged)
            frames.append((msg, f"setpoint to {_where(spec)}"))
        for name, fields in clamps.items():
            for f in fields:
                key = (name, f)
                self._counters.mit_clamps[key] = self._counters.mit_clamps.get(key, 0) + 1
        for key in nudges:
            self._counters.mit_nudges[key] = self._counters.mit_nudges.get(key, 0) + 1
        for msg, what in frames:
            self._send(msg, what)
        return clamps


def _is_damiao(spec: MotorSpec) -> bool:
    return spec.mit_model is not None and spec.mit_model.reply_layout is mit.ReplyLayout.DAMIAO


def _state_name(state: AxisState | int | None) -> str:
    if state is None:
        return "unknown (no heartbeat)"
    return getattr(state, "name", str(state))


_ODRIVE_HANDLERS: dict[Command, Callable[[MotorDriver, _Axis, can.Message], None]] = {
    Command.HEARTBEAT: MotorDriver._on_heartbeat,
    Command.GET_ENCODER_ESTIMATES: MotorDriver._on_encoder,
    Command.GET_ERROR: MotorDriver._on_error,
    Command.GET_IQ: MotorDriver._on_iq,
    Command.GET_TORQUES: MotorDriver._on_torques,
}
