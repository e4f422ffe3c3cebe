"""The control tick's telemetry row and the run's running statistics.

The row (:class:`TickRow`) is preallocated: the setpoint, feedback and Iq arrays the
tick works in are views of it, so a tick writes its telemetry into the recorder in one
copy (:mod:`wristctl.control.recorder`, ``docs/running.md`` for the columns).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wristctl.canbus.driver import MotorDriver, ShutdownReport
from wristctl.control.checks import LimitCheck
from wristctl.control.predictor import StaticsPredictor
from wristctl.control.recorder import COLUMN, Recorder
from wristctl.control.timing import TickTimes
from wristctl.pose import PoseSample, PoseSource
from wristctl.scenes import Scene
from wristctl.schema import SUMMARY_SCHEMA_VERSION
from wristctl.statics.rotations import quaternion_from_tilt_floats, swing_twist_floats

FloatArray = NDArray[np.float64]

STAGES = ("feedback", "safety", "trajectory", "ik", "limits", "send", "record")
TIMES = ("compute", "lateness", *STAGES)
"""The columns of :attr:`RunStats.times`: the tick's compute and lateness, then its stages."""
_T_COMPUTE, _T_LATENESS = TIMES.index("compute"), TIMES.index("lateness")

(_C_T, _C_STATE, _C_SEGMENT, _C_DWELL, _C_RX, _C_RY, _C_K, _C_PX, _C_PY, _C_PZ, _C_QW, _C_QX,
 _C_QY, _C_QZ, _C_TMIN, _C_TMAX, _C_LMIN, _C_POSE_T, _C_PALM_PX, _C_PALM_PY, _C_PALM_PZ,
 _C_PALM_QW, _C_PALM_QX, _C_PALM_QY, _C_PALM_QZ, _C_COMPUTE) = (COLUMN[n] for n in (
    "t_s", "state", "segment", "dwell", "cmd_rx_deg", "cmd_ry_deg", "cmd_stiffness_N_per_m",
    "cmd_px_m", "cmd_py_m", "cmd_pz_m", "cmd_qw", "cmd_qx", "cmd_qy", "cmd_qz",
    "tension_min_N", "tension_max_N", "tendon_length_min_m", "pose_t_s", "palm_px_m",
    "palm_py_m", "palm_pz_m", "palm_qw", "palm_qx", "palm_qy", "palm_qz", "tick_compute_s"))
"""Telemetry columns the tick writes, by index."""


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

    def errors_report(self, names: tuple[str, ...], units: tuple[str, ...],
                      tracked: bool) -> dict[str, Any]:
        """The summary's ``tracking_error_deg`` [deg] (None without a pose source or
        sample) and ``following_error`` per motor [joint units]."""
        n = max(self.ticks, 1)
        tracking = None
        if tracked and self.tracking_n:
            tracking = {
                "rms": math.sqrt(self.tracking_sq / self.tracking_n),
                "max": self.tracking_max,
                "max_at_dwell": max(self.dwell_errors) if self.dwell_errors else None,
                "at_dwell": self.dwell_errors,
                "samples": self.tracking_n,
                "twist_max_abs": self.twist_max,
            }
        return {
            "tracking_error_deg": tracking,
            "following_error": {
                name: {f"max_{u}": float(self.following_max[j]),
                       f"rms_{u}": float(math.sqrt(self.following_sq[j] / n))}
                for j, (name, u) in enumerate(zip(names, units, strict=True))
            },
        }

    def timing_report(self) -> dict[str, Any]:
        """The summary's tick times [s], counts and stalls."""
        times = self.times
        return {
            "tick_compute_s": times.summary("compute"),
            "tick_stage_s": {k: v for k in STAGES if (v := times.summary(k)) is not None},
            "lateness_s": times.summary("lateness"),
            "ticks": self.ticks,
            "overruns": self.overruns,
            "max_consecutive_overruns": self.max_consecutive_missed,
            "command_success_rate": self.sent / max(self.ticks + self.skipped_cycles, 1),
            "stalls": self.stalls,
            "skipped_cycles": self.skipped_cycles,
            "longest_stall_s": self.longest_stall_s,
        }

    def end_dwell(self, complete: bool) -> None:
        """A dwell ended: its last tracking error counts when it ran to its end."""
        if complete and self.last_dwell_error is not None:
            self.dwell_errors.append(self.last_dwell_error)
        self.last_dwell_error = None


