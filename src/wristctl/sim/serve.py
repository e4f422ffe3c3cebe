"""Serving the virtual wrist in real time on a bus (``wristctl sim``).

:class:`Server` runs the loop of a virtual-wrist process: it steps the drives and the
plant (:meth:`VirtualWrist.check`), injects the scheduled faults once a drive has
entered closed loop, hides the palm from the motion capture for a while, and hands
every new motion-capture sample to the pose outputs (a UDP publisher, a CSV file on
the run's time base).  The command line (``cli/sim_cmd.py``) only parses, opens the
bus and the files, and prints; what the loop did is a :class:`ServeReport`.
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, TextIO

from wristctl.pose import CSV_COLUMNS
from wristctl.sim.wrist import VirtualWrist

DRIVE_FAULTS = ("silence", "error", "reboot")
"""Faults a drive can be given: cut off the bus, report DRV_FAULT and disarm, reboot."""
UNPLUG = "unplug"
"""The emulated slcan adapter's terminal closes (the adapter is pulled out)."""


@dataclass(frozen=True, order=True)
class Injection:
    """A fault ``after_s`` seconds after the first drive entered closed loop.

    Attributes
    ----------
    after_s : float
        Delay after closed loop [s].
    kind : str
        One of :data:`DRIVE_FAULTS`, or :data:`UNPLUG`.
    motor : str
        The motor name (empty for :data:`UNPLUG`).
    """

    after_s: float
    kind: str
    motor: str = ""


@dataclass
class ServeReport:
    """What a :meth:`Server.run` did (printed by ``wristctl sim`` when it stops).

    Attributes
    ----------
    elapsed_s : float
        Time served [s].
    occluded : int
        Motion-capture samples sent without a pose (flagged not tracked).
    unplugged : bool
        The run ended because the adapter was unplugged by an injection.
    """

    elapsed_s: float = 0.0
    occluded: int = 0
    unplugged: bool = False


@dataclass
class PoseOutputs:
    """Where the motion-capture samples go.

    Attributes
    ----------
    publisher : object or None
        A :class:`wristctl.pose_stream.PoseStreamPublisher` (``publish``,
        ``publish_lost``), or None.
    csv_file : TextIO or None
        An open text file for the samples on the run's time base (header written by
        :class:`Server`), or None.
    """

    publisher: Any = None
    csv_file: TextIO | None = None
    _writer: Any = field(default=None, repr=False)

    def start(self) -> None:
        """Write the CSV header."""
        if self.csv_file is not None:
            self._writer = csv.writer(self.csv_file)
            self._writer.writerow(CSV_COLUMNS)

    def send(self, new: list[Any], hidden: list[Any], t_run: float | None) -> None:
        """Publish ``new`` samples (``hidden`` ones as lost) and write the visible ones
        captured from the run's ``t_s = 0`` (``t_run``, wall time [s]) on."""
        if self.publisher is not None:
            for sample in new:
                if sample in hidden:
                    self.publisher.publish_lost(sample.t)
                else:
                    self.publisher.publish(sample)
        if self._writer is not None and t_run is not None:
            for sample in new:
                if sample.t >= t_run and sample not in hidden:
                    self._writer.writerow([repr(x) for x in
                                           (sample.t - t_run, *sample.as_row()[1:])])
            self.csv_file.flush()


def armed(wrist: VirtualWrist) -> bool:
    """Is any drive of ``wrist`` in closed loop (ODrive) or motor mode (MIT)?"""
    from wristctl.canbus.odrive import AxisState

    return any(getattr(d, "state", None) is AxisState.CLOSED_LOOP_CONTROL
               or getattr(d, "enabled", False) for d in wrist.drives.values())


def occluded(t: float, t_armed: float, occlusion: tuple[float, float]) -> bool:
    """Is a sample captured at ``t`` [s] inside the occlusion window (``(after_s,
    for_s)`` after ``t_armed``)?"""
    start = t_armed + occlusion[0]
    return start <= t < start + occlusion[1]


class StopRequest(Protocol):
    """What :meth:`Server.run` polls: a :class:`threading.Event` set by another thread,
    or a :class:`~wristctl.interrupts.StopFlag` set by a signal handler."""

    def is_set(self) -> bool: ...

    def wait(self, timeout: float) -> bool: ...


