"""Run a scene end to end: model, kinematics, plan check, bus (or the virtual wrist),
driver, controller and recording.  The ``wristctl run`` command is a thin shell on
:func:`run_scene`; tests and tools call it directly, or :func:`open_scene` to arrange
something on the controller or the virtual wrist before the run starts.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import can
import numpy as np
from numpy.typing import NDArray

from wristctl.canbus.odrive.endpoints import EndpointTable
from wristctl.canbus.stream import check_loop_rate
from wristctl.clock import Clock
from wristctl.config.motors import MotorsConfig, load_motors_config
from wristctl.config.tilt_correction import aimed
from wristctl.config.wrist import (
    WristConfig,
    load_wrist_config,
    mounted,
    overlaid,
)
from wristctl.control.controller import STATE_NAMES, Controller
from wristctl.control.plan import (
    PlanCheck,
    SafetyLimits,
    build_segments,
    check_plan,
    check_waypoints,
    plan_move,
)
from wristctl.control.predictor import StaticsPredictor
from wristctl.control.recorder import Recorder
from wristctl.control.settings import ControllerSettings, load_controller_settings
from wristctl.disk_cache import cache_dir
from wristctl.errors import ConfigError
from wristctl.interrupts import signal_name, signals_request_stop
from wristctl.kinematics import ActuationMap, InverseKinematics
from wristctl.kinematics.path import PathInverse
from wristctl.pose import PoseSource
from wristctl.rig import Rig, open_rig
from wristctl.scenes import Scene, limit_finder, load_scene, resolve_limits
from wristctl.statics import WristModel
from wristctl.statics.backend import backend_in_use

FloatArray = NDArray[np.float64]
PathLike = str | Path


def with_scene(config: WristConfig, scene: Scene) -> WristConfig:
    """The mechanism as the scene mounts and loads it: its gravity, and a hung load
    folded into the palm's mass and centre of mass (nothing changes without one)."""
    load = None if scene.load is None else (scene.load.mass_kg, scene.load.point_m)
    return mounted(config, gravity_m_s2=scene.gravity_m_s2, load=load,
                   label=f"scene {scene.name}")


def plant_for_scene(scene: Scene, plant: Sequence[PathLike] = (),
                    wrist_yaml: WristConfig | None = None) -> WristConfig:
    """The virtual wrist's true mechanism for a scene: ``wrist.yaml``, the ``--plant``
    overlays, then the scene's mount and load.

    The overlays come first so that a load hung on a plant whose palm differs adds to
    that palm instead of being overwritten by it; the mount is the scene's.
    ``wrist_yaml`` is the built-in ``wrist.yaml`` as already parsed (None: read it).
    """
    base = load_wrist_config() if wrist_yaml is None else wrist_yaml
    return with_scene(overlaid(base, plant), scene)


def _plant(p: Prepared, overlays: Sequence[PathLike]) -> WristConfig:
    """The virtual wrist's mechanism for a prepared scene: the model's own
    configuration when both are ``wrist.yaml`` under the scene's mount (nothing
    parsed again), else :func:`plant_for_scene`."""
    if not overlays and p.wrist_yaml is not None:
        return p.config  # = with_scene(p.wrist_yaml, p.scene), built by prepare
    return plant_for_scene(p.scene, overlays, p.wrist_yaml)


@dataclass
class Prepared:
    """Everything a run needs before a bus exists (also the result of a dry run).

    Its first-order caches (the predictor's and the path inverse's points, and the
    point that served last) grow and move during a run: a second run from the same
    ``Prepared`` starts where the first ended, and may answer from other points (within
    the same radii).  Prepare anew for a run that must repeat another bit for bit.
    """

    scene: Scene
    config: WristConfig
    model: WristModel
    actuation: ActuationMap
    settings: ControllerSettings
    motors: MotorsConfig
    motor_ranges: FloatArray
    predictor: StaticsPredictor
    segments: list
    to_motors: Callable[[FloatArray], FloatArray]
    start_task: FloatArray | None
    check: PlanCheck
    ik: InverseKinematics | None = None
    planning_solves: int = 0
    """Statics solves the offline checks made (the predictor's count after them)."""
    calibration: tuple[str, ...] = ()
    """The calibration overlays the model was built with (recorded in the summary)."""
    rate_hz: float = 0.0
    """The loop rate [Hz], checked against the bus load and the drives' watchdogs."""
    wrist_yaml: WristConfig | None = None
    """The built-in ``wrist.yaml`` as parsed for the model, when the model was built from
    it alone (no ``config_path``, no calibration): the virtual wrist's plant starts from
    the same file, so it is not read and parsed again."""