def run_summary(stats: RunStats, scene: Scene, rate_hz: float, *, duration_s: float,
                final_state: str, completed: bool, interrupted: dict[str, Any] | None,
                faults: list[dict[str, Any]], transitions: list[dict[str, Any]],
                tracked: bool, driver: MotorDriver, recorder: Recorder, solves_in_loop: int,
                garbage_collector: dict[str, Any] | None, stop_time_s: float | None,
                shutdown: ShutdownReport | None) -> dict[str, Any]:
    """A run's ``summary.json`` (:mod:`wristctl.schema`, ``docs/running.md``).

    ``complete`` is the scene run to its end (``completed``) without a fault and
    without a row, frame or write lost by the recording.
    """
    recording = recorder.report()
    lost = recording["rows_lost"] or recording["frames_lost"] or recording["errors"]
    units = tuple(driver.config.motor(n).joint_unit for n in driver.names)
    return {
        "schema_version": SUMMARY_SCHEMA_VERSION,
        "scene": scene.name,
        "space": scene.space,
        "rate_hz": rate_hz,
        "duration_s": duration_s,
        "final_state": final_state,
        "complete": completed and not faults and not lost,
        "interrupted": interrupted,
        **stats.errors_report(driver.names, units, tracked),
        "faults": faults,
        "transitions": transitions,
        **stats.timing_report(),
        "statics_solves_in_loop": solves_in_loop,
        "garbage_collector": garbage_collector,
        "stop_time_s": stop_time_s,
        "recording": recording,
        **drives_report(driver, rate_hz, shutdown),
    }


def drives_report(driver: MotorDriver, rate_hz: float,
                  shutdown: ShutdownReport | None) -> dict[str, Any]:
    """The summary's bus load at ``rate_hz`` [Hz] (None where it cannot be computed),
    driver counters, drive watchdogs and how the drives confirmed the disable
    (``shutdown``: None when it never ran)."""
    try:
        load = driver.bus_load(rate_hz)
    except ValueError:
        load = None
    return {
        "bus_load": load,
        "driver_counters": {k: v for k, v in driver.counters.__dict__.items()
                            if k != "mit_clamps"},
        "drive_watchdog": driver.watchdog_summary(),
        "disabled_confirmed": (dict.fromkeys(driver.names, False) if shutdown is None
                               else dict(shutdown.confirmed)),
        "shutdown": None if shutdown is None else {
            "retried": list(shutdown.retried), "estopped": list(shutdown.estopped),
            "wait_s": shutdown.wait_s},
    }


