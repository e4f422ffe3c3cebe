"""The excitation sweep of ``calibrate sweep``: a motor-space grid with dwells.

At each stiffness level (screw travel) the capstans visit a ``n × n`` grid of angles
around the calibrated zero in a snake order (short moves), holding each point for a
dwell.  The grid works in motor space on purpose: it needs no inverse kinematics,
which would rely on the very model being calibrated.  Before anything moves, each
level's amplitude is shrunk until the current model keeps every grid point inside
the limits with margin (the motion between points is then checked by ``run``'s
plan check as for any scene).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from wristctl.calibration.settings import SweepSettings
from wristctl.config._schema import Where
from wristctl.config.motors import MotorsConfig, load_motors_config
from wristctl.config.wrist import WristConfig, load_wrist_config, mounted
from wristctl.errors import CalibrationError, EquilibriumError, UnreachableTarget
from wristctl.kinematics.actuation import ActuationMap
from wristctl.scenes import Scene, parse_scene
from wristctl.statics import WristModel

PathLike = str | Path


def grid_feasible(model: WristModel, amap: ActuationMap, motors: np.ndarray,
                  config: WristConfig, margin: float, start: Any = None) -> tuple[bool, Any]:
    """Does the model keep every limit, with ``margin``, at these motor coordinates?

    Returns
    -------
    ok : bool
    state : EquilibriumResult or None
        The equilibrium (a warm start for the next point), None when unsolvable.
    """
    lim = config.limits
    try:
        eq = model.equilibrium(amap.rest_lengths_from_motors(motors), start=start)
    except (EquilibriumError, ValueError):
        return False, None
    t = eq.tendon_tensions
    ok = bool(eq.stable and t.min() >= lim.tension_min_N / margin
              and t.max() <= margin * lim.tension_max_N
              and eq.tendon_lengths.min() >= lim.min_remaining_tendon_length_m / margin)
    return ok, eq


def sweep_waypoints(model: WristModel, motors: MotorsConfig, settings: SweepSettings,
                    ) -> tuple[list[tuple[float, float, float]], list[dict[str, float]]]:
    """The grid's motor targets [rad, rad, m] in visiting order, and each level's amplitude.

    Raises
    ------
    CalibrationError
        A stiffness level outside the M3 range, or with no feasible grid at all.
    UnreachableTarget
        ``capstan_amplitude_rad`` reaches a capstan's range end (or beyond) around the
        calibrated zero: the message gives the largest amplitude allowed.
    """
    config = model.config
    amap = ActuationMap.from_config(config)
    zero = amap.zero
    ranges = {m.name: (m.position_min, m.position_max) for m in motors.motors}
    _check_amplitude(settings.capstan_amplitude_rad, zero, ranges)
    n = settings.grid_points
    unit = np.linspace(-1.0, 1.0, n)
    points: list[tuple[float, float, float]] = []
    levels: list[dict[str, float]] = []
    for d3 in settings.m3_levels_m:
        m3 = zero[2] + d3
        lo, hi = ranges["M3"]
        if not lo <= m3 <= hi:
            raise CalibrationError(
                f"sweep level m3 = {d3 * 1e3:.3g} mm from zero ({m3 * 1e3:.3g} mm) is outside "
                f"the M3 range [{lo * 1e3:.3g}, {hi * 1e3:.3g}] mm of motors.yaml")
        amp = settings.capstan_amplitude_rad
        for _ in range(40):
            ok, state = True, None
            for a in unit:
                for b in unit:
                    ok, state = grid_feasible(model, amap,
                                              np.array([zero[0] + a * amp, zero[1] + b * amp, m3]),
                                              config, settings.tension_margin, state)
                    if not ok:
                        break
                if not ok:
                    break
            if ok:
                break
            amp *= 0.85
        else:
            raise CalibrationError(
                f"no grid at m3 = {d3 * 1e3:.3g} mm keeps the limits with tension_margin "
                f"{settings.tension_margin}: drop this level from sweep.m3_levels_m")
        levels.append({"m3_m": float(m3), "amplitude_rad": float(amp)})
        level = []
        for i, a in enumerate(unit):
            row = unit if i % 2 == 0 else unit[::-1]  # snake: neighbours are one step apart
            level.extend((zero[0] + a * amp, zero[1] + b * amp, m3) for b in row)
        # Every other level backwards, so that a level starts where the last one ended.
        points.extend(level if len(levels) % 2 == 1 else level[::-1])
    return points, levels


def _check_amplitude(amp: float, zero: Sequence[float],
                     ranges: dict[str, tuple[float, float]]) -> None:
    """Refuse an amplitude whose grid ends on a capstan's range end or beyond: the
    plan check would refuse the move there (a planned move's last sample may pass the
    end by rounding), after minutes of planning and with the motor's name only."""
    room = {name: min(zero[j] - ranges[name][0], ranges[name][1] - zero[j])
            for name, j in (("M1", 0), ("M2", 1))}
    name = min(room, key=room.get)
    if amp < room[name]:
        return
    lo, hi = ranges[name]
    j = 0 if name == "M1" else 1
    raise UnreachableTarget(
        f"motor range {name}",
        f"{amp:.7g} rad ({math.degrees(amp):.4g} deg) takes {name} to "
        f"{zero[j] - amp:.7g} .. {zero[j] + amp:.7g} rad, its range in motors.yaml is "
        f"[{lo:.7g}, {hi:.7g}] rad and the grid's ends must lie inside it; allowed: "
        f"< {room[name]:.7g} rad ({math.degrees(room[name]):.4g} deg)",
        nearest=room[name])