def prepare(scene_ref: str | PathLike | Scene, *, calibration: Sequence[PathLike] = (),
            config_path: PathLike | None = None, settings_path: PathLike | None = None,
            motors_path: PathLike | None = None, table_progress: bool = True,
            rate_hz: float | None = None) -> Prepared:
    """Load and check everything for a scene, offline (this is ``--dry-run``).

    ``rate_hz`` is the loop rate (``controller.yaml``'s when None); it is checked
    against the bus load and the drives' watchdogs right after the configuration is
    read, before any planning, and kept in :attr:`Prepared.rate_hz`.

    Raises
    ------
    LoopRateError
        The loop rate does not fit the bus or the drives' watchdogs.
    ConfigError
        A bad scene, configuration or calibration file.
    UnreachableTarget
        A waypoint or a point along the planned path violates a limit.
    TrajectoryError
        Ruckig cannot plan a move.
    """
    scene = scene_ref if isinstance(scene_ref, Scene) else load_scene(scene_ref)
    base = load_wrist_config(config_path, tuple(calibration))
    config = with_scene(base, scene)
    model = WristModel.from_wrist_config(config)
    amap = ActuationMap.from_config(config)
    settings = load_controller_settings(settings_path)
    motors = load_motors_config(motors_path)
    if motors.names != ("M1", "M2", "M3"):
        raise ConfigError(motors.source, "motors", f"the controller drives M1, M2, M3 in this "
                          f"order; the file names {list(motors.names)}")
    rate = float(rate_hz or settings.rate_hz)
    check_loop_rate(motors, rate)  # before minutes of planning
    ranges = np.array([[m.position_min, m.position_max] for m in motors.motors])
    # Limit waypoints (the paper's "limit angle") take their tilt from this model.
    scene = resolve_limits(scene, limit_finder(
        model, {m.name: (m.position_min, m.position_max) for m in motors.motors},
        cache_dir=cache_dir()))
    predictor = StaticsPredictor(model, amap, settings.tension_model_radius_m)
    segments = build_segments(scene)
    ik = None
    start_task = None
    if scene.space == "task":
        ik = InverseKinematics(model, motor_limits={m.name: (m.position_min, m.position_max)
                                                    for m in motors.motors},
                               progress=table_progress)
        check_waypoints(scene, ranges, config.transmission.capstan_radius_m,
                        lambda tilt, k: ik.motors(tilt, k, method="exact"))
        start_task = np.array([0.0, 0.0, model.neutral.radial_stiffness])
        limits, start = settings.task_limits, start_task
        if scene.ik_method == "path":
            path_ik = PathInverse(ik)
            path_ik.prime(task_path_samples(segments, start, limits, settings.synchronization),
                          cache_dir=cache_dir())
            to_motors = path_ik.motors
        else:
            method = scene.ik_method

            def to_motors(x: FloatArray) -> FloatArray:
                return ik.motors(x[:2], float(x[2]), method=method)[0]
        to_motors = aimed(to_motors, config.tilt_correction)  # the calibration's correction
    else:
        check_waypoints(scene, ranges, config.transmission.capstan_radius_m)

        def to_motors(x: FloatArray) -> FloatArray:
            return np.asarray(x, dtype=float)

        limits, start = settings.motor_limits, np.zeros(3)
    check = check_plan(segments, scene, start, limits, settings.motor_limits,
                       settings.synchronization, to_motors, predictor, ranges,
                       SafetyLimits.from_config(config))
    return Prepared(scene, config, model, amap, settings, motors, ranges, predictor, segments,
                    to_motors, start_task, check, ik, planning_solves=predictor.solves,
                    calibration=tuple(str(c) for c in calibration), rate_hz=rate,
                    wrist_yaml=base if config_path is None and not calibration else None)


def task_path_samples(segments: list, start: FloatArray, limits: Any, synchronization: str,
                      dt: float = 0.02) -> FloatArray:
    """Task-space points along the offline plan of every move, in path order."""
    out = [np.asarray(start, dtype=float)]
    here = out[0]
    for seg in segments:
        move = plan_move(seg, limits, here, synchronization=synchronization)
        out.extend(move.at_time(t)[0] for t in np.arange(dt, move.duration_s + dt, dt))
        here = seg.target
    return np.array(out)


