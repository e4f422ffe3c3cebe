"""The drives' lifecycle: the preflight, the enable, and the confirmed end of a run.

Before closed loop, :meth:`DriveLifecycle.verify_drives` asks every ODrive for
Get_Version and refuses (:class:`EndpointTableMismatch`) unless the endpoint table's
``fw_version`` (and ``hw_version`` where it has one) are the drive's; then it turns
each ODrive's watchdog on over SDO with the motor's ``watchdog_timeout_s`` and reads
it back (:class:`WatchdogNotArmed` when a drive does not confirm).
:meth:`~DriveLifecycle.await_enabled` (on the driver's clock, real or simulated)
and :meth:`~DriveLifecycle.enable` (blocking, wall time) send the enable sequence and
wait for closed loop;
:meth:`~DriveLifecycle.shut_down` ends a run with every drive's own confirmation that
it is disarmed (:class:`ShutdownReport`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, replace
from typing import TYPE_CHECKING

import can

from wristctl.canbus.axes import AxisAdapter, ODriveAxis
from wristctl.canbus.odrive import Command, commands, sdo
from wristctl.canbus.odrive.endpoints import REQUIRED_ENDPOINTS, EndpointTable, version_text
from wristctl.clock import Clock
from wristctl.errors import CommunicationError, ConfigError, DriveFault

if TYPE_CHECKING:
    from wristctl.config.motors import MotorsConfig

FIRMWARE_RELEASES = "https://docs.odriverobotics.com/releases/firmware"
"""Where ODrive publishes the ``flat_endpoints.json`` of every firmware release."""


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


# Poll period of the blocking enable() [s].
_BLOCKING_POLL_S = 0.002


# The shortest wait for the drives to confirm the end of a run [s].
_MIN_CONFIRM_WAIT_S = 0.1


class DriveLifecycle:
    """Enable, preflight and shutdown: the part of
    :class:`~wristctl.canbus.driver.MotorDriver` that arms and disarms the drives
    (mixed into it; it uses the driver's bus, adapters, send and poll)."""

    config: MotorsConfig
    endpoints: EndpointTable | None
    drive_watchdog: bool
    drive_checks: dict[str, DriveCheck]
    last_shutdown: ShutdownReport | None
    _bus: can.BusABC
    _clock: Clock  # every wait of the lifecycle
    _axes: dict[str, AxisAdapter]
    _axis_list: tuple[AxisAdapter, ...]
    _stream_rate_hz: float | None
    _send: Callable[[can.Message, str], None]
    _selected: Callable[[Iterable[str] | None], list[AxisAdapter]]
    _axis: Callable[[str], AxisAdapter]
    handle: Callable[[can.Message], str | None]
    poll: Callable[[int], int]
    stale: Callable[..., tuple[str, ...]]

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
        self.verify_drives(_BLOCKING_POLL_S, timeout)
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

    def await_enabled(self, period_s: float, timeout_s: float | None = None, *,
                      should_stop: Callable[[], bool] | None = None,
                      max_frames: int = 256, t: float | None = None) -> float | None:
        """Verify the drives (:meth:`verify_drives`: firmware against the endpoint
        table, watchdog armed and read back), request enable and wait on the driver's
        clock, one poll per period, for closed loop.

        The loop a controller runs on any clock (a simulated one included): every
        ``period_s`` it sleeps until the next deadline, drains the bus and judges the
        enable; it ends when every motor is confirmed with fresh position feedback.

        Parameters
        ----------
        period_s : float
            Time between polls [s] (the loop period); the waits are the driver's
            :meth:`Clock.sleep_until`, real or simulated.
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
        checked = self.verify_drives(period_s, timeout, should_stop=should_stop,
                                     max_frames=max_frames, t=t)
        if checked is None:
            return None
        t = checked
        self.request_enable()
        now = self._clock.now()
        deadline = now + timeout
        while True:
            if should_stop is not None and should_stop():
                return None
            t += period_s
            self._clock.sleep_until(t)
            self.poll(max_frames)
            status = self.enable_status()  # raises DriveFault on error bits
            if all(status.values()) and not self.stale():
                return t
            if self._clock.now() > deadline:
                missing = [n for n, ok in status.items() if not ok] or list(self.stale())
                raise EnableTimeout(missing, timeout)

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
            self._send(sdo.encode_rx_sdo(a.spec.node_id, sdo.SdoOpcode.READ, ep.id),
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

    def _poll_until(self, period_s: float, deadline: float,
                    done: Callable[[], bool], t: float,
                    should_stop: Callable[[], bool] | None, max_frames: int
                    ) -> tuple[float | None, bool]:
        """Poll once per period on the driver's clock until ``done()`` or ``deadline`` [s].

        Returns (last deadline waited for, done); (None, False) when ``should_stop``
        ended the wait.
        """
        while True:
            if done():
                return t, True
            if should_stop is not None and should_stop():
                return None, False
            if self._clock.now() > deadline:
                return t, False
            t = max(t, self._clock.now() - period_s) + period_s
            self._clock.sleep_until(t)
            self.poll(max_frames)

    def verify_drives(self, period_s: float, timeout_s: float | None = None, *,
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
        period_s : float
            Time between polls [s] (the driver's :meth:`Clock.sleep_until`).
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
        now = self._clock.now()
        t = now if t is None else t
        axes = self._odrive_axes()
        table = self.endpoints
        if not self.drive_watchdog or not axes or table is None:
            return t
        marks = {a.spec.name: a.state.versions for a in axes}
        for a in axes:
            self._send(a.version_request(), f"Get_Version request to {a.where}")
        t, ok = self._poll_until(
            period_s, now + timeout,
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
        return self._watchdog_readback(period_s, timeout, axes, table, should_stop,
                                       max_frames, t, arm)

    def _watchdog_readback(self, period_s: float, timeout: float,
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
                    self._send(sdo.encode_rx_sdo(node, sdo.SdoOpcode.WRITE, ep.id,
                                                    sdo.pack_sdo_value(value, ep.type)),
                               f"watchdog RxSdo write {ep.path} to {a.where}")
            for ep in (ep_timeout, ep_enable):
                self._send(sdo.encode_rx_sdo(node, sdo.SdoOpcode.READ, ep.id),
                           f"watchdog RxSdo read {ep.path} to {a.where}")
        pairs = [(a, ep) for a in watched for ep in (ep_timeout, ep_enable)]
        t2, _ok = self._poll_until(
            period_s, self._clock.now() + timeout,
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

    def disable_wait_s(self) -> float:
        """How long :meth:`shut_down` waits for each round of confirmations [s]:
        three heartbeat periods of the slowest ODrive heartbeat (a request for one
        where none is cyclic), at least ``_MIN_CONFIRM_WAIT_S``."""
        periods = [3.0 / rate for a in self._odrive_axes()
                   if (rate := a.spec.cyclic_rates_hz.get("heartbeat", 0.0)) > 0.0]
        return max([_MIN_CONFIRM_WAIT_S, *periods])

    def shut_down(self, period_s: float, *, estop: bool = False,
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
        period_s : float
            Time between polls [s] (the driver's :meth:`Clock.sleep_until`).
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
        t = self._clock.now() if t is None else t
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
            deadline = self._clock.now() + wait
            while True:
                if all(a.disabled_confirmed() for a in self._axis_list):
                    return t
                if self._clock.now() >= deadline:
                    return t
                t = max(t, self._clock.now() - period_s) + period_s
                self._clock.sleep_until(t)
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