def sweep_scene(model: WristModel, motors: MotorsConfig, settings: SweepSettings,
                load: tuple[float, Sequence[float]] | None = None,
                gravity_m_s2: Sequence[float] | None = None,
                ) -> tuple[Scene, dict[str, Any]]:
    """The sweep as a motor-space scene, and its document (written next to the recording).

    Parameters
    ----------
    model : WristModel
        The (calibrated) model; the grid is centred on its zero and checked on it.
    motors : MotorsConfig
    settings : SweepSettings
    load : (mass [kg], point [m] in the palm frame), optional
        A known mass hung on the palm during the sweep.  The scene carries it, so the
        recording's ``summary.json`` names it and ``fit`` models it: a loaded sweep
        next to an unloaded one fixes the absolute scale of stiffness and mass, which
        poses alone cannot (the palm mass becomes identifiable).
    gravity_m_s2 : sequence of 3 floats, optional
        The mount during the sweep [m/s², forearm frame]; the configuration's when
        None.  A horizontal mount makes the palm's centre of mass visible (its sag).
    """
    if load is not None or gravity_m_s2 is not None:
        model = WristModel.from_wrist_config(mounted(
            model.config, gravity_m_s2=gravity_m_s2, load=load, label="sweep mount and load"))
    points, levels = sweep_waypoints(model, motors, settings)
    zero = ActuationMap.from_config(model.config).zero
    def waypoint(p: Sequence[float], dwell: float) -> dict[str, float]:
        return {"m1_deg": math.degrees(float(p[0])), "m2_deg": math.degrees(float(p[1])),
                "m3_mm": float(p[2]) * 1e3, "dwell_s": dwell}

    waypoints = [waypoint(p, settings.dwell_s) for p in points]
    waypoints.append(waypoint(zero, 0.0))  # end at neutral
    doc = {
        "name": "calibration-sweep",
        "description": (f"{settings.grid_points}x{settings.grid_points} capstan grid at "
                        f"{len(levels)} stiffness levels, {settings.dwell_s} s dwells; "
                        "amplitudes " + ", ".join(
                            f"{math.degrees(lv['amplitude_rad']):.1f} deg at "
                            f"{lv['m3_m'] * 1e3:.2f} mm" for lv in levels)),
        "space": "motor",
        "moves": ["M1", "M2", "M3"],
        "stiffness_changes": True,
        "waypoints": waypoints,
    }
    if load is not None:
        doc["load"] = {"mass_kg": float(load[0]), "point_m": [float(x) for x in load[1]]}
        doc["description"] += f"; {load[0]:g} kg hung on the palm"
    if gravity_m_s2 is not None:
        doc["mount"] = {"gravity_m_s2": [float(g) for g in gravity_m_s2]}
        doc["description"] += f"; gravity {doc['mount']['gravity_m_s2']} m/s²"
    return parse_scene(doc, Where("calibration sweep")), doc


@dataclass(frozen=True)
class PlannedSweep:
    """A sweep planned and checked offline, ready to run (:func:`plan_sweep`).

    Attributes
    ----------
    scene : Scene
    document : dict
        The scene as written to ``scene.yaml`` beside the recording.
    prepared : Prepared
        :func:`wristctl.session.prepare`'s result for the scene.
    """

    scene: Scene
    document: dict[str, Any]
    prepared: Any


