"""The firmware-style controller: a cyclic executive with a state machine and safety.

Each tick (``docs/running.md``, *The controller*):

1. drain feedback (``driver.poll``) and read the newest pose sample, if any;
2. safety checks: stale feedback, drive error bits, following error;
3. trajectory: Ruckig ``update`` in the scene's space (or the analytic cone);
4. inverse kinematics — only for task-space scenes;
5. limit checks: motor ranges, statics-predicted tendon tensions and remaining
   lengths, non-finite values;
6. encode and send the three setpoints;
7. record the tick.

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
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wristctl.canbus.driver import MotorDriver, ShutdownReport
from wristctl.canbus.stream import check_loop_rate
from wristctl.clock import Clock
from wristctl.control.plan import SafetyLimits, Segment, cone_reference
from wristctl.control.predictor import StaticsPredictor
from wristctl.control.realtime import CollectorPause
from wristctl.control.recorder import COLUMN, Recorder
from wristctl.control.settings import ControllerSettings
from wristctl.control.timing import TickTimes
from wristctl.errors import CommunicationError, WristError
from wristctl.interrupts import signal_name
from wristctl.pose import PoseSample, PoseSource
from wristctl.scenes import Scene
from wristctl.schema import SUMMARY_SCHEMA_VERSION
from wristctl.statics.rotations import quaternion_from_tilt_floats, swing_twist_floats
from wristctl.trajectory import AxisLimits, OnlineTrajectory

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
STAGES = ("feedback", "safety", "trajectory", "ik", "limits", "send", "record")
TIMES = ("compute", "lateness", *STAGES)
"""The columns of :attr:`RunStats.times`: the tick's compute and lateness, then its stages."""
_COMPUTE, _LATENESS, _FEEDBACK, _SAFETY, _TRAJECTORY, _IK, _LIMITS, _SEND, _RECORD = (
    TIMES.index(n) for n in TIMES)


(_C_T, _C_STATE, _C_SEGMENT, _C_DWELL, _C_RX, _C_RY, _C_K, _C_PX, _C_PY, _C_PZ, _C_QW, _C_QX,
 _C_QY, _C_QZ, _C_TMIN, _C_TMAX, _C_LMIN, _C_POSE_T, _C_PALM_PX, _C_PALM_PY, _C_PALM_PZ,
 _C_PALM_QW, _C_PALM_QX, _C_PALM_QY, _C_PALM_QZ, _C_COMPUTE) = (COLUMN[n] for n in (
    "t_s", "state", "segment", "dwell", "cmd_rx_deg", "cmd_ry_deg", "cmd_stiffness_N_per_m",
    "cmd_px_m", "cmd_py_m", "cmd_pz_m", "cmd_qw", "cmd_qx", "cmd_qy", "cmd_qz",
    "tension_min_N", "tension_max_N", "tendon_length_min_m", "pose_t_s", "palm_px_m",
    "palm_py_m", "palm_pz_m", "palm_qw", "palm_qx", "palm_qy", "palm_qz", "tick_compute_s"))
"""Telemetry columns the tick writes, by index."""


def first_errors(text: str, keep: int = 3) -> str:
    """A drive's decoded errors (``"NAME (text); ..."``), at most ``keep`` of them and
    how many more: a drive (or a spoofed frame) reporting every bit would otherwise
    make a fault line of ~2000 characters.

    Parameters
    ----------
    text : str
        The drive's ``error_text``.
    keep : int
        Errors named in full.
    """
    parts = text.split("; ")
    if len(parts) <= keep:
        return text
    return "; ".join(parts[:keep]) + f"; and {len(parts) - keep} more"


class SafetyFault(WristError):
    """A safety check failed during motion (the message says which and by how much)."""


@dataclass
class Transition:
    """One state change: time [s], from, to, and why."""

    t: float
    old: str
    new: str
    reason: str


