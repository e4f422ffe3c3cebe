"""Homing (``wristctl calibrate zero``): each motor's zero offset, measured on the rig.

A motor's **zero offset** is the joint coordinate [rad at the capstan, m of nut travel]
at which the tendons have the rest lengths configured in ``wrist.yaml``
(``transmission.corrections.<motor>.zero_offset_rad | zero_offset_m``, read into
:attr:`~wristctl.kinematics.ActuationMap.zero`).  Homing finds a landmark on the rig,
finds the same landmark in the statics model, and reads the offset off the two::

    offset = measured landmark − (model landmark − model zero)

so the model's own zero (nominal or an earlier calibration) only sets where the search
starts; the result does not depend on it.  The landmarks, in this order:

* **M3, take-up** (capstans held where they are): back off until the screw's |Iq|
  falls below ``take_up_current_A`` (the tendons nearly slack), then advance in steps
  of ``step_m`` until it rises through the threshold; the crossing is interpolated
  between the two settled readings that bracket it.  The model's crossing is where its
  predicted Iq reaches the same threshold: tendon tensions → nut force
  ``pulley_ratio·ΣT`` → motor torque ``force·lead/(2π)`` → ``/ Kt``
  (``torque_constant_Nm_per_A``).  M3 then returns to the zero it found.
* **M1, M2, centre**: where the antagonistic pair is balanced (Iq = 0), or, with a
  pose source, where the palm's tilt about the capstan's axis is zero (swing–twist).
  Both capstans are searched together by a bounded secant that starts from the
  model's slope and keeps its sign.  Where friction holds the bracket open (within
  ``step_rad`` and still outside the tolerance), the capstan crosses the landmark once
  each way and takes the friction band's middle
  (:class:`~wristctl.calibration.hysteresis.BandSearch`).  Once the capstans are known, the M3 model
  crossing is recomputed with the capstans where they really were during the M3
  search (a micrometre-sized correction).

Every move is a position ramp no faster than ``speed_rad_s`` / ``speed_m_s``, streamed
at ``rate_hz`` in closed-loop position control (the drives' watchdog stays fed); after
each move the drives settle for ``settle_s``, then Iq (requested by RTR every tick)
and the pose are averaged over ``average_s``.  Every tick checks the position feedback
as the control tick does (fresh, no drive error, finite:
:class:`~wristctl.control.checks.FeedbackCheck`), then the axis state, the freshness of
Iq, ``max_current_A`` and the travel window; the stream keeps the controller's timing
rules (:class:`~wristctl.control.telemetry.Cycles`: a stall skips its cycles, one longer
than ``max_stall_s`` or ``max_consecutive_misses`` missed cycles is a fault).  Any
violation, and any other exception, ends in the controller's controlled stop (brake to
rest within the stop limits, :class:`~wristctl.control.segments.Stop`, hold for
``hold_s``, then disable every drive) and a :class:`~wristctl.errors.CalibrationError`
naming the motor, the limit and what was observed.  Settings: the ``zero:`` section of
``config/calibration.yaml``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import numpy as np
from numpy.typing import NDArray

from wristctl.calibration.hysteresis import BandSearch
from wristctl.calibration.landmarks import (
    BALANCED_IQ,
    ZERO_TILT,
    ModelLandmarks,
    interpolate_crossing,
    model_landmarks,
    model_take_up,
    offset_from_landmark,
    screw_index,
)
from wristctl.calibration.settings import ZeroSettings, load_zero_settings
from wristctl.calibration.zero_result import Centre, TakeUp, ZeroResult
from wristctl.canbus.driver import (
    EnableTimeout,
    MotorDriver,
    MotorState,
    ODriveState,
    ShutdownReport,
)
from wristctl.canbus.odrive import AxisState, ControlMode
from wristctl.canbus.odrive.endpoints import EndpointTable
from wristctl.clock import Clock
from wristctl.config.motors import MotorsConfig, load_motors_config
from wristctl.config.wrist import load_wrist_config
from wristctl.control.checks import FeedbackCheck, SafetyFault
from wristctl.control.segments import Stop
from wristctl.control.telemetry import Cycles, RunStats
from wristctl.errors import CalibrationError, CommunicationError, ConfigError, Interrupted
from wristctl.interrupts import StopFlag, signal_name
from wristctl.kinematics.actuation import ActuationMap
from wristctl.pose import PoseSource
from wristctl.rig import Rig, open_rig
from wristctl.statics import WristModel
from wristctl.statics.rotations import swing_twist

FloatArray = NDArray[np.float64]
PathLike = str | Path
Progress = Callable[[str], None]

# A capstan reading that moves against the model's slope by more than this many
# tolerances is a sign error, not noise.
_AGAINST_SLOPE_TOLERANCES = 3.0

def homing_motors_config(motors: MotorsConfig, settings: ZeroSettings) -> MotorsConfig:
    """``motors`` with each position window widened by the homing search's travel.

    The search may leave the operating range (M3 backs off towards slack), by at most
    ``max_travel`` from a start inside that range; the driver refuses setpoints
    outside its motors' limits, so the homing driver gets these wider ones.
    :func:`find_zero` itself keeps every move within ``max_travel`` of the start.
    """
    wide = []
    for m in motors.motors:
        travel = settings.travel(m.transmission)
        wide.append(dataclasses.replace(m, position_min=m.position_min - travel,
                                        position_max=m.position_max + travel))
    return dataclasses.replace(motors, motors=tuple(wide))


# ---------------------------------------------------------------------- the bus loop

@dataclass(frozen=True)
class _Reading:
    position: FloatArray  # measured joint positions, averaged [rad, m]
    iq: FloatArray  # measured Iq, averaged [A]
    tilt: FloatArray | None  # palm tilt (rx, ry), averaged [rad]


class _Homing:
    """The procedure's moves and checks on one driver (the state of one run)."""

    def __init__(self, driver: MotorDriver, clock: Clock, settings: ZeroSettings,
                 actuation: ActuationMap, pose_source: PoseSource | None,
                 progress: Progress | None, stop: StopFlag | None = None) -> None:
        self.driver = driver
        self.stop = stop
        self.clock = clock
        self.s = settings
        self.names = driver.names
        self.specs = [driver.config.motor(n) for n in self.names]
        kinds = dict(zip(actuation.motor_names, actuation.motor_kinds, strict=True))
        self.kinds = [kinds[n] for n in self.names]
        self.travel = np.array([settings.travel(k) for k in self.kinds])
        self.speed = np.array([settings.speed(k) for k in self.kinds])
        self.pose_source = pose_source
        self.progress = progress
        self.dt = 1.0 / settings.rate_hz
        n = len(self.names)
        self.sp = np.zeros(n)
        self.sent = np.zeros(n)  # the last command [joint units] and its velocity [/s]
        self.velocity = np.zeros(n)
        self.start = np.zeros(n)
        self.max_abs_iq = np.zeros(n)
        # The control tick's feedback check; homing guards its travel (:meth:`_check`)
        # rather than a following error.
        self.feedback = FeedbackCheck(driver, np.zeros(n), np.zeros(n), np.zeros(n))
        self.phase = "enable"
        self.streaming = False
        self._t = clock.now()
        self.t_enable = self._t
        # The controller's timing rules and counts (zero.json's ``timing``).
        self.stats = RunStats()
        self._simulated = bool(getattr(clock, "simulated", False))
        self.cycles = Cycles(self.stats, settings.rate_hz, self._simulated,
                             settings.max_stall_s, settings.max_consecutive_misses)
        self._woke = time.perf_counter()

    def index(self, name: str) -> int:
        return self.names.index(name)

    def say(self, phase: str, text: str) -> None:
        self.phase = phase
        if self.progress is not None:
            self.progress(text)

    # -- enable and stop -------------------------------------------------------
    def enable(self) -> None:
        self.say("enable", "enabling the drives (closed-loop position control)")
        cfg = self.driver.config
        if cfg.control_mode != ControlMode.POSITION_CONTROL:
            raise CalibrationError(
                f"homing moves in closed-loop position control; {cfg.source} enables "
                f"{cfg.control_mode.name}")
        others = [s.name for s in self.specs if s.protocol != "odrive"]
        if others:
            raise CalibrationError(
                f"homing reads Iq over ODrive CANSimple; {others} use another protocol")
        self.t_enable = self._t = self.clock.now()
        try:
            t = self.driver.await_enabled(self.dt, cfg.enable_timeout_s,
                                          should_stop=lambda: bool(self.stop),
                                          max_frames=1024, t=self._t)
        except EnableTimeout as exc:
            raise CalibrationError(
                f"{', '.join(exc.missing)}: not in closed loop with fresh feedback within "
                f"enable_timeout_s = {cfg.enable_timeout_s} s") from exc
        if t is None:
            self._honour_stop()  # raises Interrupted
        assert t is not None
        self._t = t
        self.driver.start_streaming(self.s.rate_hz)
        self.streaming = True
        states = self.driver.states()
        self.sp = np.array([states[n].position for n in self.names], dtype=float)
        self.start = self.sp.copy()
        self.sent = self.sp.copy()
        for j, spec in enumerate(self.specs):
            lo, hi = self.start[j] - self.travel[j], self.start[j] + self.travel[j]
            if lo < spec.position_min or hi > spec.position_max:
                u = spec.joint_unit
                raise CalibrationError(
                    f"{spec.name}: the search window [{lo:.6g}, {hi:.6g}] {u} (start ± "
                    f"max travel) leaves the driver's limits [{spec.position_min:.6g}, "
                    f"{spec.position_max:.6g}] {u}; build the driver with "
                    "homing_motors_config()")

    def controlled_stop(self, check: bool = True) -> ShutdownReport:
        """Brake from the last command to rest (the controller's :class:`Stop`, within
        the ramp speeds and the stop limits), hold for ``hold_s``, then disable with
        every drive's confirmation (e-stop if the bus fails; :meth:`MotorDriver.shut_down`).

        Raises
        ------
        CalibrationError
            (``check``) A drive did not confirm it is disarmed after a retry and an
            e-stop.
        """
        try:
            if self.streaming:
                stop = Stop(self.s.stop_limits(self.kinds), self.dt,
                            round(self.s.hold_s * self.s.rate_hz), dwell=False)
                stop.start(0, self.sent, self.velocity)  # not a step that was never sent
                k = 0
                while True:
                    k += 1
                    done = stop.step(k)
                    self.sp = stop.position.copy()
                    self.driver.send_setpoints(self.sp, stop.velocity)
                    self._t = max(self._t, self.clock.now()) + self.dt
                    self.clock.sleep_until(self._t)
                    self.driver.poll(1024)  # nothing raises while stopping
                    if done:
                        break
        except CommunicationError:
            self.driver.shut_down(self.dt, estop=True, t=self._t)
            raise
        finally:
            self.streaming = False
        report = self.driver.shut_down(self.dt, max_frames=1024, t=self._t)
        self._t = max(self._t, self.clock.now())
        if check and report.unconfirmed:
            raise CalibrationError(unconfirmed_text(report))
        return report

    # -- ticks, moves, readings -------------------------------------------------
    def _honour_stop(self) -> None:
        """Raise :class:`Interrupted` once a stop was requested (the caller stops)."""
        if self.stop:
            raise Interrupted(self.stop.signum, f"homing interrupted by "
                              f"{signal_name(self.stop.signum)} during {self.phase}")

    def tick(self, velocity: FloatArray | None = None) -> None:
        """Command ``sp`` (with ``velocity`` [joint units/s] fed forward), wait for the
        next cycle and check what came back."""
        self._honour_stop()
        self.driver.send_setpoints(self.sp, velocity)
        self.sent[:] = self.sp
        self.velocity[:] = 0.0 if velocity is None else velocity
        self.driver.request_feedback(("iq",))
        self._next_cycle()
        self.driver.poll(1024)
        self._check()

    def _next_cycle(self) -> None:
        """Sleep to the next deadline and book the cycle by the controller's rules: a
        wake-up a period or more late skips the cycles it missed (the drives hold the
        last setpoint), and a timing fault raises."""
        compute = time.perf_counter() - self._woke
        deadline = self._t + self.dt
        self.clock.sleep_until(deadline)
        self._woke = time.perf_counter()
        late = behind = max(0.0, self.clock.now() - deadline)
        if late >= self.dt and not self._simulated:
            skipped = self.cycles.stall(late)
            deadline += skipped * self.dt
            behind = late - skipped * self.dt
        self._t = deadline
        self.cycles.running(self.cycles.book(self.stats.times.row(), compute, late, behind))
        if self.cycles.fault is not None:
            raise CalibrationError(f"{self.cycles.fault} during {self.phase}")

    def _check(self) -> None:
        now = self.clock.now()
        try:
            self.feedback.fresh(now)  # the control tick's feedback check
        except SafetyFault as exc:
            raise self._feedback_error(exc, now) from exc
        for j, name in enumerate(self.names):
            s: MotorState = self.driver.state(name, now)
            spec = self.specs[j]
            u = spec.joint_unit
            during = f"during {self.phase}"
            odrive_state = isinstance(s, ODriveState)  # only ODrives report these
            if (odrive_state and s.axis_state is not None
                    and s.axis_state != AxisState.CLOSED_LOOP_CONTROL):
                raise CalibrationError(f"{name}: left closed loop {during} (axis state "
                                       f"{getattr(s.axis_state, 'name', s.axis_state)})")
            t_iq = s.t_iq if odrive_state else None
            if t_iq is None or now - t_iq > spec.feedback_timeout_s:
                age = "never" if t_iq is None else f"{now - t_iq:.3g} s ago"
                raise CalibrationError(
                    f"{name}: no Iq answer {during} (last {age}; "
                    f"feedback_timeout_s = {spec.feedback_timeout_s} s)")
            iq = abs(float(s.iq_measured_A))
            self.max_abs_iq[j] = max(self.max_abs_iq[j], iq)
            if iq > self.s.max_current_A:
                raise CalibrationError(
                    f"{name}: |Iq| = {iq:.4g} A exceeds max_current_A = "
                    f"{self.s.max_current_A} A {during} (at {s.position:.6g} {u})")
            # Guard against a runaway: the setpoints never leave the window, so the
            # measured position may only overshoot it by a tenth of its width.
            off = abs(float(s.position) - self.start[j]) - 1.1 * self.travel[j]
            if off > 0.0:
                raise CalibrationError(
                    f"{name}: at {s.position:.6g} {u}, beyond the max travel "
                    f"{self.travel[j]:.6g} {u} from the start {self.start[j]:.6g} {u} {during}")

    def _feedback_error(self, exc: SafetyFault, now: float) -> CalibrationError:
        """The feedback check's fault, said per motor as homing says it."""
        name = exc.motors[0] if exc.motors else self.names[0]
        s = self.driver.state(name, now)
        during = f"during {self.phase}"
        if exc.check == "drive error":
            return CalibrationError(f"{name}: drive fault {during}: {s.error_text}")
        if exc.check == "stale":
            age = "never" if s.t_position is None else f"{now - s.t_position:.3g} s ago"
            return CalibrationError(
                f"{name}: position feedback stale {during} (last {age}; "
                f"feedback_timeout_s = {self.specs[self.index(name)].feedback_timeout_s} s)")
        return CalibrationError(f"{exc} {during}")

    def move_to(self, target: FloatArray) -> None:
        target = np.asarray(target, dtype=float)
        for j, name in enumerate(self.names):
            if abs(target[j] - self.start[j]) > self.travel[j] * (1.0 + 1e-9):
                u = self.specs[j].joint_unit
                raise CalibrationError(
                    f"{name}: a move to {target[j]:.6g} {u} would exceed the max travel "
                    f"{self.travel[j]:.6g} {u} from the start {self.start[j]:.6g} {u}")
        delta = target - self.sp
        duration = float(np.max(np.abs(delta) / self.speed))
        n = max(1, math.ceil(duration / self.dt - 1e-9))
        velocity = delta / (n * self.dt)
        origin = self.sp.copy()
        for i in range(1, n + 1):
            self.sp = origin + delta * (i / n)
            self.tick(velocity if i < n else None)

    def read(self) -> _Reading:
        """Settle, then average measured position, Iq and tilt."""
        for _ in range(max(0, round(self.s.settle_s / self.dt))):
            self.tick()
        t0 = self.clock.now()
        pos, iq = [], []
        for _ in range(max(1, round(self.s.average_s / self.dt))):
            self.tick()
            states = self.driver.states()
            pos.append([states[n].position for n in self.names])
            iq.append([states[n].iq_measured_A for n in self.names])
        tilt = None
        if self.pose_source is not None:
            samples = self.pose_source.samples(t0, self.clock.now())
            if not samples:
                raise CalibrationError(
                    f"pose source: no sample captured in the {self.clock.now() - t0:.3g} s "
                    f"averaging window during {self.phase}")
            tilt = np.mean([swing_twist(p.quaternion_wxyz)[0] for p in samples], axis=0)
        return _Reading(np.mean(pos, axis=0), np.mean(iq, axis=0), tilt)

    # -- the landmarks -----------------------------------------------------------
    def take_up(self, j: int, predicted: float) -> tuple[TakeUp, list[_Reading]]:
        """Back off below the threshold, then step up through it (M3)."""
        s, name = self.s, self.names[j]
        thr = s.take_up_current_A
        self.say(f"{name} back-off", f"{name}: backing off until |Iq| < {thr:g} A")
        lo_bound = self.start[j] - self.travel[j]
        hi_bound = self.start[j] + self.travel[j]
        readings = [self.read()]
        lowest = abs(readings[-1].iq[j])
        target = min(predicted, self.sp[j]) - s.backoff_margin_m
        while abs(readings[-1].iq[j]) >= thr:
            if self.sp[j] <= lo_bound + 1e-12:
                raise CalibrationError(
                    f"{name}: |Iq| stayed at or above take_up_current_A = {thr} A over the "
                    f"max_travel_m = {s.max_travel_m} m back-off (from {self.start[j]:.6g} m "
                    f"to {self.sp[j]:.6g} m; lowest |Iq| {lowest:.4g} A): the tendons never "
                    "went slack")
            goal = self.sp.copy()
            goal[j] = max(target, lo_bound)
            self.move_to(goal)
            readings.append(self.read())
            lowest = min(lowest, abs(readings[-1].iq[j]))
            target = self.sp[j] - s.backoff_margin_m
        deepest = float(self.sp[j])
        self.say(f"{name} take-up", f"{name}: advancing in {s.step_m * 1e3:g} mm steps "
                                    f"until |Iq| > {thr:g} A")
        below = readings[-1]
        highest = abs(below.iq[j])
        while True:
            if self.sp[j] + s.step_m > hi_bound + 1e-12:
                raise CalibrationError(
                    f"{name}: |Iq| stayed below take_up_current_A = {thr} A while advancing "
                    f"to the max_travel_m = {s.max_travel_m} m from the start "
                    f"({self.start[j]:.6g} m; reached {self.sp[j]:.6g} m, highest |Iq| "
                    f"{highest:.4g} A): no take-up found")
            goal = self.sp.copy()
            goal[j] += s.step_m
            self.move_to(goal)
            above = self.read()
            readings.append(above)
            highest = max(highest, abs(above.iq[j]))
            if abs(above.iq[j]) >= thr:
                break
            below = above
        x0, y0 = float(below.position[j]), abs(float(below.iq[j]))
        x1, y1 = float(above.position[j]), abs(float(above.iq[j]))
        d = interpolate_crossing(x0, y0, x1, y1, thr)
        return TakeUp(name, d, math.nan, thr, x0, y0, x1, y1, deepest,
                      len(readings)), readings

    def centre(self, model: ModelLandmarks) -> tuple[dict[str, Centre], _Reading]:
        """Bounded secant on every capstan at once, towards signal 0."""
        s = self.s
        sig = model.signal
        capstans = [n for n in self.names if n in model.centre_rad]
        tol = sig.tolerance(s)
        unit = sig.unit
        self.say("capstan centring", f"{', '.join(capstans)}: centring on {sig.goal}")

        def signal(r: _Reading, name: str) -> float:
            return sig.measured(r.iq, r.tilt, self.index(name), model.tilt_axis[name])

        slope = {n: model.slope[n] for n in capstans}
        prev: dict[str, tuple[float, float]] = {}
        side: dict[str, dict[bool, float]] = {n: {} for n in capstans}  # sign → angle
        bands: dict[str, BandSearch] = {}  # capstans whose bracket friction holds open

        def centred(n: str, f: float) -> bool:
            return bands[n].done if n in bands else abs(f) < tol

        reading = self.read()
        for step in range(s.max_centring_steps + 1):
            f = {n: signal(reading, n) for n in capstans}
            x = {n: float(reading.position[self.index(n)]) for n in capstans}
            if all(centred(n, f[n]) for n in capstans):
                break
            if step == s.max_centring_steps:
                worst = max((n for n in capstans if not centred(n, f[n])),
                            key=lambda n: abs(f[n]))
                raise CalibrationError(
                    f"{worst}: not centred after max_centring_steps = {s.max_centring_steps}: "
                    f"{sig.label} = {f[worst]:.4g} {unit} at {x[worst]:.6g} rad "
                    f"(tolerance {tol} {unit})")
            goal = self.sp.copy()
            for n in capstans:
                j = self.index(n)
                if n not in bands:
                    side[n][f[n] > 0.0] = x[n]
                    a, b = sorted(side[n].values()) if len(side[n]) == 2 else (0.0, math.inf)
                    if b - a < s.step_rad and abs(f[n]) >= tol:
                        # Bracketed within a step yet not centred: friction holds the
                        # palm on either side; measure the band and take its middle.
                        bands[n] = BandSearch(model.slope[n], s.step_rad, f[n])
                        self.say("capstan centring", f"{n}: {sig.label} stays at "
                                 f"{f[n]:.3g} {unit} across [{a:.6g}, {b:.6g}] rad: "
                                 "measuring the friction band")
                if centred(n, f[n]):
                    continue  # hold it; the other axis may still move it
                if n in bands:
                    nxt = bands[n].next(x[n], f[n])
                    if bands[n].done:  # raises for a band wider than the setting
                        self.say("capstan centring", bands[n].report(
                            n, sig.label, sig.unit, s.max_friction_band_rad))
                else:
                    if n in prev and abs(x[n] - prev[n][0]) >= s.step_rad:
                        measured = (f[n] - prev[n][1]) / (x[n] - prev[n][0])
                        if measured * model.slope[n] > 0.0:
                            slope[n] = measured
                        elif abs(f[n] - prev[n][1]) > _AGAINST_SLOPE_TOLERANCES * tol:
                            raise CalibrationError(
                                f"{n}: {sig.label} went from {prev[n][1]:.4g} to "
                                f"{f[n]:.4g} {unit} between {prev[n][0]:.6g} and "
                                f"{x[n]:.6g} rad, against the model's slope "
                                f"{model.slope[n]:.4g} {unit}/rad "
                                "(check the motor's sign in motors.yaml)")
                    nxt = x[n] - f[n] / slope[n]
                    if len(side[n]) == 2:  # bracketed: stay strictly inside, else bisect
                        a, b = sorted(side[n].values())
                        if not a < nxt < b:
                            nxt = 0.5 * (a + b)
                lo, hi = self.start[j] - self.travel[j], self.start[j] + self.travel[j]
                at_lo, at_hi = self.sp[j] <= lo + 1e-12, self.sp[j] >= hi - 1e-12
                if (nxt < lo and at_lo) or (nxt > hi and at_hi):
                    raise CalibrationError(
                        f"{n}: no {sig.missed} within "
                        f"max_travel_rad = {s.max_travel_rad} rad of the start "
                        f"{self.start[j]:.6g} rad: {sig.label} = {f[n]:.4g} {unit} "
                        f"at {x[n]:.6g} rad")
                goal[j] = min(max(nxt, lo), hi)
            prev = {n: (x[n], f[n]) for n in capstans}
            self.move_to(goal)
            reading = self.read()
        out = {}
        for n in capstans:
            j = self.index(n)
            xn, fn = float(reading.position[j]), signal(reading, n)
            band = bands.get(n)
            out[n] = Centre(n, sig.method, xn - fn / slope[n] if band is None else
                            band.centre_rad, xn, model.centre_rad[n], fn, slope[n], step,
                            None if band is None else band.width_rad)
        return out, reading


