"""The motor driver: the three drives of ``config/motors.yaml`` over any ``can.BusABC``.

The driver is a thin layer over the pure codecs (:mod:`~wristctl.canbus.odrive`,
:mod:`~wristctl.canbus.mit`) and the joint ↔ motor conversion
(:meth:`~wristctl.config.motors.MotorSpec.turns_from_joint` and its siblings),
with one adapter per protocol (:mod:`~wristctl.canbus.axes`) for every frame
whose form depends on it.  It holds no bus of its own: the caller opens the
bus (in a ``with`` block) and passes it in.

This module is the driver's feedback side (frames in, the motors' state) and its
sends; the setpoint stream and its bus budget are :mod:`~wristctl.canbus.stream`'s,
the preflight, enable and confirmed shutdown :mod:`~wristctl.canbus.lifecycle`'s.

Two layers:

* a **non-blocking core** a controller on a simulated clock can drive:
  :meth:`MotorDriver.handle` parses one received frame, :meth:`~MotorDriver.poll`
  drains the bus with ``recv(timeout=0)``, :meth:`~MotorDriver.request_enable` and
  :meth:`~MotorDriver.enable_status` split the enable sequence,
  :meth:`~MotorDriver.send_setpoints` streams one cycle, :meth:`~MotorDriver.state`
  returns per-motor :class:`MotorState` stamped by the driver's :class:`~wristctl.clock.Clock`;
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

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import can
import numpy as np

from wristctl.canbus.axes import (
    AxisAdapter,
    MitAxis,
    MitState,
    MotorState,
    ODriveAxis,
    ODriveState,
)
from wristctl.canbus.lifecycle import (
    DriveCheck,
    DriveLifecycle,
    EnableTimeout,
    EndpointTableMismatch,
    ShutdownReport,
    WatchdogNotArmed,
)
from wristctl.canbus.odrive import Command, layout
from wristctl.canbus.odrive.endpoints import EndpointTable, load_endpoints
from wristctl.canbus.stream import BusLoadError, LoopRateError, SetpointStream
from wristctl.clock import Clock, RealClock
from wristctl.errors import CommunicationError

if TYPE_CHECKING:
    from wristctl.config.motors import MotorsConfig

# What the driver's methods raise and return, importable with it.
__all__ = ["BusLoadError", "DriveCheck", "DriverCounters", "EnableTimeout",
           "EndpointTableMismatch", "LoopRateError", "MitState", "MotorDriver", "MotorState",
           "ODriveState", "ShutdownReport", "WatchdogNotArmed"]

_COMMANDS = {int(c): c for c in Command}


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


class MotorDriver(DriveLifecycle, SetpointStream):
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
        drv.enable()                     # or await_enabled(period)
        drv.start_streaming(rate_hz)     # refuses above max_bus_load (BusLoadError)
        every tick:
            drv.poll()
            states = drv.states()        # check .stale / .faulted
            drv.send_setpoints(q, qd, effort)
        drv.shut_down(period)            # IDLE confirmed by every drive (e-stop if not)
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
        # What feedback_into and stale_at read per motor, gathered once: the live state
        # record, the feedback timeout [s] and whether the drive reports Iq (an ODrive's
        # Get_Iq; an MIT reply carries none).
        self._feedback = tuple((a.state, a.spec.feedback_timeout_s, isinstance(a, ODriveAxis))
                               for a in self._axis_list)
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
        # Every standard id an ODrive axis parses, resolved once to its parser: what
        # handle() would find through the MIT checks, the node, the command and the
        # axis' handlers.
        self._odrive_routes: dict[int, tuple[Callable[[can.Message], None], str]] = {}
        for node, a in self._odrive_by_node.items():
            for cmd in layout.DRIVE_TO_HOST:
                aid = (node << layout.CMD_ID_BITS) | int(cmd)
                if (a.handles(cmd) and aid not in self._mit_by_host
                        and aid not in self._mit_ids):
                    self._odrive_routes[aid] = (a.parser(cmd), a.spec.name)
        self._counters = DriverCounters()
        self._stream_rate_hz: float | None = None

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
        stale: tuple[str, ...] = ()
        for s, timeout, _ in self._feedback:
            t = s.t_position
            if t is None or (now - t) > timeout:
                stale += (s.name,)
        return stale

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
        stale: tuple[str, ...] = ()
        faulted: tuple[str, ...] = ()
        nan = np.nan
        for j, (s, timeout, has_iq) in enumerate(self._feedback):
            # s is the live record: read, never handed out.
            tp = s.t_position
            if tp is None or (t - tp) > timeout:
                stale += (s.name,)
            if s.faulted:
                faulted += (s.name,)
            p, v = s.position, s.velocity
            position[j] = nan if p is None else p
            velocity[j] = nan if v is None else v
            i_q = s.iq_measured_A if has_iq else None
            iq[j] = nan if i_q is None else i_q
        return stale, faulted

    def _axis(self, name: str) -> AxisAdapter:
        try:
            return self._axes[name]
        except KeyError:
            raise KeyError(f"no motor {name!r}; configured: {list(self.names)}") from None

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
            parse, name = route
            try:
                parse(msg)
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
        recv, handle = self._bus.recv, self.handle
        while n < max_frames:
            try:
                msg = recv(timeout=0.0)
            except can.CanError as exc:  # e.g. a malformed udp_multicast datagram
                raise CommunicationError(
                    f"receiving from {getattr(self._bus, 'channel_info', 'the bus')}: {exc}"
                ) from exc
            if msg is None:
                break
            handle(msg)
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