class Cycles:
    """The loop's miss and stall rules, counted into a :class:`RunStats`.

    A cycle whose command leaves after the next deadline is missed;
    ``max_consecutive_misses`` in a row, or one stall longer than ``max_stall_s`` [s],
    is a timing fault (:attr:`fault` says which).  On a simulated clock a tick's
    (wall-clock) compute takes no simulated time: the command leaves at the deadline
    plus the lateness.

    Attributes
    ----------
    consecutive : int
        Missed cycles in a row.
    coasted : int
        Cycles a stall skipped before the running tick.
    fault : str or None
        The timing fault, once there is one.
    """

    def __init__(self, stats: RunStats, rate_hz: float, simulated: bool, max_stall_s: float,
                 max_consecutive_misses: int) -> None:
        self.stats, self.rate_hz, self.dt = stats, rate_hz, 1.0 / rate_hz
        self.simulated, self.max_stall_s = simulated, max_stall_s
        self.max_consecutive_misses = max_consecutive_misses
        self.consecutive = 0
        self.coasted = 0
        self.fault: str | None = None

    def stall(self, late: float) -> int:
        """A wake-up ``late`` [s] against its deadline, one period or more.

        A firmware loop that wakes whole periods late does not replay them as a burst
        of late commands: the plan is stepped through the missed cycles (so plan time
        keeps pace with the clock and dwells keep their length) without commanding
        them, and the tick commands where the plan is now; the drives held the last
        setpoint meanwhile.  The stall counts as one miss and its cycles as failed
        commands; one longer than ``max_stall_s`` is a timing fault.  Returns the
        whole cycles it skipped.
        """
        n = int(late / self.dt)
        st = self.stats
        st.stalls += 1
        st.skipped_cycles += n
        st.longest_stall_s = max(st.longest_stall_s, late)
        if late > self.max_stall_s:
            self.fault = (f"the loop stalled for {late * 1e3:.1f} ms, more than "
                          f"max_stall_s = {self.max_stall_s * 1e3:g} ms")
        self.coasted = n
        self._missed_in_a_row()
        return n

    def book(self, times_row: FloatArray, compute: float, late: float, behind: float) -> bool:
        """Count a tick (stopping ones included) and keep its durations [s]: it woke
        ``late`` against its deadline, ``behind`` after the cycles a stall skipped.
        Returns whether its command was missed."""
        st = self.stats
        st.ticks += 1
        times_row[_T_COMPUTE] = compute
        times_row[_T_LATENESS] = late
        st.times.commit()
        missed = behind + (0.0 if self.simulated else compute) > self.dt
        if missed:
            st.overruns += 1
        else:
            st.sent += 1
        return missed

    def running(self, missed: bool) -> None:
        """After a running tick: the rule of consecutive misses."""
        self.coasted = 0
        if missed:
            self._missed_in_a_row()
            if self.consecutive >= self.max_consecutive_misses:
                self.fault = f"{self.consecutive} consecutive missed cycles at {self.rate_hz:g} Hz"
        else:
            self.consecutive = 0

    def _missed_in_a_row(self) -> None:
        self.consecutive += 1
        st = self.stats
        st.max_consecutive_missed = max(st.max_consecutive_missed, self.consecutive)