def find_zero(driver: MotorDriver, clock: Clock, model: WristModel, actuation: ActuationMap,
              settings: ZeroSettings, pose_source: PoseSource | None = None,
              progress: Progress | None = None, stop: StopFlag | None = None) -> ZeroResult:
    """Home the wrist: find every motor's zero offset, leave it there and disable.

    Parameters
    ----------
    driver : MotorDriver
        The drives, on an open bus, not yet enabled.  Its position limits must cover
        each motor's start ± max travel (:func:`homing_motors_config`).
    clock : Clock
        Paces the stream (a :class:`~wristctl.clock.SimClock` in tests); the same
        clock should stamp the driver's feedback.
    model : WristModel
        The statics model (nominal or calibrated) the landmarks are compared with.
    actuation : ActuationMap
        The model's actuation map; its ``zero`` is the prior offsets.
    settings : ZeroSettings
    pose_source : PoseSource, optional
        Palm poses (motion capture): the capstans are centred on zero tilt instead
        of balanced Iq.
    progress : callable, optional
        ``progress(text)`` once per phase.
    stop : StopFlag, optional
        Set by a signal handler: the next wait ends the homing in a controlled stop
        and raises :class:`~wristctl.errors.Interrupted`.

    Returns
    -------
    ZeroResult
        Offsets in joint units [rad, rad, m] and the landmarks behind them.

    Raises
    ------
    CalibrationError
        A limit (travel, current), a drive fault, stale feedback, or no landmark within
        the travel: after a controlled stop (hold, disable).  Other exceptions are
        re-raised after the same stop.
    """
    signal = ZERO_TILT if pose_source is not None else BALANCED_IQ
    landmarks = model_landmarks(model, actuation, driver.config, settings, signal.method)
    homing = _Homing(driver, clock, settings, actuation, pose_source, progress, stop)
    try:
        result = _run(homing, model, actuation, landmarks)
    except BaseException as exc:
        homing.say("controlled stop", f"stopping: {exc}")
        # Raises (chained to exc) only if the bus fails during the stop.
        report = homing.controlled_stop(check=False)
        if report.unconfirmed:
            raise CalibrationError(f"{exc}; then {unconfirmed_text(report)}") from exc
        if isinstance(exc, (CalibrationError, Interrupted, ConfigError)) \
                or not isinstance(exc, Exception):
            raise  # a ConfigError (a mismatched endpoint table) stays an input error
        raise CalibrationError(f"homing stopped during {homing.phase}: {exc}") from exc
    return result


