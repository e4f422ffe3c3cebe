"""The motor driver: the three drives of ``config/motors.yaml`` over any ``can.BusABC``.

The driver is a thin layer over the pure codecs (:mod:`~wristctl.canbus.odrive`,
:mod:`~wristctl.canbus.mit`) and the joint ↔ motor conversion
(:meth:`~wristctl.config.motors.MotorSpec.turns_from_joint` and its siblings),
with one adapter per protocol (:mod:`~wristctl.canbus.axes`) for every frame
whose form depends on it.  It holds no bus of its own: the caller opens the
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
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING

import can
import numpy as np

from wristctl.canbus import odrive
from wristctl.canbus.axes import (
    AxisAdapter,
    MitAxis,
    MitState,
    MotorState,
    ODriveAxis,
    ODriveState,
    adapter_class,
)
from wristctl.canbus.busload import FrameSpec, bus_load, max_rate_for_load
from wristctl.canbus.odrive import Command, commands, layout, sdo
from wristctl.canbus.odrive.endpoints import (
    REQUIRED_ENDPOINTS,
    EndpointTable,
    load_endpoints,
    version_text,
)
from wristctl.clock import Clock, RealClock
from wristctl.errors import CommunicationError, ConfigError, DriveFault, InputError

if TYPE_CHECKING:
    from wristctl.config.motors import MotorsConfig

__all__ = ["BusLoadError", "DriveCheck", "DriverCounters", "EnableTimeout",
           "EndpointTableMismatch", "LoopRateError", "MitState", "MotorDriver", "MotorState",
           "ODriveState", "ShutdownReport", "WatchdogNotArmed", "check_loop_rate",
           "loop_rate_range", "stream_schedule"]

FIRMWARE_RELEASES = "https://docs.odriverobotics.com/releases/firmware"
"""Where ODrive publishes the ``flat_endpoints.json`` of every firmware release."""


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


class EnableTimeout(CommunicationError):
    """Drives not confirmed in closed loop with fresh feedback within the timeout.

    Attributes
    ----------
    missing : tuple of str
        The motors not confirmed (or, when all were, those whose feedback is stale).
    timeout_s : float
    """

    def __init__(self, missing: Sequence[str], timeout_s: float, hint: str = "") -> None:
        self.missing = tuple(missing)
        self.timeout_s = timeout_s
        super().__init__(f"drives {list(self.missing)} not in closed loop with fresh "
                         f"feedback within {timeout_s} s" + (f": {hint}" if hint else ""))


class EndpointTableMismatch(ConfigError):
    """A drive runs another firmware (or board) than the endpoint table is for.

    Raised at enable, after Get_Version and before anything is armed: the table's ids
    would address other endpoints (or none) on that drive.

    Attributes
    ----------
    drives : tuple of str
        The mismatching drives, each as ``"M1 (odrive id 1): firmware 0.6.11, hardware 3.6.56"``.
    """

    def __init__(self, table: EndpointTable, drives: Sequence[str]) -> None:
        self.drives = tuple(drives)
        hw = "" if table.hw_version is None else f", hardware {table.hw_version}"
        super().__init__(
            table.source, "fw_version" if table.hw_version is None else "fw_version/hw_version",
            f"this endpoint table is for firmware {table.fw_version}{hw}, but "
            f"{'; '.join(self.drives)}; nothing was armed. Use the flat_endpoints.json of the "
            f"drive's firmware (ODrive publishes one per release: {FIRMWARE_RELEASES}) with "
            "--endpoints FILE, or put it in the configuration folder as odrive_endpoints.json")


class WatchdogNotArmed(CommunicationError):
    """A drive's watchdog was not confirmed by its read-back; closed loop not requested.

    Attributes
    ----------
    drives : tuple of str
        Each drive and why (no answer, a wrong value, an SDO error status).
    """

    def __init__(self, drives: Sequence[str], timeout_s: float) -> None:
        self.drives = tuple(drives)
        super().__init__(f"drive watchdog not armed (read back within {timeout_s:.3g} s): "
                         f"{' | '.join(self.drives)}; closed loop was not requested")


@dataclass(frozen=True)
class DriveCheck:
    """What the enable's preflight (or ``bus-check``) found out about one ODrive.

    Attributes
    ----------
    name : str
    fw_version, hw_version : str or None
        As Get_Version reported them (None: no answer).
    table_matches : bool or None
        The endpoint table's ``fw_version`` (and ``hw_version`` where it has one)
        equal the drive's; None without an answer.
    watchdog_timeout_s : float or None
        ``axis0.config.watchdog_timeout`` as read back (None: not read or no answer).
    watchdog_enabled : bool or None
        ``axis0.config.enable_watchdog`` as read back.
    armed : bool
        The watchdog was written and both values read back as required.
    detail : str
        Why not armed, or what was verified.
    """

    name: str
    fw_version: str | None
    hw_version: str | None
    table_matches: bool | None
    watchdog_timeout_s: float | None = None
    watchdog_enabled: bool | None = None
    armed: bool = False
    detail: str = ""


@dataclass(frozen=True)
class ShutdownReport:
    """The end of a run, as the drives confirmed it (:meth:`MotorDriver.shut_down`).

    Attributes
    ----------
    confirmed : dict str -> bool
        Per motor: an IDLE heartbeat (ODrive) or the exit frame's reply (MIT) arrived
        after the request.
    retried : tuple of str
        Motors sent the disable request a second time.
    estopped : tuple of str
        Motors e-stopped because they had not confirmed.
    errors : tuple of str
        Sends or receives that failed on the way.
    wait_s : float
        The bounded wait of each round [s].
    """

    confirmed: dict[str, bool]
    retried: tuple[str, ...] = ()
    estopped: tuple[str, ...] = ()
    errors: tuple[str, ...] = ()
    wait_s: float = 0.0

    @property
    def unconfirmed(self) -> tuple[str, ...]:
        """Motors that never confirmed."""
        return tuple(n for n, ok in self.confirmed.items() if not ok)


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


_COMMANDS = {int(c): c for c in Command}
# Poll period of the blocking enable() [s].
_BLOCKING_POLL_S = 0.002
# The shortest wait for the drives to confirm the end of a run [s].
_MIN_CONFIRM_WAIT_S = 0.1

# Setpoints per watchdog window: one late cycle must not disarm a drive.
_CYCLES_PER_WATCHDOG = 2


def stream_schedule(config: MotorsConfig) -> tuple[list[FrameSpec], list[tuple[float, FrameSpec]]]:
    """Frames per control cycle and cyclic background frames ``(rate_hz, frame)``.

    Pure: the bus budget of streaming to ``config``'s motors, known before any bus opens.
    """
    per_cycle: list[FrameSpec] = []
    background: list[tuple[float, FrameSpec]] = []
    for m in config.motors:
        adapter = adapter_class(m)
        per_cycle.extend(adapter.cycle_frames(m))
        background.extend(adapter.background_frames(m))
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
        Drive → host frames the driver does not parse (e.g. Get_Temperature).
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


class MotorDriver:
    """Drive the motors of a :class:`~wristctl.config.motors.MotorsConfig` over a bus.

    Parameters
    ----------
    bus : can.BusABC
        An open bus; the driver never closes it.
    config : MotorsConfig
        The motors, in the order of positional setpoint arrays.
    clock : Clock, optional
        Stamps feedback and judges staleness (:meth:`Clock.now`).  Default a
        :class:`~wristctl.clock.RealClock`; pass the run's clock (a
        :class:`~wristctl.clock.SimClock` in tests and simulations), the one its
        waits (:meth:`await_enabled`, :meth:`shut_down`) are given.
    endpoints : EndpointTable, optional
        The drives' SDO endpoint table (``odrive_endpoints.json`` in use when None:
        the configuration folder's, else the virtual ODrive's, whose ids address
        nothing on a real drive); against real drives pass their firmware's
        ``flat_endpoints.json`` (:func:`~wristctl.canbus.odrive.endpoints.load_endpoints`).
    drive_watchdog : bool
        Check the firmware against the table and arm the drives' watchdogs before
        closed loop (default).  False skips both (``--no-drive-watchdog``): the
        drives keep their own watchdog setting, and nothing stops a drive on its
        last setpoint if the host dies.

    Notes
    -----
    Before closed loop, :meth:`verify_drives` asks every ODrive for Get_Version and
    refuses (:class:`EndpointTableMismatch`) unless the table's ``fw_version`` (and
    ``hw_version`` where it has one) are the drive's; then it turns each ODrive's
    watchdog on over SDO with the motor's ``watchdog_timeout_s`` from ``motors.yaml``
    (the firmware ships it off): ``axis0.config.watchdog_timeout`` then
    ``axis0.config.enable_watchdog``, and reads both back (RxSdo read, TxSdo answer).
    A drive that does not answer, or answers other values, is not armed
    (:class:`WatchdogNotArmed`).  A motor with ``watchdog_timeout_s: 0`` keeps the
    drive's own setting.  The same value bounds the loop rate from below
    (:func:`loop_rate_range`).

    Typical use by a controller::

        drv = MotorDriver(bus, cfg)
        drv.enable()                     # or await_enabled(clock, period)
        drv.start_streaming(rate_hz)     # refuses above max_bus_load (BusLoadError)
        every tick:
            drv.poll()
            states = drv.states()        # check .stale / .faulted
            drv.send_setpoints(q, qd, effort)
        drv.shut_down(clock, period)     # IDLE confirmed by every drive (e-stop if not)
    """

    def __init__(
        self,
        bus: can.BusABC,
        config: MotorsConfig,
        *,
        clock: Clock | None = None,
        endpoints: EndpointTable | None = None,
        drive_watchdog: bool = True,
    ) -> None:
        self._bus = bus
        self.config = config
        self._clock: Clock = RealClock() if clock is None else clock
        self._now = self._clock.now
        self.drive_watchdog = bool(drive_watchdog)
        self.endpoints: EndpointTable | None = None
        if self.drive_watchdog and any(m.protocol == "odrive" for m in config.motors):
            self.endpoints = load_endpoints() if endpoints is None else endpoints
        self.drive_checks: dict[str, DriveCheck] = {}
        self.last_shutdown: ShutdownReport | None = None  # of the last shut_down()
        self._axes: dict[str, AxisAdapter] = {}
        for m in config.motors:
            if m.protocol == "odrive":
                self._axes[m.name] = ODriveAxis(m, self._clock, config)
            else:
                self._axes[m.name] = MitAxis(m, self._clock)
        self._axis_list = tuple(self._axes.values())
        self._zeros = [0.0] * len(self._axis_list)
        self._shape = (len(self._axis_list),)  # of a per-motor array
        self._odrive_by_node = {a.spec.node_id: a for a in self._axis_list
                                if isinstance(a, ODriveAxis)}
        self._mit_by_host: dict[int, list[MitAxis]] = {}
        self._mit_ids: set[int] = set()
        for a in self._axis_list:
            if isinstance(a, MitAxis):
                assert a.spec.host_id is not None
                self._mit_by_host.setdefault(a.spec.host_id, []).append(a)
                self._mit_ids.add(a.spec.node_id)
        # Every standard id an ODrive axis parses, resolved once: what handle() would
        # find through the MIT checks, the node, the command and the axis' handlers.
        self._odrive_routes: dict[int, tuple[ODriveAxis, Command, str]] = {}
        for node, a in self._odrive_by_node.items():
            for cmd in layout.DRIVE_TO_HOST:
                aid = (node << layout.CMD_ID_BITS) | int(cmd)
                if (a.handles(cmd) and aid not in self._mit_by_host
                        and aid not in self._mit_ids):
                    self._odrive_routes[aid] = (a, cmd, a.spec.name)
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
        t = self._now() if now is None else now
        s = axis.state
        stale = s.t_position is None or (t - s.t_position) > axis.spec.feedback_timeout_s
        return replace(s, stale=stale)

    def states(self, now: float | None = None) -> dict[str, MotorState]:
        """Snapshots of every motor, in configuration order."""
        t = self._now() if now is None else now
        return {n: self.state(n, t) for n in self.names}

    def stale(self, now: float | None = None) -> tuple[str, ...]:
        """Names of the motors whose position feedback is missing or too old."""
        return tuple(n for n, s in self.states(now).items() if s.stale)

    @property
    def frames_handled(self) -> int:
        """Frames passed to :meth:`handle` so far.

        The motors' state changes only there: while this count stands still, the
        feedback :meth:`feedback_into` writes and the faults it reports are unchanged
        (staleness, which moves with time, is :meth:`stale_at`'s).
        """
        return self._counters.frames_received

    def stale_at(self, now: float) -> tuple[str, ...]:
        """Names of the motors whose position feedback is missing or older than their
        timeout at ``now`` [s] (:meth:`feedback_into`'s staleness, alone)."""
        stale: list[str] = []
        for axis in self._axis_list:
            s = axis.state
            if s.t_position is None or (now - s.t_position) > axis.spec.feedback_timeout_s:
                stale.append(s.name)
        return tuple(stale)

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
        t = self._now() if now is None else now
        stale: list[str] = []
        faulted: list[str] = []
        for j, axis in enumerate(self._axis_list):
            s = axis.state  # the live record: read, never handed out
            if s.t_position is None or (t - s.t_position) > axis.spec.feedback_timeout_s:
                stale.append(s.name)
            if s.faulted:
                faulted.append(s.name)
            position[j] = np.nan if s.position is None else s.position
            velocity[j] = np.nan if s.velocity is None else s.velocity
            i_q = axis.measured_iq()
            iq[j] = np.nan if i_q is None else i_q
        return tuple(stale), tuple(faulted)

    def check_faults(self) -> None:
        """Raise :class:`DriveFault` naming every motor that reports an error."""
        bad = [f"{a.where}: {a.state.error_text}"
               for a in self._axes.values() if a.state.faulted]
        if bad:
            raise DriveFault("drive fault: " + " | ".join(bad))

    def _axis(self, name: str) -> AxisAdapter:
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
        route = self._odrive_routes.get(aid)
        if route is not None:  # the cyclic feedback: one lookup instead of five
            axis, cmd, name = route
            try:
                axis.on_frame(cmd, msg)
            except ValueError:
                c.wrong_dlc += 1
                return None
            return name
        if aid in self._mit_by_host:
            return self._handle_mit(msg, self._mit_by_host[aid])
        if aid in self._mit_ids:
            c.foreign_commands += 1
            return None
        axis = self._odrive_by_node.get(aid >> layout.CMD_ID_BITS)
        if axis is None:
            c.unknown_id += 1
            return None
        cmd = _COMMANDS.get(aid & layout.CMD_ID_MASK)  # a dict: Command(...) costs a µs
        if cmd is None:
            c.unknown_id += 1
            return None
        if cmd not in layout.DRIVE_TO_HOST:
            c.foreign_commands += 1
            return None
        if not axis.handles(cmd):
            c.unhandled += 1
            return None
        try:
            axis.on_frame(cmd, msg)
        except ValueError:
            c.wrong_dlc += 1
            return None
        return axis.spec.name

    def _handle_mit(self, msg: can.Message, candidates: list[MitAxis]) -> str | None:
        for axis in candidates:
            try:
                if not axis.on_reply(msg):
                    continue
            except ValueError:
                self._counters.wrong_dlc += 1
                return None
            return axis.spec.name
        self._counters.unknown_id += 1
        return None

    def poll(self, max_frames: int = 256) -> int:
        """Handle up to ``max_frames`` frames already waiting; never blocks.

        Returns
        -------
        int
            Frames taken from the bus (handled or counted as ignored).

        Raises
        ------
        CommunicationError
            The bus failed to deliver a frame (naming the bus).
        """
        n = 0
        while n < max_frames:
            try:
                msg = self._bus.recv(timeout=0.0)
            except can.CanError as exc:  # e.g. a malformed udp_multicast datagram
                raise CommunicationError(
                    f"receiving from {getattr(self._bus, 'channel_info', 'the bus')}: {exc}"
                ) from exc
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
        try:
            self._bus.send(msg, timeout=self.config.send_timeout_s)
        except (can.CanOperationError, can.CanTimeoutError) as exc:
            self._resend(msg, what, exc)

    def _resend(self, msg: can.Message, what: str, first: can.CanError) -> None:
        """The retries after a failed first attempt of :meth:`_send` (``first``)."""
        attempts = self.config.send_attempts
        last: can.CanError | None = first
        if attempts > 1:
            self._counters.send_retries += 1
        for i in range(1, attempts):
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

    def _selected(self, names: Iterable[str] | None) -> list[AxisAdapter]:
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
            if k not in layout.CYCLIC_COMMANDS:
                raise ValueError(
                    f"unknown feedback {k!r}; choose from {sorted(layout.CYCLIC_COMMANDS)}"
                )
            cmds.append(layout.CYCLIC_COMMANDS[k])
        for axis in self._selected(names):
            for msg, what in axis.request_frames(cmds):
                self._send(msg, f"{what} to {axis.where}")

    # ------------------------------------------------------------------ enable / disable

    def request_enable(self, names: Iterable[str] | None = None) -> None:
        """Send the enable sequence without waiting.

        ODrive: Clear_Errors → Set_Controller_Mode (config modes) → Set_Limits (when
        ``current_limit_A`` is set; velocity limit from the joint limit) →
        Set_Axis_State(CLOSED_LOOP_CONTROL); the watchdog is armed before, by
        :meth:`verify_drives` (which :meth:`enable` and :meth:`await_enabled` run
        first).  MIT: enter motor mode, DAMIAO
        after a clear-error frame (a DAMIAO fault, e.g. COMMUNICATION_LOST after a CAN
        timeout, survives the enter frame; CubeMars has no clear frame and re-arms on
        enter).  Progress is judged by :meth:`enable_status` from feedback received
        afterwards.
        """
        for axis in self._selected(names):
            for msg, what in axis.enable_frames():
                self._send(msg, f"{what} to {axis.where}")

    # ------------------------------------------------------------------ preflight

    def request_versions(self) -> None:
        """Send an RTR Get_Version to every ODrive (the answers update
        :attr:`ODriveState.fw_version` / ``hw_version``)."""
        for a in self._odrive_axes():
            self._send(a.version_request(), f"Get_Version request to {a.where}")

    def request_sdo_read(self, path: str) -> None:
        """Send an RxSdo read of endpoint ``path`` (of :attr:`endpoints`) to every ODrive;
        :meth:`sdo_value` reads the answers."""
        if self.endpoints is None:
            raise RuntimeError("no endpoint table (drive_watchdog is off)")
        ep = self.endpoints[path]
        for a in self._odrive_axes():
            self._send(sdo.encode_rx_sdo(a.spec.node_id, odrive.SdoOpcode.READ, ep.id),
                       f"RxSdo read {path} to {a.where}")

    def sdo_value(self, name: str, path: str) -> bool | int | float | None:
        """The value of the newest TxSdo answer from motor ``name`` for endpoint
        ``path``; None without one (or with an error status)."""
        axis = self._axis(name)
        if self.endpoints is None or not isinstance(axis, ODriveAxis):
            return None
        ep = self.endpoints[path]
        reply = axis.sdo_reply(ep.id, axis.sdo_count(ep.id) - 1)
        if reply is None or reply[0]:
            return None
        return sdo.unpack_sdo_value(reply[1], ep.type)

    def _odrive_axes(self) -> list[ODriveAxis]:
        return [a for a in self._axis_list if isinstance(a, ODriveAxis)]

    def _poll_until(self, clock: Clock, period_s: float, deadline: float,
                    done: Callable[[], bool], t: float,
                    should_stop: Callable[[], bool] | None, max_frames: int
                    ) -> tuple[float | None, bool]:
        """Poll once per period on ``clock`` until ``done()`` or ``deadline`` [s].

        Returns (last deadline waited for, done); (None, False) when ``should_stop``
        ended the wait.
        """
        while True:
            if done():
                return t, True
            if should_stop is not None and should_stop():
                return None, False
            if clock.now() > deadline:
                return t, False
            t = max(t, clock.now() - period_s) + period_s
            clock.sleep_until(t)
            self.poll(max_frames)

    def verify_drives(self, clock: Clock, period_s: float, timeout_s: float | None = None, *,
                      should_stop: Callable[[], bool] | None = None, max_frames: int = 256,
                      t: float | None = None, arm: bool = True) -> float | None:
        """Check every ODrive's firmware against the endpoint table, then arm and read
        back its watchdog; nothing else is sent, nothing is enabled.

        1. Get_Version (RTR) to every ODrive; every one must answer, with the table's
           ``fw_version`` (and ``hw_version`` where the table has one).
        2. (``arm``) For every ODrive whose motor has ``watchdog_timeout_s`` > 0:
           RxSdo writes of ``axis0.config.watchdog_timeout`` and
           ``axis0.config.enable_watchdog``, then RxSdo reads of both; the TxSdo
           answers must carry the values written (float32 of the timeout, True).
           Firmware 0.6.11 and later confirm each write with a TxSdo first; the
           read's answer is the one after it.

        With ``drive_watchdog`` False (or no ODrive) it returns at once.  The results
        are kept in :attr:`drive_checks`.

        Parameters
        ----------
        clock : Clock
            The waits are :meth:`Clock.sleep_until`.
        period_s : float
            Time between polls [s].
        timeout_s : float, optional
            Bound of each wait (default ``config.enable_timeout_s``).
        should_stop : callable, optional
            True ends a wait early (returns None).
        max_frames : int
            Frames handled per poll.
        t : float, optional
            The schedule's last deadline [s] (default: now).
        arm : bool
            False: only read the watchdog settings back (``bus-check``), no writes,
            and no error when they are off.

        Returns
        -------
        float or None
            The last deadline waited for [s]; None when ``should_stop`` ended a wait.

        Raises
        ------
        CommunicationError
            An ODrive did not answer Get_Version.
        EndpointTableMismatch
            A drive's firmware or board is not the table's.
        WatchdogNotArmed
            (``arm``) A drive did not answer the read-back, or answered other values.
        """
        timeout = self.config.enable_timeout_s if timeout_s is None else float(timeout_s)
        now = clock.now()
        t = now if t is None else t
        axes = self._odrive_axes()
        table = self.endpoints
        if not self.drive_watchdog or not axes or table is None:
            return t
        marks = {a.spec.name: a.state.versions for a in axes}
        for a in axes:
            self._send(a.version_request(), f"Get_Version request to {a.where}")
        t, ok = self._poll_until(
            clock, period_s, now + timeout,
            lambda: all(a.state.versions > marks[a.spec.name] for a in axes),
            t, should_stop, max_frames)
        if t is None:
            return None
        if not ok:
            silent = [a.where for a in axes if a.state.versions <= marks[a.spec.name]]
            raise CommunicationError(f"no Get_Version answer within {timeout:.3g} s from "
                                     f"{', '.join(silent)}; nothing was armed")
        wrong = []
        for a in axes:
            s = a.state
            assert s.fw_version is not None and s.hw_version is not None
            fw, hw = version_text(s.fw_version), version_text(s.hw_version)
            matches = (s.fw_version == table.fw_tuple
                       and (table.hw_tuple is None or s.hw_version == table.hw_tuple))
            self.drive_checks[a.spec.name] = DriveCheck(a.spec.name, fw, hw, matches)
            if not matches:
                wrong.append(f"{a.where} reports firmware {fw}, hardware {hw}")
        if wrong:
            raise EndpointTableMismatch(table, wrong)
        return self._watchdog_readback(clock, period_s, timeout, axes, table, should_stop,
                                       max_frames, t, arm)

    def _watchdog_readback(self, clock: Clock, period_s: float, timeout: float,
                           axes: list[ODriveAxis], table: EndpointTable,
                           should_stop: Callable[[], bool] | None, max_frames: int, t: float,
                           arm: bool) -> float | None:
        ep_timeout = table["axis0.config.watchdog_timeout"]
        ep_enable = table["axis0.config.enable_watchdog"]
        watched = [a for a in axes if a.spec.watchdog_timeout_s > 0.0 or not arm]
        # Per (motor, endpoint): the index of the TxSdo that answers the read.
        want: dict[tuple[str, int], int] = {}
        for a in watched:
            s = a.state
            confirms = arm and s.fw_version is not None and s.fw_version >= (0, 6, 11)
            node = a.spec.node_id
            for ep in (ep_timeout, ep_enable):
                want[(a.spec.name, ep.id)] = a.sdo_count(ep.id) + int(confirms)
            if arm:
                for ep, value in ((ep_timeout, a.spec.watchdog_timeout_s), (ep_enable, True)):
                    self._send(sdo.encode_rx_sdo(node, odrive.SdoOpcode.WRITE, ep.id,
                                                    sdo.pack_sdo_value(value, ep.type)),
                               f"watchdog RxSdo write {ep.path} to {a.where}")
            for ep in (ep_timeout, ep_enable):
                self._send(sdo.encode_rx_sdo(node, odrive.SdoOpcode.READ, ep.id),
                           f"watchdog RxSdo read {ep.path} to {a.where}")
        pairs = [(a, ep) for a in watched for ep in (ep_timeout, ep_enable)]
        t2, _ok = self._poll_until(
            clock, period_s, clock.now() + timeout,
            lambda: all(a.sdo_count(ep.id) > want[(a.spec.name, ep.id)] for a, ep in pairs),
            t, should_stop, max_frames)
        if t2 is None:
            return None
        failures = []
        for a in watched:
            values: dict[str, object] = {}
            why = []
            for ep in (ep_timeout, ep_enable):
                reply = a.sdo_reply(ep.id, want[(a.spec.name, ep.id)])
                if reply is None:
                    why.append(f"no TxSdo answer to the read of {ep.path}")
                    continue
                status, raw = reply
                if status:
                    why.append(f"{ep.path}: SDO error status {status}")
                    continue
                values[ep.path] = sdo.unpack_sdo_value(raw, ep.type)
            read_timeout = values.get(ep_timeout.path)
            read_enable = values.get(ep_enable.path)
            if arm and not why:
                expected = sdo.unpack_sdo_value(
                    sdo.pack_sdo_value(a.spec.watchdog_timeout_s, ep_timeout.type),
                    ep_timeout.type)
                if read_timeout != expected:
                    why.append(f"{ep_timeout.path} reads {read_timeout!r}, wrote {expected!r}")
                if read_enable is not True:
                    why.append(f"{ep_enable.path} reads {read_enable!r}, wrote True")
            old = self.drive_checks[a.spec.name]
            armed = not why and bool(read_enable) and bool(read_timeout)
            detail = ("; ".join(why) if why else
                      f"read back {ep_timeout.path} = {read_timeout!r} s, "
                      f"{ep_enable.path} = {read_enable!r}")
            self.drive_checks[a.spec.name] = replace(
                old, watchdog_timeout_s=None if read_timeout is None else float(read_timeout),
                watchdog_enabled=None if read_enable is None else bool(read_enable),
                armed=armed, detail=detail)
            if why and arm:
                failures.append(f"{a.where}: {'; '.join(why)}")
        if failures:
            raise WatchdogNotArmed(failures, timeout)
        return t2

    def watchdog_summary(self) -> dict[str, object]:
        """What :meth:`verify_drives` established, for ``summary.json``."""
        if not self.drive_watchdog:
            return {"checked": False, "reason": "--no-drive-watchdog: the drives' watchdogs "
                                                "were neither armed nor checked"}
        table = self.endpoints
        return {
            "checked": True,
            "table": None if table is None else table.source,
            "table_fw_version": None if table is None else table.fw_version,
            "table_hw_version": None if table is None else table.hw_version,
            "virtual_table": None if table is None else table.virtual_drive,
            "required_endpoints": sorted(REQUIRED_ENDPOINTS),
            "drives": {n: asdict(c) for n, c in self.drive_checks.items()},
        }

    # ------------------------------------------------------------------ shutdown

    def disable_wait_s(self) -> float:
        """How long :meth:`shut_down` waits for each round of confirmations [s]:
        three heartbeat periods of the slowest ODrive heartbeat (a request for one
        where none is cyclic), at least ``_MIN_CONFIRM_WAIT_S``."""
        periods = [3.0 / rate for a in self._odrive_axes()
                   if (rate := a.spec.cyclic_rates_hz.get("heartbeat", 0.0)) > 0.0]
        return max([_MIN_CONFIRM_WAIT_S, *periods])

    def shut_down(self, clock: Clock, period_s: float, *, estop: bool = False,
                  max_frames: int = 1024, t: float | None = None) -> ShutdownReport:
        """End a run with every drive's own confirmation that it is disarmed.

        1. IDLE to every ODrive and exit motor mode to every MIT motor (``estop``:
           Estop / exit instead), then a bounded wait (:meth:`disable_wait_s`) for an
           IDLE heartbeat from every ODrive and the exit frame's reply from every MIT
           motor (an RTR heartbeat request goes to ODrives without a cyclic one).
        2. The drives that did not confirm get the request again, and the same wait.
        3. Those still silent are e-stopped, and waited for once more.

        Never raises on a send or receive failure: they are listed in the report
        (a bus that fails is where a run must still end).

        Parameters
        ----------
        clock : Clock
        period_s : float
            Time between polls [s].
        estop : bool
            Start with the e-stop (an emergency) instead of IDLE.
        max_frames : int
            Frames handled per poll.
        t : float, optional
            The schedule's last deadline [s] (default: now).

        Returns
        -------
        ShutdownReport
        """
        self._stream_rate_hz = None
        wait = self.disable_wait_s()
        errors: list[str] = []
        t = clock.now() if t is None else t
        for a in self._axis_list:
            a.disable_mark = None

        def send(axes: Sequence[AxisAdapter], hard: bool) -> None:
            for a in axes:
                frame = a.estop_frame() if hard else a.disable_frame()
                what = "e-stop" if hard else "disable"
                try:
                    self._send(frame, f"{what} to {a.where}")
                    if isinstance(a, ODriveAxis) and \
                            a.spec.cyclic_rates_hz.get("heartbeat", 0.0) <= 0.0:
                        self._send(commands.encode_request(a.spec.node_id, Command.HEARTBEAT),
                                   f"Heartbeat request to {a.where}")
                except CommunicationError as exc:
                    errors.append(str(exc))

        def wait_round(t: float) -> float:
            deadline = clock.now() + wait
            while True:
                if all(a.disabled_confirmed() for a in self._axis_list):
                    return t
                if clock.now() >= deadline:
                    return t
                t = max(t, clock.now() - period_s) + period_s
                clock.sleep_until(t)
                try:
                    self.poll(max_frames)
                except (can.CanError, CommunicationError) as exc:  # poll wraps CanError
                    errors.append(f"receive failed while waiting for the drives: {exc}")
                    return t

        send(self._axis_list, estop)
        t = wait_round(t)
        retried = [a for a in self._axis_list if not a.disabled_confirmed()]
        if retried:
            send(retried, estop)
            t = wait_round(t)
        estopped = [a for a in self._axis_list if not a.disabled_confirmed()]
        if estopped:
            send(estopped, True)
            t = wait_round(t)
        report = ShutdownReport({a.spec.name: a.disabled_confirmed() for a in self._axis_list},
                                tuple(a.spec.name for a in retried),
                                tuple(a.spec.name for a in estopped), tuple(errors), wait)
        self.last_shutdown = report
        return report

    def clear_faults(self, names: Iterable[str] | None = None) -> None:
        """Ask the drives to clear their errors, without enabling them.

        ODrive: Clear_Errors.  DAMIAO: ``FF×7 FB`` (the motor stays disabled).
        CubeMars firmware has no clear frame; its error code is cleared by the next
        enter frame, so nothing is sent to it.  The replies update the state.
        """
        for axis in self._selected(names):
            for msg, what in axis.clear_frames():
                self._send(msg, f"{what} to {axis.where}")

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
        return {a.spec.name: a.enabled() for a in self._axis_list if a.enable_mark is not None}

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
        EndpointTableMismatch, WatchdogNotArmed
            :meth:`verify_drives` refused (nothing was armed).
        """
        timeout = self.config.enable_timeout_s if timeout_s is None else float(timeout_s)
        selected = [a.spec.name for a in self._selected(names)]
        self.verify_drives(RealClock(spin_s=0.0), _BLOCKING_POLL_S, timeout)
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
        silent = [a for a in pending if a.feedback_since_mark() == 0]
        for a in self._selected(selected):
            a.enable_mark = None
        if silent:
            who = ", ".join(a.where for a in silent)
            raise CommunicationError(
                f"no feedback within {timeout:.3g} s after the enable request from: {who}"
            )
        why = " | ".join(a.pending_text() for a in pending)
        raise DriveFault(f"not enabled within {timeout:.3g} s: {why}")

    def await_enabled(self, clock: Clock, period_s: float, timeout_s: float | None = None, *,
                      should_stop: Callable[[], bool] | None = None,
                      max_frames: int = 256, t: float | None = None) -> float | None:
        """Verify the drives (:meth:`verify_drives`: firmware against the endpoint
        table, watchdog armed and read back), request enable and wait on ``clock``,
        one poll per period, for closed loop.

        The loop a controller runs on any clock (a simulated one included): every
        ``period_s`` it sleeps until the next deadline, drains the bus and judges the
        enable; it ends when every motor is confirmed with fresh position feedback.

        Parameters
        ----------
        clock : Clock
            Real or simulated; the waits are :meth:`Clock.sleep_until`.
        period_s : float
            Time between polls [s] (the loop period).
        timeout_s : float, optional
            Default ``config.enable_timeout_s``.
        should_stop : callable, optional
            Asked before every wait; True ends the wait early (a stop request).
        max_frames : int
            Frames handled per poll.
        t : float, optional
            The schedule's last deadline [s] (default: now).

        Returns
        -------
        float or None
            The last deadline waited for [s]; None when ``should_stop`` ended the wait.

        Raises
        ------
        EnableTimeout
            Not every motor confirmed with fresh feedback within ``timeout_s``.
        DriveFault
            A motor reports errors after the request.
        EndpointTableMismatch, WatchdogNotArmed, CommunicationError
            :meth:`verify_drives` refused (nothing was armed).
        """
        timeout = self.config.enable_timeout_s if timeout_s is None else float(timeout_s)
        checked = self.verify_drives(clock, period_s, timeout, should_stop=should_stop,
                                     max_frames=max_frames, t=t)
        if checked is None:
            return None
        t = checked
        self.request_enable()
        now = clock.now()
        deadline = now + timeout
        while True:
            if should_stop is not None and should_stop():
                return None
            t += period_s
            clock.sleep_until(t)
            self.poll(max_frames)
            status = self.enable_status()  # raises DriveFault on error bits
            if all(status.values()) and not self.stale():
                return t
            if clock.now() > deadline:
                missing = [n for n, ok in status.items() if not ok] or list(self.stale())
                raise EnableTimeout(missing, timeout)

    def disable(self, names: Iterable[str] | None = None) -> None:
        """Put the motors in IDLE (ODrive) or exit motor mode (MIT); stops streaming."""
        self._stream_rate_hz = None
        for axis in self._selected(names):
            self._send(axis.disable_frame(), f"disable to {axis.where}")

    def estop(self) -> None:
        """Emergency stop every motor (ODrive Estop, MIT exit); tries all before raising.

        Raises
        ------
        CommunicationError
            Listing every motor the stop could not be sent to.
        """
        self._stream_rate_hz = None
        failures = []
        for axis in self._axis_list:
            try:
                self._send(axis.estop_frame(), f"e-stop to {axis.where}")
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

    def _values(self, values: Mapping[str, float] | Sequence[float] | None,
                what: str) -> list[float]:
        """One finite float per motor, in configuration order."""
        if values is None:
            return self._zeros
        if type(values) is np.ndarray and values.shape == self._shape:
            # The control tick's path: plain floats, scalar finiteness checks.
            out = values.tolist()
            if not all(map(math.isfinite, out)):
                bad = [n for n, v in zip(self.names, out, strict=True) if not math.isfinite(v)]
                raise ValueError(f"{what} of {bad} must be finite, got {out}")
            return out
        d = self._per_motor(values, what)
        return [d[n] for n in self.names]

    def _per_motor(self, values: Mapping[str, float] | Sequence[float],
                   what: str) -> dict[str, float]:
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
        pos = self._values(positions, "positions")
        vel = self._values(velocities, "velocities")
        eff = self._values(efforts, "efforts")
        frames: list[can.Message] = []
        clamps: dict[str, tuple[str, ...]] = {}
        nudges: list[tuple[str, str]] = []
        for axis, p, v, e in zip(self._axis_list, pos, vel, eff):  # noqa: B905 (same length)
            msg, clamped, nudged = axis.setpoint(p, v, e)
            if clamped:
                clamps[axis.spec.name] = clamped
            if nudged:
                nudges.extend((axis.spec.name, f) for f in nudged)
            frames.append(msg)
        if clamps or nudges:
            self._count_mit(clamps, nudges)
        send, timeout = self._bus.send, self.config.send_timeout_s
        for msg, axis in zip(frames, self._axis_list):  # noqa: B905 (same length)
            try:  # _send's first attempt, inlined
                send(msg, timeout=timeout)
            except (can.CanOperationError, can.CanTimeoutError) as exc:
                self._resend(msg, axis.setpoint_what, exc)
        return clamps

    def _count_mit(self, clamps: dict[str, tuple[str, ...]],
                   nudges: list[tuple[str, str]]) -> None:
        counters = self._counters
        for name, fields in clamps.items():
            for f in fields:
                key = (name, f)
                counters.mit_clamps[key] = counters.mit_clamps.get(key, 0) + 1
        for key in nudges:
            counters.mit_nudges[key] = counters.mit_nudges.get(key, 0) + 1