class TickRow:
    """The running tick's telemetry row, filled in place.

    Parameters
    ----------
    recorder : Recorder
    predictor : StaticsPredictor
        The commanded palm pose of a stopping tick (a running one's comes from the
        limit check).
    limits : LimitCheck
        The predicted tensions, length and palm pose of the running tick.
    pose_source : PoseSource or None
        Measured palm poses; a new sample's tracking error goes into ``stats``.
    stats : RunStats
    task_space : bool
        A task scene: the commanded tilt and stiffness columns are filled.

    Attributes
    ----------
    sp, spv, fb, fbv, iq : ndarray, shape (3,)
        Views of the row: setpoint [joint units], its velocity [joint units/s],
        measured position and velocity, measured Iq [A].
    task : ndarray, shape (3,)
        The commanded task point (rx, ry [rad], k [N/m]) of the last task-space tick.
    """

    def __init__(self, recorder: Recorder, predictor: StaticsPredictor, limits: LimitCheck,
                 pose_source: PoseSource | None, stats: RunStats, task_space: bool) -> None:
        self.recorder, self.predictor, self.limits = recorder, predictor, limits
        self.pose_source, self.stats, self.task_space = pose_source, stats, task_space
        c = COLUMN
        self.row = np.full(len(COLUMN), np.nan)
        self.sp = self.row[c["sp_m1_rad"]:c["sp_m3_m"] + 1]
        self.spv = self.row[c["spv_m1_rad_s"]:c["spv_m3_m_s"] + 1]
        self.fb = self.row[c["fb_m1_rad"]:c["fb_m3_m"] + 1]
        self.fbv = self.row[c["fbv_m1_rad_s"]:c["fbv_m3_m_s"] + 1]
        self.iq = self.row[c["iq_m1_A"]:c["iq_m3_A"] + 1]
        self.sp[:] = 0.0
        self.spv[:] = 0.0
        self.task = np.full(3, np.nan)
        # Without a recording nobody reads the row's own columns: the tick fills only
        # what the run's statistics use (the working arrays above and the tracking).
        self._keeps = recorder.directory is not None
        self._kept: NDArray[np.float64] | None = None  # the recorder's copy, uncommitted
        self._put = False  # a row was put (or, without a recording, counted) uncommitted
        self._q_cmd: tuple[float, ...] = (math.nan,) * 4  # commanded palm orientation
        self._last_pose_t = -math.inf
        self._pose_columns_set = True  # the pose columns hold a sample (NaN them when none)

    def record(self, t0: float, now: float, state: int, running: bool, index: int,
               dwell: bool) -> None:
        """Fill the row and keep it in the recorder; :meth:`commit` commits it once timed.

        Parameters
        ----------
        t0 : float
            Clock time [s] of the run's start (the row's times count from it).
        now : float
            Clock time [s] of the tick (the pose source's time base).
        state : int
            The controller's state.
        running : bool
            The state is RUNNING: the limit check predicted this setpoint.
        index : int
            The plan segment (-1 while stopping).
        dwell : bool
            The tick holds a dwell.

        The setpoint and feedback columns are the arrays the tick works in, so only the
        other columns are written here, value by value (a slice assignment from a list
        costs more than a few element stores).  Without a recording (the recorder has
        no directory) no column is written: only a new pose sample's tracking error is
        computed, from the commanded orientation of this tick, as with one.
        """
        self._put = True
        sample = None if self.pose_source is None else self.pose_source.latest(now)
        new_sample = sample is not None and sample.t > self._last_pose_t
        if not self._keeps:
            if new_sample:
                self._q_cmd = self._commanded(running, position=False)[1]
                self._last_pose_t = sample.t
                self._track(sample, dwell)
            return
        r = self.row
        r[_C_T] = now - t0
        r[_C_STATE] = state
        r[_C_SEGMENT] = index
        r[_C_DWELL] = 1.0 if dwell else 0.0
        if self.task_space:
            rx, ry, k = self.task.tolist()
            r[_C_RX] = math.degrees(rx)
            r[_C_RY] = math.degrees(ry)
            r[_C_K] = k
        p_cmd, q_cmd = self._commanded(running)
        self._q_cmd = q_cmd
        r[_C_PX], r[_C_PY], r[_C_PZ] = p_cmd
        r[_C_QW], r[_C_QX], r[_C_QY], r[_C_QZ] = q_cmd
        lim = self.limits
        r[_C_TMIN] = lim.t_min
        r[_C_TMAX] = lim.t_max
        r[_C_LMIN] = lim.l_min
        if sample is not None:
            r[_C_POSE_T] = sample.t - t0
            r[_C_PALM_PX], r[_C_PALM_PY], r[_C_PALM_PZ] = sample.position_m
            r[_C_PALM_QW], r[_C_PALM_QX], r[_C_PALM_QY], r[_C_PALM_QZ] = sample.quaternion_wxyz
            if new_sample:
                self._last_pose_t = sample.t
                self._track(sample, dwell)
        elif self._pose_columns_set:
            r[_C_POSE_T:_C_PALM_QZ + 1] = np.nan
        self._pose_columns_set = sample is not None
        self._kept = self.recorder.put(r)

    def _commanded(self, running: bool, position: bool = True
                   ) -> tuple[tuple[float, ...] | None, tuple[float, ...]]:
        """The commanded palm pose, position [m] and orientation (w, x, y, z): what the
        model predicts for the commanded motors (task scenes command the orientation
        itself; without ``position`` their position is None, the prediction unasked)."""
        q_task = None
        if self.task_space and running:
            rx, ry, _k = self.task.tolist()
            if math.isfinite(rx):
                q_task = quaternion_from_tilt_floats(rx, ry)
                if not position:
                    return None, q_task
        if running:
            p_cmd, q_cmd = self.limits.palm_pred
        else:
            *_, p_cmd, q_cmd = self.predictor.check_values(self.sp)
        return p_cmd, q_cmd if q_task is None else q_task

    def commit(self, compute: float) -> None:
        """Commit the row :meth:`record` kept, with the tick's compute time [s]."""
        if self._put:
            if self._kept is not None:
                self._kept[_C_COMPUTE] = compute
                self._kept = None
            self.recorder.commit()  # without a recording: counts the row
            self._put = False

    def _track(self, sample: PoseSample, dwell: bool) -> None:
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
        if dwell:
            st.last_dwell_error = err  # the error at the end of the dwell counts