class Server:
    """The loop of a virtual-wrist process.

    Parameters
    ----------
    wrist : VirtualWrist
        The drives and plant, on their bus, with a real clock.
    injections : list of Injection
        Faults to inject (drive faults name a motor of ``wrist``).
    outputs : PoseOutputs
        Where the motion-capture samples go.
    duration_s : float or None
        Stop after this long [s]; None serves until :meth:`run`'s ``stop`` is set.
    occlusion : (float, float) or None
        ``(after_s, for_s)``: hide the palm for ``for_s`` seconds, ``after_s`` after
        closed loop.
    unplug : callable or None
        Pulls the adapter out (``SlcanPtyBus.unplug``); needed for :data:`UNPLUG`.
    log : callable
        Takes one line for the operator (stderr).

    Raises
    ------
    ValueError
        An injection names an unknown kind or motor, or an unplug without an adapter.
    """

    def __init__(self, wrist: VirtualWrist, injections: list[Injection], outputs: PoseOutputs,
                 *, duration_s: float | None = None,
                 occlusion: tuple[float, float] | None = None,
                 unplug: Callable[[], None] | None = None,
                 log: Callable[[str], None] = print) -> None:
        for inj in injections:
            if inj.kind == UNPLUG:
                if unplug is None:
                    raise ValueError("an unplug injection needs the emulated adapter (--slcan)")
            elif inj.kind not in DRIVE_FAULTS:
                raise ValueError(f"fault kind must be one of {[*DRIVE_FAULTS, UNPLUG]}, "
                                 f"got {inj.kind!r}")
        unknown = [i.motor for i in injections if i.kind != UNPLUG and i.motor not in wrist.drives]
        if unknown:
            raise ValueError(f"--fault names unknown motor(s) {unknown}; configured: "
                             f"{list(wrist.drives)}")
        self.wrist = wrist
        self.pending = sorted(injections)
        self.outputs = outputs
        self.duration_s = duration_s
        self.occlusion = occlusion
        self.unplug = unplug
        self.log = log
        self.report = ServeReport()
        # Poll the pose stream four times per sample period (the publisher's delay);
        # faster while a fault waits for its moment.
        wait = 0.25 * wrist.mocap.period_s if outputs.publisher is not None else 0.05
        self.wait_s = min(wait, 0.002) if self.pending else wait

    def run(self, stop: StopRequest) -> ServeReport:
        """Serve until ``stop`` is set, the duration has passed or the adapter was
        unplugged; returns (and keeps in :attr:`report`) what was done."""
        wrist, rep = self.wrist, self.report
        self.outputs.start()
        t_start = wrist.clock.now()
        t_armed: float | None = None
        last = -float("inf")
        try:
            while not stop.is_set():
                now = wrist.clock.now()
                if self.duration_s is not None and now - t_start >= self.duration_s:
                    break
                wrist.check()
                if t_armed is None and armed(wrist):
                    t_armed = now
                    self.log(f"wristctl sim: a drive entered closed loop at "
                             f"{now - t_start:.3f} s")
                if t_armed is not None and self._inject_due(now - t_armed):
                    break  # unplugged: nothing is served any more
                new = wrist.pose_source.samples(last, now)
                if new:
                    last = new[-1].t
                hidden = ([s for s in new if occluded(s.t, t_armed, self.occlusion)]
                          if t_armed is not None and self.occlusion is not None else [])
                rep.occluded += len(hidden)
                # The run's t_s = 0 is the first command the drives received.
                self.outputs.send(new, hidden, wrist.first_command_t)
                stop.wait(self.wait_s)
        finally:
            rep.elapsed_s = wrist.clock.now() - t_start
        return rep

    def _inject_due(self, since_armed_s: float) -> bool:
        """Inject every fault whose time has come; True once the adapter is unplugged."""
        while self.pending and since_armed_s >= self.pending[0].after_s:
            inj = self.pending.pop(0)
            if inj.kind == UNPLUG:
                self.unplug()
                self.report.unplugged = True
                self.log(f"wristctl sim: injected unplug of the slcan adapter "
                         f"{inj.after_s:g} s after closed loop; stopping")
                return True
            if inj.kind == "silence":
                self.wrist.silence(inj.motor)
            elif inj.kind == "error":
                self.wrist.raise_error(inj.motor)
            else:
                self.wrist.reboot(inj.motor)
            self.log(f"wristctl sim: injected {inj.kind} on {inj.motor} {inj.after_s:g} s "
                     "after closed loop")
        return False