def plan_summary(p: Prepared) -> dict[str, Any]:
    """What a dry run reports."""
    c = p.check
    return {
        "scene": p.scene.name,
        "space": p.scene.space,
        "moves": list(p.scene.moves),
        "duration_s": c.duration_s,
        "checked_samples": c.samples,
        "tension_range_N": [c.min_tension_N, c.max_tension_N],
        "min_tendon_length_m": c.min_tendon_length_m,
        "motor_range_used": {
            m.name: {f"min_{m.joint_unit}": float(c.motor_min[j]),
                     f"max_{m.joint_unit}": float(c.motor_max[j])}
            for j, m in enumerate(p.motors.motors)},
        "statics_solves_in_planning": p.planning_solves,
    }


@dataclass
class SceneRun:
    """A scene ready to run on an open rig (made by :func:`open_scene`).

    Attributes
    ----------
    prepared : Prepared
    controller : Controller
        Not yet enabled: anything a caller wants to arrange before the first frame
        (a scheduled stop, a fault on the virtual wrist) goes here.
    rig : Rig
        The driver, the clock and, on the built-in virtual wrist, the wrist.
    recorder : Recorder
    calibration : tuple of str
        The calibration overlays of the controller's model.
    """

    prepared: Prepared
    controller: Controller
    rig: Rig
    recorder: Recorder
    calibration: tuple[str, ...]

    def run(self, *, handle_signals: bool = True) -> dict[str, Any]:
        """Enable, run, stop; returns the summary (also ``record_dir/summary.json``).

        Parameters
        ----------
        handle_signals : bool
            Turn SIGINT/SIGTERM into a controlled stop while running (the summary's
            ``interrupted`` then names the signal).
        """
        controller = self.controller

        def on_signal(signum: int) -> None:
            controller.request_stop(f"signal {signal_name(signum)}", signum)

        started = datetime.now(timezone.utc)
        try:
            with signals_request_stop(on_signal) if handle_signals else contextlib.nullcontext():
                summary = controller.run()
        except BaseException:
            # A run refused at enable raises, with its summary written: complete it
            # (the same keys on every path).
            if controller.summary is not None:
                self._complete(controller.summary, started)
            raise
        return self._complete(summary, started)

    def _complete(self, summary: dict[str, Any], started: datetime) -> dict[str, Any]:
        """Add what the run's context knows to the controller's summary; rewrite it."""
        p, wrist = self.prepared, self.rig.wrist
        summary["plan"] = plan_summary(p)
        # What the plots' titles name besides the scene.
        summary["started_utc"] = started.isoformat(timespec="seconds")
        summary["calibration"] = list(self.calibration)
        # Which statics ran: numpy while the kernel compiled in the background.
        summary["statics_backend"] = backend_in_use()
        # What the model of this recording needs besides the motors (calibrate fit).
        summary["mount"] = {
            "gravity_m_s2": list(p.scene.gravity_m_s2),
            "load": None if p.scene.load is None else {
                "mass_kg": p.scene.load.mass_kg, "point_m": list(p.scene.load.point_m)},
        }
        stats = getattr(self.rig.pose_source, "stats", None)
        if wrist is None and callable(stats):
            # What the pose source dropped: never used as measurements (wristctl.pose).
            summary["pose_stream"] = stats()
        if wrist is not None:
            summary["virtual_wrist"] = {
                "plant_solves": wrist.plant.solves,
                "frames_rx": wrist.counters.rx,
            }
        error = self.recorder.write_summary(summary)
        if error is not None and error not in summary["recording"]["errors"]:
            summary["recording"]["errors"].append(error)
            summary["complete"] = False
        return summary


