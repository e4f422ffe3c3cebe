"""The firmware-style controller: a cyclic executive with a state machine and safety.

A run is a sequence of tick segments (:mod:`wristctl.control.segments`): a task
scene's approach, then per planned segment a move and its dwell or the cone, and at
the end, or on a fault or a stop request, the controlled stop.  Each tick of a running
segment (:meth:`Controller._tick`; ``docs/running.md``, *The controller*):

1. drain feedback (``driver.poll``) and read the newest pose sample, if any;
2. safety checks: stale feedback, drive error bits, following error;
3. trajectory: the segment's step (Ruckig ``update`` in the scene's space, or the
   analytic cone);
4. inverse kinematics — only for task-space segments;
5. limit checks: motor ranges, statics-predicted tendon tensions and remaining
   lengths, non-finite values (:mod:`wristctl.control.checks`);
6. encode and send the three setpoints;
7. record the tick (:mod:`wristctl.control.telemetry`).

States: DISCONNECTED → ENABLING → READY → RUNNING → STOPPING → READY, and FAULT
(final: a controller runs one scene; the next run is a new controller).  Every
transition is recorded with its reason.  A fault, :meth:`Controller.request_stop`
(Ctrl-C, SIGTERM) or the end of the scene leads to a controlled stop: decelerate
to rest with Ruckig's velocity interface within the stop limits, hold, disable.
The recorder is closed on every path out of :meth:`Controller.run`, so nothing
recorded is lost.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wristctl.canbus.driver import MotorDriver, ShutdownReport
from wristctl.clock import Clock
from wristctl.control.checks import FollowingCheck, LimitCheck, SafetyFault
from wristctl.control.plan import SafetyLimits, Segment
from wristctl.control.predictor import StaticsPredictor
from wristctl.control.realtime import CollectorPause
from wristctl.control.recorder import Recorder
from wristctl.control.segments import Stop, TickSegment, plan_segments
from wristctl.control.settings import ControllerSettings
from wristctl.control.telemetry import TIMES, Cycles, RunStats, TickRow, run_summary
from wristctl.errors import CommunicationError, WristError
from wristctl.interrupts import signal_name
from wristctl.pose import PoseSource
from wristctl.scenes import Scene
from wristctl.trajectory import OnlineTrajectory

FloatArray = NDArray[np.float64]


class State(IntEnum):
    """Controller states."""

    DISCONNECTED = 0
    ENABLING = 1
    READY = 2
    RUNNING = 3
    STOPPING = 4
    FAULT = 5


STATE_NAMES = tuple(s.name for s in State)
_RUNNING = int(State.RUNNING)  # the state a running tick records
_FEEDBACK, _SAFETY, _TRAJECTORY, _IK, _LIMITS, _SEND, _RECORD = (
    TIMES.index(n) for n in TIMES[2:])


@dataclass
class Transition:
    """One state change: time [s], from, to, and why."""

    t: float
    old: str
    new: str
    reason: str


class Controller:
    """Run one scene on a set of drives.

    Parameters
    ----------
    driver : MotorDriver
        Over the (recording) bus.
    clock : Clock
        Real or simulated; the loop waits on it for every deadline.
    settings : ControllerSettings
    scene : Scene
    segments : list of Segment
        From :func:`wristctl.control.plan.build_segments`, already checked offline.
    to_motors : callable
        Scene-space point → joint motor coordinates (IK for task scenes; identity
        for motor scenes).
    predictor : StaticsPredictor
        Tensions, lengths and palm orientation for commanded motors (primed).
    motor_ranges : ndarray, shape (3, 2)
        Allowed joint range per motor (from motors.yaml).
    safety : SafetyLimits
        Tension window [N], smallest remaining tendon length [m], capstan radius [m].
    recorder : Recorder
    pose_source : PoseSource, optional
        Motion capture; tracking error is reported only when one exists.
    start_task : ndarray, shape (3,), optional
        Task-space state at the start (task scenes).
    rate_hz : float, optional
        Overrides ``settings.rate_hz``.
    progress : callable, optional
        Called about once a second of scene time with (elapsed_s, total_s, state).
    """

    def __init__(
        self,
        driver: MotorDriver,
        clock: Clock,
        settings: ControllerSettings,
        scene: Scene,
        segments: list[Segment],
        to_motors: Callable[[FloatArray], FloatArray],
        predictor: StaticsPredictor,
        motor_ranges: FloatArray,
        safety: SafetyLimits,
        recorder: Recorder,
        *,
        pose_source: PoseSource | None = None,
        start_task: FloatArray | None = None,
        rate_hz: float | None = None,
        total_s: float | None = None,
        progress: Callable[[float, float, str], None] | None = None,
    ) -> None:
        self.driver, self.clock, self.settings, self.scene = driver, clock, settings, scene
        self.segments, self.to_motors, self.predictor = segments, to_motors, predictor
        self.motor_ranges = np.asarray(motor_ranges, dtype=float)
        self.safety, self.recorder, self.pose_source = safety, recorder, pose_source
        self.start_task, self.total_s, self.progress = start_task, total_s, progress
        self.rate_hz = float(rate_hz or settings.rate_hz)
        self.dt = 1.0 / self.rate_hz
        self._solves_before = predictor.solves  # the loop's own solves are counted from here
        self.state = State.DISCONNECTED
        self.transitions: list[Transition] = []
        self.faults: list[dict[str, Any]] = []
        self.stats = st = RunStats()
        self._stop_reason: str | None = None
        self._stop_requests = 0  # every request counts: one during the final hold ends it
        self._stop_signal: int | None = None
        self._completed = False  # the scene ran to its end
        # The garbage collector is off during the run; it collects between segments.
        self._gc: CollectorPause | None = None
        self._simulated_clock = bool(getattr(clock, "simulated", False))
        self._cycles = Cycles(self.stats, self.rate_hz, self._simulated_clock,
                              settings.max_stall_s, settings.max_consecutive_misses)
        self.stop_time_s: float | None = None
        self.shutdown: ShutdownReport | None = None  # how the drives confirmed the end
        self.summary: dict[str, Any] | None = None  # written at the end, also on a raise
        self._t0 = self._t_start = 0.0  # clock times of the run's start and motion's tick 0
        self._k = 0  # ticks since _t_start
        self._t_done = 0.0  # time.perf_counter() at the end of the last running tick
        self._progress_every = max(1, round(self.rate_hz))  # ticks between progress calls
        self._times_row = np.full(len(TIMES), np.nan)  # the running tick's durations
        self._limits = LimitCheck(driver.names, self.motor_ranges, predictor, safety)
        self._tel = tel = TickRow(recorder, predictor, self._limits, pose_source, st,
                                  scene.space == "task")
        # The arrays the tick works in: views of its telemetry row.
        self._sp, self._spv, self._fb, self._task = tel.sp, tel.spv, tel.fb, tel.task
        self._feedback = FollowingCheck(driver, tel.fb, tel.fbv, tel.iq,
                                        settings.following_error, st.following_max,
                                        st.following_sq)
        # The last setpoint and velocity that passed every check and left.
        self._sent_sp = [0.0] * 3  # joint units, as plain floats
        self._sent_spv = [0.0] * 3

    @property
    def _sp_sent(self) -> FloatArray:
        """The last setpoint sent [joint units], a copy (:mod:`wristctl.testing.longrun`)."""
        return np.array(self._sent_sp)

    # ----------------------------------------------------------------- control
    def request_stop(self, reason: str, signum: int | None = None) -> None:
        """Ask for a controlled stop at the next tick (signal-handler safe).

        Parameters
        ----------
        reason : str
            Recorded with the transition.
        signum : int, optional
            The signal behind the request: the summary's ``interrupted`` names it.
        """
        self._stop_requests += 1
        if self._stop_reason is None:
            self._stop_reason = reason
            self._stop_signal = signum

    def _transition(self, new: State, reason: str) -> None:
        self.transitions.append(Transition(self._now(), self.state.name, new.name, reason))
        self.state = new

    def _now(self) -> float:
        return self.clock.now() - self._t0

    # -------------------------------------------------------------------- run
    def run(self) -> dict[str, Any]:
        """Enable, run the scene, stop; returns the summary (also in ``summary.json``).

        What can be checked before enabling was checked when the scene was prepared
        (:func:`wristctl.session.prepare`: the loop rate against the bus load and the
        drives' watchdogs), so a refused run sends no frame.  A fault during motion
        does not raise: it ends in a controlled stop (or an e-stop when the bus itself
        failed) and the summary lists it.  A failure while enabling disables every
        drive and raises after the recording is closed.  A stop request
        (:meth:`request_stop`) is honoured in every wait, enabling included; the
        summary then carries ``interrupted``.

        Raises
        ------
        WristError
            The drives could not be enabled.
        """
        self._t0 = self.clock.now()
        # Collected (young generations) and frozen before any drive is armed: the drives'
        # watchdog counts from closed loop.  Off until the run is over; young collections
        # between segments only.
        with CollectorPause() as self._gc:
            return self._enable_and_run()

    def _enable_and_run(self) -> dict[str, Any]:
        """:meth:`run` with the collector paused."""
        try:
            enabled = self._enable()
        except BaseException as exc:
            self._record_fault("enable", f"{type(exc).__name__}: {exc}")
            self._shut_down(estop=False)  # no drive left armed
            self._transition(State.FAULT, f"enable failed: {exc}")
            self._finish()
            raise
        if not enabled:
            self._shut_down(estop=False)  # no drive left armed
            self._transition(State.READY, f"stopped before motion ({self._stop_reason})")
            return self._finish()
        self._transition(State.RUNNING, f"scene {self.scene.name!r}")
        try:
            self._completed = self._run_segments()
            if self._completed:
                self._controlled_stop("scene complete", fault=False)
        except BaseException as exc:
            # Anything unexpected during motion still ends in a stop and a closed
            # recording; it is re-raised unless it is a wristctl error (reported).
            self._record_fault("exception", f"{type(exc).__name__}: {exc}")
            if self.state in (State.RUNNING, State.STOPPING):
                self._emergency(f"{type(exc).__name__}: {exc}")
            summary = self._finish()
            if isinstance(exc, WristError):
                return summary
            raise
        return self._finish()

    def _finish(self) -> dict[str, Any]:
        """Close the recording (its writer writes what is left), then write the summary.

        A recording that could not be written is reported in the summary's
        ``recording.errors`` (naming the file) and makes the run incomplete; the
        summary is returned even when ``summary.json`` itself cannot be written.
        """
        self.recorder.close()
        summary = self.summary = self._summary()
        error = self.recorder.write_summary(summary)
        if error is not None:
            summary["recording"]["errors"].append(error)
            summary["complete"] = False
        return summary

    def _enable(self) -> bool:
        """Enable every drive and wait for closed loop; False when a stop was requested."""
        self._transition(State.ENABLING, "enable the drives")
        if self.driver.await_enabled(self.dt, self.settings.enable_timeout_s,
                                     should_stop=lambda: self._stop_reason is not None) is None:
            return False
        self.driver.start_streaming(self.rate_hz)
        states = self.driver.states()
        self._sp[:] = [states[n].position for n in self.driver.names]
        self._sent_sp = self._sp.tolist()
        self._transition(State.READY, "drives in closed loop")
        return True

    def _shut_down(self, *, estop: bool) -> None:
        """IDLE (or e-stop) every drive and wait, bounded, for each to confirm; a drive
        that does not confirm after a retry and an e-stop is a fault naming it."""
        report = self.shutdown = self.driver.shut_down(self.dt, estop=estop)
        for err in report.errors:
            self._record_fault("communication", f"while disabling: {err}")
        if report.unconfirmed:
            self._record_fault(
                "disable", f"drives {', '.join(report.unconfirmed)} did not confirm they are "
                f"disarmed (no IDLE heartbeat / exit reply within {report.wait_s:.3g} s after "
                "the request, a retry and an e-stop)")

    def _sleep_tick(self, k: int) -> float:
        deadline = self._t_start + k * self.dt
        self.clock.sleep_until(deadline)
        return self.clock.now() - deadline

    # --------------------------------------------------------------- segments
    def _run_segments(self) -> bool:
        """Follow every segment of the plan; False when a stop or fault ended the run
        early (the controlled stop, or the e-stop, has happened by then)."""
        s, task = self.settings, self.scene.space == "task"
        # The scene's planner: every move and dwell continues from its state.
        planner = OnlineTrajectory(s.task_limits if task else s.motor_limits, self.dt,
                                   self.start_task if task else self._sp.copy(),
                                   synchronization=s.synchronization,
                                   enabled=self._planned_axes(task))
        self._t_start = self.clock.now()
        self._k = self._cycles.consecutive = 0  # ticks since _t_start; misses in a row
        approach_from = self._sp.copy() if task else None
        for segment in plan_segments(self.segments, planner, task, approach_from,
                                     self.to_motors, s.motor_limits,
                                     self.safety.capstan_radius_m, self.rate_hz):
            if segment.settle and self._gc is not None:
                self._gc.collect()  # a young collection while the setpoint stands still
            complete = self._follow(segment)
            if segment.dwell:
                self.stats.end_dwell(complete)
            if not complete:
                return False
        return True

    def _planned_axes(self, task: bool) -> list[bool] | None:
        """The axes Ruckig plans: every task-space axis; in motor space only those the
        scene moves (the others are never replanned)."""
        return None if task else list(self.scene.moving_mask)

    def _follow(self, segment: TickSegment) -> bool:
        """Tick ``segment`` until it is done; False on a stop request or a fault, which
        end in a controlled stop (or an e-stop) before this returns."""
        segment.start(self._k, self._sp, self._spv)
        while True:
            self._k += 1
            late = self._sleep_tick(self._k)
            t_start = t_tick = time.perf_counter()
            behind = late
            if late >= self.dt and not self._simulated_clock:
                # A stall: step the segment through the cycles it skipped, uncommanded
                # (Cycles.stall); this tick is then less than a period behind.
                n = self._cycles.stall(late)
                self._k = segment.coast(self._k, n)
                behind = late - n * self.dt
                t_tick = time.perf_counter()  # the feedback stage starts after the coast
            try:
                done = self._tick(segment, t_tick)
            except SafetyFault as exc:
                self._feedback.reported(exc.motors if exc.check == "drive error" else ())
                self._controlled_stop(str(exc), fault=True, during=segment)
                return False
            except CommunicationError as exc:
                self._record_fault("communication", str(exc))
                self._emergency(str(exc))
                return False
            # Book the running tick: ``late`` is when it woke against its deadline (the
            # lateness statistics), ``behind`` how late it still was after skipping
            # cycles a stall missed (the miss rule).
            self._cycles.running(self._book(self._t_done - t_start, late, behind))
            if self.progress is not None and self.stats.ticks % self._progress_every == 0:
                self.progress(self._now(), self.total_s or math.nan, self.state.name)
            if self._stopped(segment):
                return False
            if done:
                return True

    def _stopped(self, segment: TickSegment) -> bool:
        """After a tick: begin the controlled stop that a timing fault, a failed
        recording or a stop request asks for; True when one did."""
        if self._cycles.fault is not None:
            self._controlled_stop(self._cycles.fault, fault=True, during=segment)
        elif self.recorder.error is not None:
            self._controlled_stop(f"the recording failed: {self.recorder.error}",
                                  fault=True, kind="recording", during=segment)
        elif self._stop_reason is not None:
            self._controlled_stop(self._stop_reason, fault=False, during=segment)
        else:
            return False
        return True

    def _book(self, compute: float, late: float, behind: float) -> bool:
        """The bookkeeping every tick shares, stopping ones included: count it, keep its
        durations and telemetry row; True when its command was missed."""
        missed = self._cycles.book(self._times_row, compute, late, behind)
        self._tel.commit(compute)
        return missed

    # ------------------------------------------------------------------ tick
    def _tick(self, segment: TickSegment, t0: float) -> bool:
        """One checked tick of a running segment, begun at ``t0`` (``time.perf_counter``,
        the compute's start); True once the segment is done.  The end of its compute
        is ``_t_done``.

        Raises
        ------
        SafetyFault
            A check failed: nothing of this tick was sent.
        CommunicationError
            The bus failed.
        """
        d = self.driver
        r = self._times_row = self.stats.times.row()
        clock = time.perf_counter
        d.poll()
        now = self.clock.now()
        t1 = clock()
        # The last setpoint, as floats: what _sp held since it left (a running tick
        # begins only after one that passed and sent, or after the enable).
        last = self._sent_sp
        self._feedback.check(now, last)
        t2 = clock()
        done = segment.step(self._k)
        t3 = clock()
        task = segment.task
        if task:
            self._task[...] = segment.position
            motors = self.to_motors(segment.position)
        else:
            motors = segment.position
        t4 = clock()
        # Elementwise arithmetic on plain floats (the same IEEE operations as numpy's).
        sp = motors.tolist()
        if task:  # over the cycles since the last command (more than one after a stall)
            f = self.rate_hz / (1 + self._cycles.coasted)
            spv = [(a - b) * f for a, b in zip(sp, last)]  # noqa: B905
            self._spv[...] = spv
        else:
            velocity = segment.velocity
            spv = velocity.tolist()
            self._spv[...] = velocity  # an array's copy costs less than a list's
        self._sp[...] = motors  # [...]: no slice object, numpy's shortest copy
        self._limits.check(sp, spv, self._sp)
        t5 = clock()
        try:
            d.send_setpoints(self._sp, self._spv)
        except ValueError as exc:  # the driver's own range/velocity guard
            raise SafetyFault(f"setpoint refused by the driver: {exc}") from exc
        self._sent_sp, self._sent_spv = sp, spv  # fresh lists: kept, not copied
        t6 = clock()
        self._tel.record(self._t0, now, _RUNNING, True, segment.index, segment.dwell)
        t7 = self._t_done = clock()
        r[_FEEDBACK] = t1 - t0
        r[_SAFETY] = t2 - t1
        r[_TRAJECTORY] = t3 - t2
        if task:
            r[_IK] = t4 - t3
        r[_LIMITS] = t5 - t4
        r[_SEND] = t6 - t5
        r[_RECORD] = t7 - t6
        return done

    # ------------------------------------------------------------------ stop
    def _record_fault(self, kind: str, detail: str) -> None:
        self.faults.append(dict(t_s=self._now(), kind=kind, detail=detail, state=self.state.name))

    def _controlled_stop(self, reason: str, *, fault: bool, kind: str = "safety",
                         during: TickSegment | None = None) -> None:
        """Follow a :class:`~wristctl.control.segments.Stop` from the last command that
        was checked and sent (the one that tripped a check never left), then disable.

        ``during`` is the segment the stop interrupts (None: the scene is complete).  A
        stop request that arrives during the stop (after the one that began it, if
        any) ends the hold at once: the drives are disabled as soon as they rest.  A
        drive error first reported during the stop or the disabling is a fault too
        (:meth:`~wristctl.control.checks.FeedbackCheck.new_drive_errors`).
        """
        if fault:
            self._record_fault(kind, reason)
        requests = self._stop_requests
        self._transition(State.STOPPING, reason)
        self._sp[:] = self._sent_sp
        self._spv[:] = self._sent_spv
        stop = Stop.of(self.settings, self.rate_hz, dwell=during is not None and during.dwell)
        stop.start(self._k, self._sp, self._spv)
        t_fault = self.clock.now()
        try:
            while True:
                self._k += 1
                late = self._sleep_tick(self._k)
                t_start = time.perf_counter()
                held = self._stopping_tick(stop)
                self._book(time.perf_counter() - t_start, late, late)
                if held or (stop.resting and self._stop_requests > requests):
                    break
        except CommunicationError as exc:
            self._record_fault("communication", f"during the controlled stop: {exc}")
            self._emergency(str(exc))
            return
        self._shut_down(estop=False)
        now = self.clock.now()
        if errors := self._feedback.new_drive_errors(now):
            self._record_fault("drive error", f"drive error while disabling: {errors}")
        self.stop_time_s = now - t_fault
        self._transition(State.FAULT if fault else State.READY,
                         f"stopped and disabled ({reason})")

    def _stopping_tick(self, stop: Stop) -> bool:
        """One tick of the stop: its feedback is recorded, never checked, and its
        setpoint is clipped into the motor ranges; True once the hold is over."""
        self._times_row = self.stats.times.row()
        self.driver.poll()
        now = self.clock.now()
        held = stop.step(self._k)
        self._sp[...] = stop.position
        self._spv[...] = stop.velocity
        if errors := self._feedback.record_only(now):
            self._record_fault("drive error", f"drive error during the controlled stop: {errors}")
        clipped = np.clip(self._sp, self.motor_ranges[:, 0], self.motor_ranges[:, 1])
        self.driver.send_setpoints(clipped, self._spv)
        self._tel.record(self._t0, now, int(self.state), False, stop.index, stop.dwell)
        return held

    def _emergency(self, reason: str) -> None:
        """The bus cannot carry a controlled stop: e-stop what can be reached."""
        self._shut_down(estop=True)
        self._transition(State.FAULT, f"emergency stop: {reason}")

    # --------------------------------------------------------------- summary
    def _summary(self) -> dict[str, Any]:
        return run_summary(
            self.stats, self.scene, self.rate_hz, duration_s=self._now(),
            final_state=self.state.name, completed=self._completed,
            interrupted=None if self._stop_signal is None else {
                "signal": signal_name(self._stop_signal), "reason": self._stop_reason},
            faults=self.faults, transitions=[
                {"t_s": t.t, "old": t.old, "new": t.new, "reason": t.reason}
                for t in self.transitions],
            tracked=self.pose_source is not None, driver=self.driver, recorder=self.recorder,
            solves_in_loop=self.predictor.solves - self._solves_before,
            garbage_collector=None if self._gc is None else self._gc.summary(),
            stop_time_s=self.stop_time_s, shutdown=self.shutdown)