def plan_sweep(
    *,
    settings: SweepSettings,
    calibration: Sequence[PathLike] = (),
    motors_path: PathLike | None = None,
    load: tuple[float, Sequence[float]] | None = None,
    gravity_m_s2: Sequence[float] | None = None,
) -> PlannedSweep:
    """Build the sweep for the (calibrated) model and check its whole plan offline.

    Everything that can refuse the sweep happens here, before a recording folder is
    claimed or a frame sent.  Parameters as for :func:`run_sweep`.

    Raises
    ------
    UnreachableTarget
        The grid, or a move between two of its points, leaves a limit.
    CalibrationError
        See :func:`sweep_waypoints`.
    """
    from wristctl.session import prepare  # the controller stack

    model = WristModel.from_wrist_config(load_wrist_config(None, tuple(calibration)))
    motors = load_motors_config(motors_path)
    scene, doc = sweep_scene(model, motors, settings, load, gravity_m_s2)
    prepared = prepare(scene, calibration=calibration, motors_path=motors_path,
                       table_progress=False)
    return PlannedSweep(scene, doc, prepared)


def run_sweep(
    record_dir: PathLike,
    *,
    settings: SweepSettings,
    bus: Any = None,
    plant: Sequence[PathLike] = (),
    calibration: Sequence[PathLike] = (),
    motors_path: PathLike | None = None,
    progress: Callable[[float, float, str], None] | None = None,
    clock: Any = None,
    load: tuple[float, Sequence[float]] | None = None,
    gravity_m_s2: Sequence[float] | None = None,
    sim: Any = None,
    endpoints: Any = None,
    drive_watchdog: bool = True,
    pose_source: Any = None,
    planned: PlannedSweep | None = None,
) -> dict[str, Any]:
    """Build the sweep for the (calibrated) model and run it, recording to ``record_dir``.

    Parameters
    ----------
    record_dir : str or Path
        Receives ``telemetry.csv``, ``can.asc``, ``summary.json`` (as ``run``) and the
        generated ``scene.yaml`` (written once the plan has passed its checks).
    settings : SweepSettings
    bus : can.BusABC, optional
        The drives' bus; None runs the built-in virtual wrist.
    plant, calibration : sequence of paths
        As for ``run``: the virtual wrist's true plant, and the model's calibration.
    motors_path : str or Path, optional
        ``motors.yaml`` (built-in when None).
    progress : callable, optional
        As for :func:`wristctl.session.run_scene`.
    clock : Clock, optional
    load : (mass [kg], point [m] in the palm frame), optional
        A known mass hung on the palm (see :func:`sweep_scene`).
    gravity_m_s2 : sequence of 3 floats, optional
        The mount (see :func:`sweep_scene`).
    sim : SimConfig, optional
        The built-in virtual wrist's ``sim.yaml`` (e.g. the ``prototype`` preset).
    endpoints : EndpointTable, optional
        The drives' SDO endpoint table (:func:`~wristctl.session.open_scene`).
    drive_watchdog : bool
        Check the firmware and arm the drives' watchdogs before closed loop.
    pose_source : PoseSource, optional
        Palm poses on a real bus (``--pose-udp``, ``--mocap``); the built-in virtual
        wrist brings its own.
    planned : PlannedSweep, optional
        :func:`plan_sweep`'s result for the same settings (planned here when None).

    Returns
    -------
    dict
        The run summary, with the sweep's levels under ``sweep``.
    """
    from wristctl.session import run_scene  # the controller stack

    if planned is None:
        planned = plan_sweep(settings=settings, calibration=calibration,
                             motors_path=motors_path, load=load, gravity_m_s2=gravity_m_s2)
    directory = Path(record_dir)
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "scene.yaml").write_text(
        "# Generated by `wristctl calibrate sweep`; `wristctl run` replays it.\n"
        + yaml.safe_dump(planned.document, sort_keys=False), encoding="utf-8")
    summary = run_scene(planned.scene, bus=bus, clock=clock, record_dir=directory,
                        plant=plant, calibration=calibration, progress=progress,
                        prepared=planned.prepared, sim=sim, endpoints=endpoints,
                        drive_watchdog=drive_watchdog, pose_source=pose_source)
    return summary