@contextlib.contextmanager
def open_scene(
    scene_ref: str | PathLike | Scene,
    *,
    bus: can.BusABC | None = None,
    clock: Clock | None = None,
    realtime: bool = False,
    rate_hz: float | None = None,
    record_dir: PathLike | None = None,
    plant: Sequence[PathLike] = (),
    calibration: Sequence[PathLike] = (),
    progress: Callable[[float, float, str], None] | None = None,
    prepared: Prepared | None = None,
    pose_source: PoseSource | None = None,
    sim: Any | None = None,
    endpoints: EndpointTable | None = None,
    drive_watchdog: bool = True,
) -> Iterator[SceneRun]:
    """Open the rig and the recording for a scene and build its controller.

    Everything opened is closed when the ``with`` block ends, the recording included.

    Parameters
    ----------
    scene_ref : str, Path or Scene
        A built-in scene name, a scene file, or a loaded scene.
    bus : can.BusABC, optional
        The drives' bus.  None runs on the built-in virtual wrist.
    clock : Clock, optional
        Defaults: a SimClock for the built-in virtual wrist (``realtime`` False),
        otherwise a RealClock.
    realtime : bool
        Run the built-in virtual wrist in real time.
    rate_hz : float, optional
        Loop rate; ``controller.yaml`` when None.
    record_dir : str or Path, optional
        Where to write ``telemetry.csv``, ``can.asc`` and ``summary.json``.
    plant : sequence of paths
        Overlays that make the virtual wrist differ from the model (``--plant``).
    calibration : sequence of paths
        Calibration overlays for the controller's model (``--calibration``); with
        ``prepared``, the ones it was prepared with (or none).
    progress : callable, optional
        ``progress(elapsed_s, total_s, state)`` about once per simulated second.
    prepared : Prepared, optional
        The result of :func:`prepare` (to reuse its checks).
    pose_source : PoseSource, optional
        Palm poses on a real bus (e.g. a :class:`~wristctl.pose_stream.UdpPoseSource`);
        the built-in virtual wrist brings its own.
    sim : SimConfig, optional
        The built-in virtual wrist's drive and motion-capture models (``sim.yaml``
        when None).
    endpoints : EndpointTable, optional
        The drives' SDO endpoint table (:func:`~wristctl.rig.open_rig`).
    drive_watchdog : bool
        Check the firmware and arm the drives' watchdogs before closed loop
        (False: ``--no-drive-watchdog``).

    Raises
    ------
    LoopRateError
        ``rate_hz`` does not fit the bus load or the drives' watchdogs; nothing was
        sent and nothing written.
    ValueError
        ``calibration`` names other overlays than ``prepared`` was built with.
    """
    if prepared is not None and calibration and \
            tuple(str(c) for c in calibration) != prepared.calibration:
        raise ValueError(f"open_scene: calibration {[str(c) for c in calibration]} is not the "
                         f"one the prepared scene was built with {list(prepared.calibration)}")
    p = prepared or prepare(scene_ref, calibration=calibration, rate_hz=rate_hz)
    rate = float(rate_hz or p.rate_hz)
    if rate != p.rate_hz:  # another rate than the prepared one: before a bus or a file
        check_loop_rate(p.motors, rate)
    directory = Path(record_dir) if record_dir is not None else None
    recorder = Recorder(directory, p.settings.flush_rows, STATE_NAMES,
                        flush_interval_s=p.settings.flush_interval_s,
                        buffer_rows=p.settings.buffer_rows)
    with contextlib.ExitStack() as stack:
        stack.callback(recorder.close)
        rig = open_rig(stack, p.motors, bus=bus, clock=clock, realtime=realtime,
                       spin_s=p.settings.spin_s,
                       plant=_plant(p, plant) if bus is None else None,
                       sim=sim, logger=recorder.can_logger, pose_source=pose_source,
                       name="wristctl-run", endpoints=endpoints,
                       drive_watchdog=drive_watchdog)
        # On a simulated clock waiting for the writer costs no deadline: lose nothing.
        recorder.lossless = bool(getattr(rig.clock, "simulated", False))
        controller = Controller(
            rig.driver, rig.clock, p.settings, p.scene, p.segments, p.to_motors, p.predictor,
            p.motor_ranges, SafetyLimits.from_config(p.config), recorder,
            pose_source=rig.pose_source, start_task=p.start_task, rate_hz=rate,
            total_s=p.check.duration_s, progress=progress,
        )
        yield SceneRun(p, controller, rig, recorder, p.calibration)


def run_scene(scene_ref: str | PathLike | Scene, *, handle_signals: bool = True,
              **options: Any) -> dict[str, Any]:
    """Run a scene; returns the summary (also written to ``record_dir/summary.json``).

    Parameters
    ----------
    scene_ref : str, Path or Scene
        A built-in scene name, a scene file, or a loaded scene.
    handle_signals : bool
        Turn SIGINT/SIGTERM into a controlled stop while running (the summary's
        ``interrupted`` then names the signal).
    **options
        :func:`open_scene`'s keyword arguments (bus, clock, rate, recording, plant,
        calibration, progress, prepared, pose source).

    Raises
    ------
    LoopRateError
        ``rate_hz`` does not fit the bus load or the drives' watchdogs; nothing was
        sent and nothing written.

    See Also
    --------
    open_scene : the same in two steps, to arrange things on the controller or the
        virtual wrist before the run starts.
    """
    with open_scene(scene_ref, **options) as run:
        return run.run(handle_signals=handle_signals)