def unconfirmed_text(report: ShutdownReport) -> str:
    """What a homing reports about drives that never confirmed the disable."""
    return (f"drives {', '.join(report.unconfirmed)} did not confirm they are disarmed "
            f"(no IDLE heartbeat within {report.wait_s:.3g} s after the request, a retry "
            "and an e-stop)")


def _run(h: _Homing, model: WristModel, actuation: ActuationMap,
         lm: ModelLandmarks) -> ZeroResult:
    h.enable()
    j3 = screw_index(actuation)
    screw = actuation.motor_names[j3]
    k3 = h.index(screw)
    # M3: the model's crossing, shifted to the rig by the prior offsets, predicts
    # where back-off reaches the threshold.
    take_up, readings = h.take_up(k3, lm.take_up_m)
    offsets = {screw: offset_from_landmark(take_up.position_m, lm.take_up_m, lm.zero[screw])}
    h.say(f"{screw} to zero", f"{screw}: to its zero {offsets[screw] * 1e3:.4f} mm")
    goal = h.sp.copy()
    goal[k3] = offsets[screw]
    h.move_to(goal)

    centres, _ = h.centre(lm)
    for n, c in centres.items():
        offsets[n] = offset_from_landmark(c.position_rad, c.model_position_rad, lm.zero[n])
    # The capstans were held at their start during the M3 search, not at their zero:
    # redo the model's crossing with the tendons as they really were.
    held = {n: float(np.mean([r.position[h.index(n)] for r in readings]))
            for n in centres}
    in_model = {n: lm.zero[n] + held[n] - offsets[n] for n in centres}
    settings = h.s
    model_d = model_take_up(model, actuation, h.driver.config, settings, in_model)
    offsets[screw] = offset_from_landmark(take_up.position_m, model_d, lm.zero[screw])
    take_up = dataclasses.replace(take_up, model_position_m=model_d)

    h.say("to zero", "all motors to the zero found")
    h.move_to(np.array([offsets[n] for n in h.names]))
    final = h.read()
    h.say("disable", "holding, then disabling")
    h.controlled_stop()
    duration = h.clock.now() - h.t_enable
    kinds = dict(zip(actuation.motor_names, actuation.motor_kinds, strict=True))
    return ZeroResult(
        offsets={n: float(offsets[n]) for n in h.names},
        kinds={n: kinds[n] for n in h.names},
        take_up=take_up,
        centres=centres,
        start=dict(zip(h.names, h.start.tolist(), strict=True)),
        max_abs_iq_A=dict(zip(h.names, h.max_abs_iq.tolist(), strict=True)),
        final_iq_A=dict(zip(h.names, final.iq.tolist(), strict=True)),
        final_tilt_rad=None if final.tilt is None else (float(final.tilt[0]),
                                                        float(final.tilt[1])),
        duration_s=float(duration),
        timing=h.stats.timing_report(),
    )