@dataclass
class RunStats:
    """Running statistics of a run (all cheap, updated in place every tick)."""

    ticks: int = 0
    overruns: int = 0
    max_consecutive_missed: int = 0
    sent: int = 0
    times: TickTimes = field(default_factory=lambda: TickTimes(TIMES))
    following_max: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    following_sq: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    tracking_sq: float = 0.0
    tracking_n: int = 0
    tracking_max: float = 0.0
    twist_max: float = 0.0
    stalls: int = 0
    skipped_cycles: int = 0
    longest_stall_s: float = 0.0
    dwell_errors: list[float] = field(default_factory=list)
    last_dwell_error: float | None = None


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
        self.driver = driver
        self.clock = clock
        self.settings = settings
        self.scene = scene
        self.segments = segments
        self.to_motors = to_motors
        self.predictor = predictor
        self.motor_ranges = np.asarray(motor_ranges, dtype=float)
        self._ranges = tuple((float(lo), float(hi)) for lo, hi in self.motor_ranges)
        self.safety = safety
        self.recorder = recorder
        self.pose_source = pose_source
        self.start_task = start_task
        self.rate_hz = float(rate_hz or settings.rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.total_s = total_s
        self.progress = progress
        self._solves_before = predictor.solves  # the loop's own solves are counted from here
        self.state = State.DISCONNECTED
        self.transitions: list[Transition] = []
        self.faults: list[dict[str, Any]] = []
        self.stats = RunStats()
        self._stop_reason: str | None = None
        self._stop_requests = 0  # every request counts: one during the final hold ends it
        self._stop_signal: int | None = None
        self._completed = False  # the scene ran to its end
        # The garbage collector is off during the run; it collects between segments.
        self._gc: CollectorPause | None = None
        self._row: NDArray[np.float64] | None = None  # telemetry row of the running tick
        self._simulated_clock = bool(getattr(clock, "simulated", False))
        self._coasted = 0  # cycles skipped before the running tick (a stall)
        self._joint_units = tuple(driver.config.motor(n).joint_unit for n in driver.names)
        self._timing_fault: str | None = None
        self.stop_time_s: float | None = None
        self.shutdown: ShutdownReport | None = None  # how the drives confirmed the end
        self.summary: dict[str, Any] | None = None  # written at the end, also on a raise
        self._t0 = 0.0
        self._t_start = 0.0  # clock time of tick 0 of the motion
        self._k = 0  # ticks since _t_start
        self._consecutive = 0  # consecutive missed cycles
        self._traj = OnlineTrajectory(settings.motor_limits, self.dt, np.zeros(3))  # at rest
        self._times_row = np.full(len(TIMES), np.nan)  # the running tick's durations
        self._p_pred = np.full(3, np.nan)  # palm pose predicted for the last checked command
        self._q_pred = np.full(4, np.nan)
        self._q_cmd = np.full(4, np.nan)  # the commanded palm orientation of the last row
        # Preallocated tick state.  The telemetry row of the running tick, written
        # into the recorder in one copy: the setpoint, feedback and Iq arrays the
        # tick works in are views of it.
        c = COLUMN
        self._tel = np.full(len(COLUMN), np.nan)
        self._sp = self._tel[c["sp_m1_rad"]:c["sp_m3_m"] + 1]
        self._spv = self._tel[c["spv_m1_rad_s"]:c["spv_m3_m_s"] + 1]
        self._fb = self._tel[c["fb_m1_rad"]:c["fb_m3_m"] + 1]
        self._fbv = self._tel[c["fbv_m1_rad_s"]:c["fbv_m3_m_s"] + 1]
        self._iq = self._tel[c["iq_m1_A"]:c["iq_m3_A"] + 1]
        # The driver's frame count when _feedback last filled and passed these arrays
        # (-1: never), and their positions as floats.
        self._fb_seen = -1
        self._fb_list: list[float] = []
        # The last commanded task point's bytes and its tilt quaternion.
        self._tilt_last: tuple[bytes, tuple[float, ...]] = (b"", ())
        self._sp[:] = 0.0
        self._spv[:] = 0.0
        # The last setpoint and velocity that passed every check and left.
        self._sent_sp = [0.0] * 3  # joint units, as plain floats
        self._sent_spv = [0.0] * 3
        self._task = np.full(3, np.nan)
        self._t_min = self._t_max = self._l_min = math.nan  # predicted, of the last check
        self._last_pose_t = -math.inf
        self._dwell = False
        self._task_space = scene.space == "task"
        self._pose_columns_set = True  # the pose columns hold a sample (NaN them when none)

    @property
    def _sp_sent(self) -> FloatArray:
        """The last setpoint that passed every check and left [joint units], as an array
        (a copy; :mod:`wristctl.testing.longrun` reads it)."""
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

        Everything that can be checked before enabling is checked first (the loop
        rate against the bus load and the drives' watchdogs), so a refused run sends
        no frame.  A fault during motion does not raise: it ends in a controlled stop
        (or an e-stop when the bus itself failed) and the summary lists it.  A failure
        while enabling disables every drive and raises after the recording is closed.
        A stop request (:meth:`request_stop`) is honoured in every wait, enabling
        included; the summary then carries ``interrupted``.

        Raises
        ------
        LoopRateError
            The loop rate does not fit the bus or the drives' watchdogs (nothing sent).
        WristError
            The drives could not be enabled.
        """
        check_loop_rate(self.driver.config, self.rate_hz)
        self._t0 = self.clock.now()
        # Collected and frozen before any drive is armed: a full collection of this heap
        # takes longer than a tick (tens of ms under load), the drives' watchdog counts
        # from closed loop.  Off until the run is over; young collections between
        # segments only.
        with CollectorPause() as self._gc:
            return self._enable_and_run()

    def _enable_and_run(self) -> dict[str, Any]:
        """:meth:`run` with the collector paused."""
        try:
            enabled = self._enable()
        except BaseException as exc:
            self._record_fault("enable", f"{type(exc).__name__}: {exc}")
            self._disable_after_failed_enable()
            self._transition(State.FAULT, f"enable failed: {exc}")
            self._finish()
            raise
        if not enabled:
            self._disable_after_failed_enable()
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
        if self.driver.await_enabled(self.clock, self.dt, self.settings.enable_timeout_s,
                                     should_stop=lambda: self._stop_reason is not None) is None:
            return False
        self.driver.start_streaming(self.rate_hz)
        states = self.driver.states()
        self._sp[:] = [states[n].position for n in self.driver.names]
        self._sent_sp = self._sp.tolist()
        self._transition(State.READY, "drives in closed loop")
        return True

    def _disable_after_failed_enable(self) -> None:
        """Leave no drive armed after the enable request: IDLE confirmed, or e-stop."""
        self._shut_down(estop=False)

    def _shut_down(self, *, estop: bool) -> None:
        """IDLE (or e-stop) every drive and wait, bounded, for each to confirm; a drive
        that does not confirm after a retry and an e-stop is a fault naming it."""
        report = self.driver.shut_down(self.clock, self.dt, estop=estop)
        self.shutdown = report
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
        late = self.clock.now() - deadline
        return late

    def _run_segments(self) -> bool:
        """Run every segment; False when a stop or fault ended the run early."""
        s = self.settings
        task = self.scene.space == "task"
        limits = s.task_limits if task else s.motor_limits
        mask = self._planned_axes(task)
        start = self.start_task if task else self._sp.copy()
        traj = OnlineTrajectory(limits, self.dt, start, synchronization=s.synchronization,
                                enabled=mask)
        self._t_start = self.clock.now()
        self._k = 0
        self._consecutive = 0
        if task and not self._approach(self.to_motors(self.start_task)):
            return False
        self._traj = traj
        for index, seg in enumerate(self.segments):
            if index and self._gc is not None:
                self._gc.collect()  # between segments: the drives hold their setpoint
            if seg.kind == "move":
                traj.set_target(seg.target)
                if not self._loop(index, lambda: traj.step(), task):
                    return False
                self._dwell = True
                if self._gc is not None:
                    self._gc.collect()  # a dwell starts: its target stands still
                if not self._hold(index, seg.dwell_s, task):
                    return False
                self._dwell = False
            else:
                if not self._cone(index, seg):
                    return False
        return True

    def _planned_axes(self, task: bool) -> list[bool] | None:
        """The axes Ruckig plans: every task-space axis; in motor space only those the
        scene moves (the others are never replanned)."""
        return None if task else list(self.scene.moving_mask)

    def _approach(self, target: FloatArray) -> bool:
        """Move in motor space from where the drives are to a task scene's start.

        With calibrated zero offsets the task start (neutral) is not at motor
        coordinate 0, where the drives power up; without this the first task tick
        would step the setpoint there at once.
        """
        if np.max(np.abs(target - self._sp)) <= 1e-9:
            return True
        motor = OnlineTrajectory(self.settings.motor_limits, self.dt, self._sp.copy(),
                                 synchronization="time")
        motor.set_target(target)
        self._traj = motor
        return self._loop(0, motor.step, task=False)

    def _hold(self, index: int, duration: float, task: bool) -> bool:
        end = self._k + round(duration * self.rate_hz)
        ok = self._loop(index, lambda: self._k >= end, task, hold=True)
        if ok and self.stats.last_dwell_error is not None:
            self.stats.dwell_errors.append(self.stats.last_dwell_error)
        self.stats.last_dwell_error = None
        return ok

    def _cone(self, index: int, seg: Segment) -> bool:
        pat = seg.pattern
        assert pat is not None
        p0, v0 = cone_reference(pat, self.safety.capstan_radius_m, 0.0)
        motor = OnlineTrajectory(self.settings.motor_limits, self.dt, self._sp,
                                 synchronization="time")
        motor.set_target(p0, v0)
        self._traj = motor
        if not self._loop(index, motor.step, task=False):
            return False
        k0 = self._k
        n = round(pat.cycles * pat.period_s * self.rate_hz)

        def stream() -> bool:
            p, v = cone_reference(pat, self.safety.capstan_radius_m, (self._k - k0) * self.dt)
            motor.position[:] = p
            motor.velocity[:] = v
            return self._k - k0 >= n

        if not self._loop(index, stream, task=False):
            return False
        p1, v1 = cone_reference(pat, self.safety.capstan_radius_m, n * self.dt)
        leave = OnlineTrajectory(self.settings.motor_limits, self.dt, p1,
                                 synchronization="time")
        leave.reset(p1, v1)  # continue from the pattern's velocity
        leave.set_target(seg.target)
        self._traj = leave
        return self._loop(index, leave.step, task=False)

    def _loop(self, index: int, step: Callable[[], bool], task: bool, *,
              hold: bool = False) -> bool:
        """Tick until ``step()`` reports done; False on a stop request or fault."""
        while True:
            self._k += 1
            late = self._sleep_tick(self._k)
            t_start = time.perf_counter()
            behind = late
            if late >= self.dt and not self._simulated_clock:
                behind = self._skip_missed(late, step, hold)
            try:
                done = self._tick(index, step, task, hold)
            except SafetyFault as exc:
                self._controlled_stop(str(exc), fault=True)
                return False
            except CommunicationError as exc:
                self._record_fault("communication", str(exc))
                self._emergency(str(exc))
                return False
            compute = time.perf_counter() - t_start
            self._account(compute, late, behind)
            if self._timing_fault is not None:
                self._controlled_stop(self._timing_fault, fault=True)
                return False
            if self.recorder.error is not None:
                self._controlled_stop(f"the recording failed: {self.recorder.error}",
                                      fault=True, kind="recording")
                return False
            if self._stop_reason is not None:
                self._controlled_stop(self._stop_reason, fault=False)
                return False
            if done:
                return True

    def _skip_missed(self, late: float, step: Callable[[], bool], hold: bool) -> float:
        """Skip the cycles whose deadlines passed while the loop was stalled.

        A firmware loop that wakes whole periods late does not replay them as a burst
        of late commands: the plan is advanced through the missed cycles (so plan
        time keeps pace with the clock and dwells keep their length) without
        commanding them, and this tick commands where the plan is now; the drives
        held the last setpoint meanwhile.  The stall counts as one miss and its
        cycles as failed commands; one longer than ``max_stall_s`` is a timing fault.

        Returns
        -------
        float
            How late this tick still is against its (new) deadline [s], < one period.
        """
        n = int(late / self.dt)
        st = self.stats
        st.stalls += 1
        st.skipped_cycles += n
        st.longest_stall_s = max(st.longest_stall_s, late)
        if late > self.settings.max_stall_s:
            self._timing_fault = (f"the loop stalled for {late * 1e3:.1f} ms, more than "
                                  f"max_stall_s = {self.settings.max_stall_s * 1e3:g} ms")
        for _ in range(n):
            step()
            if hold:
                self._traj.step()
            self._k += 1
        self._coasted = n
        self._consecutive += 1
        st.max_consecutive_missed = max(st.max_consecutive_missed, self._consecutive)
        return late - n * self.dt

    def _account(self, compute: float, late: float, behind: float | None = None) -> None:
        """Book one tick: ``late`` is when it woke against its deadline [s] (the
        lateness statistics), ``behind`` how late it still was after skipping cycles a
        stall missed (the miss rule); the same when nothing was skipped."""
        st = self.stats
        missed = self._book(compute, late, late if behind is None else behind)
        self._coasted = 0
        if self.progress is not None and st.ticks % max(1, round(self.rate_hz)) == 0:
            self.progress(self._now(), self.total_s or math.nan, self.state.name)
        if missed:
            self._consecutive += 1
            st.max_consecutive_missed = max(st.max_consecutive_missed, self._consecutive)
            if self._consecutive >= self.settings.max_consecutive_misses:
                self._timing_fault = (f"{self._consecutive} consecutive missed cycles at "
                                      f"{self.rate_hz:g} Hz")
        else:
            self._consecutive = 0

    def _book(self, compute: float, late: float, behind: float) -> bool:
        """The bookkeeping every tick shares, stopping ones included: count it, keep its
        durations and telemetry row, count the command as sent or missed (returned)."""
        st = self.stats
        st.ticks += 1
        r = self._times_row
        r[_COMPUTE] = compute
        r[_LATENESS] = late
        st.times.commit()
        self._commit_row(compute)
        missed = self._missed(compute, behind)
        if missed:
            st.overruns += 1
        else:
            st.sent += 1
        return missed

    def _missed(self, compute: float, late: float) -> bool:
        """Did this cycle's command leave after the next deadline?

        On a simulated clock the tick's (wall-clock) compute takes no simulated time:
        the command leaves at the deadline plus the lateness.
        """
        spent = 0.0 if self._simulated_clock else compute
        return late + spent > self.dt

    def _commit_row(self, compute: float) -> None:
        """Keep the tick's telemetry row (filled by :meth:`_record`) with its compute time."""
        if self._row is not None:
            self._row[_C_COMPUTE] = compute
            self.recorder.commit()
            self._row = None

    # ------------------------------------------------------------------ tick
    def _tick(self, index: int, step: Callable[[], bool], task: bool, hold: bool) -> bool:
        d = self.driver
        r = self._times_row = self.stats.times.row()
        clock = time.perf_counter
        t0 = clock()
        d.poll()
        now = self.clock.now()
        t1 = clock()
        self._feedback(now)
        t2 = clock()
        done = step()
        if hold:
            self._traj.step()  # at its target Ruckig returns Finished without replanning
        traj = self._traj
        t3 = clock()
        if task:
            self._task[:] = traj.position
            motors = self.to_motors(traj.position)
        else:
            motors = traj.position
        t4 = clock()
        # Elementwise arithmetic on plain floats (the same IEEE operations as numpy's).
        sp = motors.tolist()
        if task:  # over the cycles since the last command (more than one after a stall)
            f = self.rate_hz / (1 + self._coasted)
            spv = [(a - b) * f for a, b in zip(sp, self._sp.tolist())]  # noqa: B905
        else:
            spv = traj.velocity.tolist()
        self._sp[:] = motors
        self._spv[:] = spv
        self._check_limits(sp, spv)
        t5 = clock()
        try:
            d.send_setpoints(self._sp, self._spv)
        except ValueError as exc:  # the driver's own range/velocity guard
            raise SafetyFault(f"setpoint refused by the driver: {exc}") from exc
        self._sent_sp, self._sent_spv = sp, spv  # fresh lists: kept, not copied
        t6 = clock()
        self._record(now, index)
        t7 = clock()
        r[_FEEDBACK] = t1 - t0
        r[_SAFETY] = t2 - t1
        r[_TRAJECTORY] = t3 - t2
        if task:
            r[_IK] = t4 - t3
        r[_LIMITS] = t5 - t4
        r[_SEND] = t6 - t5
        r[_RECORD] = t7 - t6
        return done

    def _feedback(self, now: float) -> None:
        d = self.driver
        seen = d.frames_handled
        if seen == self._fb_seen:
            # No frame since the last tick that passed these checks: the feedback
            # arrays, the faults and the finiteness are as they were; only the
            # staleness moves with time.
            stale = d.stale_at(now)
            if stale:
                raise SafetyFault(
                    f"stale feedback from {list(stale)} (older than the feedback timeout)")
            fb = self._fb_list
        else:
            stale, faulted = d.feedback_into(self._fb, self._fbv, self._iq, now)
            if stale:
                raise SafetyFault(
                    f"stale feedback from {list(stale)} (older than the feedback timeout)")
            if faulted:
                texts = [f"{n}: {first_errors(d.state(n, now).error_text)}" for n in faulted]
                raise SafetyFault(f"drive error: {'; '.join(texts)}")
            # Scalar checks: numpy's per-call overhead dominates on three values.
            fb, fbv = self._fb.tolist(), self._fbv.tolist()
            finite = math.isfinite
            if not (all(map(finite, fb)) and all(map(finite, fbv))):
                raise SafetyFault(f"non-finite feedback: positions {fb}, velocities {fbv}")
            self._fb_seen, self._fb_list = seen, fb
        sp = self._sp.tolist()
        st = self.stats
        fmax, fsq = st.following_max, st.following_sq
        bad = -1
        for j, limit in enumerate(self.settings.following_error):
            e = abs(sp[j] - fb[j])
            if e > fmax[j]:
                fmax[j] = e
            fsq[j] += e * e
            if e > limit and bad < 0:
                bad, err = j, e
        if bad >= 0:
            raise SafetyFault(
                f"following error of {self.driver.names[bad]}: {err:.4g} exceeds "
                f"{self.settings.following_error[bad]:.4g} (joint units)")

    def _check_limits(self, m: list[float], mv: list[float]) -> None:
        """Check the setpoint ``m`` (also in :attr:`_sp`) and its velocity ``mv``."""
        finite = math.isfinite
        if not (all(map(finite, m)) and all(map(finite, mv))):
            raise SafetyFault(f"non-finite setpoint {m}")
        for j, (lo, hi) in enumerate(self._ranges):
            if not lo <= m[j] <= hi:
                raise SafetyFault(f"{self.driver.names[j]} setpoint {m[j]:.6g} outside "
                                  f"[{lo:.6g}, {hi:.6g}]")
        (self._t_min, self._t_max, self._l_min, self._p_pred,
         self._q_pred) = self.predictor.check_values(self._sp)
        t_lo, t_hi = self.safety.tension_window
        if self._t_min < t_lo or self._t_max > t_hi:
            T = self.predictor.evaluate(self._sp)[0]
            raise SafetyFault(f"predicted tendon tensions {np.round(T, 3).tolist()} N outside "
                              f"[{t_lo}, {t_hi}] N")
        if self._l_min < self.safety.min_length_m:
            raise SafetyFault(f"predicted tendon length {self._l_min * 1e3:.3f} mm below "
                              f"{self.safety.min_length_m * 1e3:.3f} mm")

    def _record(self, now: float, index: int) -> None:
        """Fill this tick's telemetry and keep it as one row; :meth:`_commit_row`
        commits it once timed.

        The setpoint and feedback columns are views of the arrays the tick works in
        (:attr:`_tel`), so only the other columns are written here, value by value
        (a slice assignment from a list costs more than a few element stores).
        """
        r = self._tel
        r[_C_T] = now - self._t0
        running = self.state == State.RUNNING
        r[_C_STATE] = int(self.state)
        r[_C_SEGMENT] = index
        r[_C_DWELL] = 1.0 if self._dwell else 0.0
        task = self._task_space
        rx = ry = math.nan
        if task:
            rx, ry, k = self._task.tolist()
            r[_C_RX] = math.degrees(rx)
            r[_C_RY] = math.degrees(ry)
            r[_C_K] = k
        # The commanded palm pose: what the model predicts for the commanded motors
        # (task scenes command the orientation itself).
        if running:
            p_cmd, q_cmd = self._p_pred, self._q_pred
        else:
            *_, p_cmd, q_cmd = self.predictor.check_values(self._sp)
        if task and running and math.isfinite(rx):
            key = self._task.tobytes()  # bit for bit: a zero's sign shows in the result
            if key != self._tilt_last[0]:  # a dwell holds its target
                self._tilt_last = (key, quaternion_from_tilt_floats(rx, ry))
            q_cmd = self._tilt_last[1]
        self._q_cmd = q_cmd
        r[_C_PX], r[_C_PY], r[_C_PZ] = p_cmd
        r[_C_QW], r[_C_QX], r[_C_QY], r[_C_QZ] = q_cmd
        r[_C_TMIN] = self._t_min
        r[_C_TMAX] = self._t_max
        r[_C_LMIN] = self._l_min
        sample = None if self.pose_source is None else self.pose_source.latest(now)
        if sample is not None:
            r[_C_POSE_T] = sample.t - self._t0
            r[_C_PALM_PX], r[_C_PALM_PY], r[_C_PALM_PZ] = sample.position_m
            r[_C_PALM_QW], r[_C_PALM_QX], r[_C_PALM_QY], r[_C_PALM_QZ] = sample.quaternion_wxyz
            if sample.t > self._last_pose_t:
                self._last_pose_t = sample.t
                self._track(sample)
        elif self._pose_columns_set:
            r[_C_POSE_T:_C_PALM_QZ + 1] = np.nan
        self._pose_columns_set = sample is not None
        self._row = self.recorder.put(r)

    def _track(self, sample: PoseSample) -> None:
        """Tracking error of a new pose sample against the commanded orientation.

        The joint has two rotational freedoms: the error is the angle between the
        commanded and measured *tilts* (swing–twist decomposition, README
        Conventions); the uncontrollable twist is reported on its own.
        """
        # On plain floats: numpy's per-call cost made this the tick's costliest step.
        c = swing_twist_floats(*self._q_cmd)[0]
        m, twist = swing_twist_floats(*sample.quaternion_wxyz)
        err = math.degrees(2.0 * math.acos(min(1.0, abs(
            c[0] * m[0] + c[1] * m[1] + c[2] * m[2] + c[3] * m[3]))))
        st = self.stats
        st.twist_max = max(st.twist_max, abs(math.degrees(twist)))
        st.tracking_sq += err * err
        st.tracking_n += 1
        st.tracking_max = max(st.tracking_max, err)
        if self._dwell:
            st.last_dwell_error = err  # the error at the end of the dwell counts

    # ------------------------------------------------------------------ stop
    def _record_fault(self, kind: str, detail: str) -> None:
        self.faults.append({"t_s": self._now(), "kind": kind, "detail": detail,
                            "state": self.state.name})

    def _controlled_stop(self, reason: str, *, fault: bool, kind: str = "safety") -> None:
        """Decelerate to rest within the stop limits, hold, disable.

        A stop request that arrives during the stop (after the one that began it,
        if any) ends the hold at once: the drives are disabled as soon as they rest.
        """
        if fault:
            self._record_fault(kind, reason)
        requests = self._stop_requests
        self._transition(State.STOPPING, reason)
        s = self.settings
        # Brake from the last command that was checked and sent: the one that tripped
        # the check (a non-finite or out-of-range value) never left.
        self._sp[:] = self._sent_sp
        self._spv[:] = self._sent_spv
        brake = OnlineTrajectory(AxisLimits(s.motor_limits.max_velocity,
                                            s.stop_limits.max_acceleration,
                                            s.stop_limits.max_jerk),
                                 self.dt, self._sp)
        v = np.clip(self._spv, -np.array(s.motor_limits.max_velocity),
                    np.array(s.motor_limits.max_velocity))
        brake.reset(self._sp, v)
        brake.brake()
        self._traj = brake
        t_fault = self.clock.now()
        hold_ticks = round(s.hold_s * self.rate_hz)
        stopped_at: int | None = None
        try:
            while True:
                self._k += 1
                late = self._sleep_tick(self._k)
                t_start = time.perf_counter()
                self._times_row = self.stats.times.row()
                self.driver.poll()
                now = self.clock.now()
                done = brake.step()
                self._sp[:] = brake.position
                self._spv[:] = brake.velocity
                self._stop_feedback(now)
                clipped = np.clip(self._sp, self.motor_ranges[:, 0], self.motor_ranges[:, 1])
                self.driver.send_setpoints(clipped, self._spv)
                self._record(now, -1)
                self._book(time.perf_counter() - t_start, late, late)
                if done and stopped_at is None:
                    stopped_at = self._k
                if stopped_at is not None and (self._k - stopped_at >= hold_ticks
                                               or self._stop_requests > requests):
                    break
        except CommunicationError as exc:
            self._record_fault("communication", f"during the controlled stop: {exc}")
            self._emergency(str(exc))
            return
        self._shut_down(estop=False)
        self.stop_time_s = self.clock.now() - t_fault
        self._transition(State.FAULT if fault else State.READY,
                         f"stopped and disabled ({reason})")

    def _stop_feedback(self, now: float) -> None:
        """While stopping, keep recording feedback but never raise on it."""
        self.driver.feedback_into(self._fb, self._fbv, self._iq, now)
        self._fb_seen = -1  # unchecked: the next running tick checks it again

    def _emergency(self, reason: str) -> None:
        """The bus cannot carry a controlled stop: e-stop what can be reached."""
        self._shut_down(estop=True)
        self._transition(State.FAULT, f"emergency stop: {reason}")

    # --------------------------------------------------------------- summary
    def _summary(self) -> dict[str, Any]:
        st = self.stats
        n = max(st.ticks, 1)
        tracking = None
        if self.pose_source is not None and st.tracking_n:
            tracking = {
                "rms": math.sqrt(st.tracking_sq / st.tracking_n),
                "max": st.tracking_max,
                "max_at_dwell": max(st.dwell_errors) if st.dwell_errors else None,
                "at_dwell": st.dwell_errors,
                "samples": st.tracking_n,
                "twist_max_abs": st.twist_max,
            }
        names = self.driver.names
        recording = self.recorder.report()
        lost = recording["rows_lost"] or recording["frames_lost"] or recording["errors"]
        try:
            load = self.driver.bus_load(self.rate_hz)
        except ValueError:
            load = None
        return {
            "schema_version": SUMMARY_SCHEMA_VERSION,
            "scene": self.scene.name,
            "space": self.scene.space,
            "rate_hz": self.rate_hz,
            "duration_s": self._now(),
            "final_state": self.state.name,
            "complete": self._completed and not self.faults and not lost,
            "interrupted": None if self._stop_signal is None else {
                "signal": signal_name(self._stop_signal), "reason": self._stop_reason},
            "tracking_error_deg": tracking,
            "following_error": {
                n_: {f"max_{u}": float(st.following_max[j]),
                     f"rms_{u}": float(math.sqrt(st.following_sq[j] / n))}
                for j, (n_, u) in enumerate(zip(names, self._joint_units, strict=True))
            },
            "faults": self.faults,
            "transitions": [{"t_s": t.t, "old": t.old, "new": t.new, "reason": t.reason}
                            for t in self.transitions],
            "bus_load": load,
            "tick_compute_s": st.times.summary("compute"),
            "tick_stage_s": {k: v for k in STAGES if (v := st.times.summary(k)) is not None},
            "lateness_s": st.times.summary("lateness"),
            "ticks": st.ticks,
            "overruns": st.overruns,
            "max_consecutive_overruns": st.max_consecutive_missed,
            "command_success_rate": st.sent / max(st.ticks + st.skipped_cycles, 1),
            "stalls": st.stalls,
            "skipped_cycles": st.skipped_cycles,
            "longest_stall_s": st.longest_stall_s,
            "statics_solves_in_loop": self.predictor.solves - self._solves_before,
            "garbage_collector": None if self._gc is None else self._gc.summary(),
            "stop_time_s": self.stop_time_s,
            "driver_counters": {k: v for k, v in self.driver.counters.__dict__.items()
                                if k != "mit_clamps"},
            "recording": recording,
            "drive_watchdog": self.driver.watchdog_summary(),
            "disabled_confirmed": (dict.fromkeys(names, False) if self.shutdown is None
                                   else dict(self.shutdown.confirmed)),
            "shutdown": None if self.shutdown is None else {
                "retried": list(self.shutdown.retried),
                "estopped": list(self.shutdown.estopped),
                "wait_s": self.shutdown.wait_s},
        }