# ---------------------------------------------------------------------- the session

def zero_session(**options: Any) -> ZeroResult:
    """Build model, bus (or the virtual wrist), driver, and home (``calibrate zero``).

    Parameters
    ----------
    **options
        :func:`open_homing`'s keyword arguments.

    Returns
    -------
    ZeroResult

    Raises
    ------
    ConfigError
        A bad settings, motors or wrist file.
    CalibrationError
        See :func:`find_zero`.
    """
    with open_homing(**options) as homing:
        return homing.run()


@dataclass
class HomingRun:
    """A homing ready to run on an open rig (made by :func:`open_homing`).

    Attributes
    ----------
    rig : Rig
        The driver (with the homing's wider limits), the clock and, on the built-in
        virtual wrist, the wrist: anything to arrange before the first frame goes here.
    """

    rig: Rig
    model: WristModel
    actuation: ActuationMap
    settings: ZeroSettings
    pose_source: PoseSource | None
    progress: Progress | None
    stop: StopFlag | None
    directory: Path | None

    def run(self) -> ZeroResult:
        """Home (:func:`find_zero`); writes ``zero.json`` into the record folder.

        Raises
        ------
        CalibrationError, Interrupted
            As :func:`find_zero`.
        """
        r = self.rig
        result = find_zero(r.driver, r.clock, self.model, self.actuation, self.settings,
                           pose_source=self.pose_source, progress=self.progress,
                           stop=self.stop)
        if self.directory is not None:
            shutdown = r.driver.last_shutdown
            doc = {**result.to_json(), "drive_watchdog": r.driver.watchdog_summary(),
                   "disabled_confirmed": None if shutdown is None else shutdown.confirmed}
            (self.directory / "zero.json").write_text(
                json.dumps(doc, indent=2, allow_nan=False) + "\n", encoding="utf-8")
        return result


@contextlib.contextmanager
def open_homing(
    *,
    bus: can.BusABC | None = None,
    clock: Clock | None = None,
    plant: Sequence[PathLike] = (),
    calibration: Sequence[PathLike] = (),
    use_pose: bool = True,
    pose_source: PoseSource | None = None,
    settings_path: PathLike | None = None,
    settings: ZeroSettings | None = None,
    motors_path: PathLike | None = None,
    record_dir: PathLike | None = None,
    progress: Progress | None = None,
    stop: StopFlag | None = None,
    sim: Any = None,
    endpoints: EndpointTable | None = None,
    drive_watchdog: bool = True,
) -> Iterator[HomingRun]:
    """:func:`zero_session` in two steps: open the rig, then :meth:`HomingRun.run`.

    Everything opened is closed when the ``with`` block ends.

    Parameters
    ----------
    bus : can.BusABC, optional
        The drives' bus.  None homes the built-in virtual wrist on a SimClock.
    clock : Clock, optional
        Default: a SimClock for the virtual wrist, a RealClock for a real bus.
    plant : sequence of paths
        Overlays on the built-in ``wrist.yaml`` that make the virtual wrist differ from
        the model (``--plant``), e.g. true zero offsets.
    calibration : sequence of paths
        Calibration overlays for the model (``--calibration``).
    use_pose : bool
        Centre the capstans on the pose (the virtual wrist's motion capture, or
        ``pose_source``) rather than on balanced Iq.
    pose_source : PoseSource, optional
        Motion capture on a real bus.
    settings_path : str or Path, optional
        ``calibration.yaml`` (built-in when None).
    settings : ZeroSettings, optional
        Ready settings instead of ``settings_path``.
    motors_path : str or Path, optional
        ``motors.yaml`` (built-in when None).
    record_dir : str or Path, optional
        Writes ``can.asc`` (every frame) and, on success, ``zero.json``.
    progress : callable, optional
        ``progress(text)`` once per phase.
    stop : StopFlag, optional
        A stop request (see :func:`find_zero`).
    sim : SimConfig, optional
        The built-in virtual wrist's ``sim.yaml`` (e.g. the ``prototype`` preset).
    endpoints : EndpointTable, optional
        The drives' SDO endpoint table (:func:`~wristctl.rig.open_rig`).
    drive_watchdog : bool
        Check the firmware and arm the drives' watchdogs before closed loop.

    Raises
    ------
    ConfigError
        A bad settings, motors or wrist file.
    """
    if settings is None:
        settings = load_zero_settings(settings_path)
    config = load_wrist_config(None, tuple(calibration))
    model = WristModel.from_wrist_config(config)
    actuation = ActuationMap.from_config(config)
    motors = load_motors_config(motors_path)
    with contextlib.ExitStack() as stack:
        directory = None if record_dir is None else Path(record_dir)
        logger = None
        if directory is not None:
            directory.mkdir(parents=True, exist_ok=True)
            logger = can.Logger(str(directory / "can.asc"))
            stack.callback(logger.stop)
        rig = open_rig(stack, motors, bus=bus, clock=clock,
                       plant=load_wrist_config(None, tuple(plant)) if bus is None else None,
                       sim=sim, logger=logger,
                       driver_motors=homing_motors_config(motors, settings),
                       pose_source=pose_source, name="wristctl-zero", endpoints=endpoints,
                       drive_watchdog=drive_watchdog)
        yield HomingRun(rig, model, actuation, settings,
                        rig.pose_source if use_pose else None, progress, stop, directory)
