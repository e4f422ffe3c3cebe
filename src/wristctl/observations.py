"""The paper's prototype-against-simulation observations, measured on a recording.

Section 5.2 compares the prototype's motion capture with the simulation of the
same commands (Fig. 13).  Here the "simulation" is the controller's own statics
model evaluated at the motor positions the drives report (:func:`model_prediction`),
so a recording of the virtual prototype shows what the paper saw:

* :func:`stiffen_shortfall` — each stiffening step moves the palm down less than the
  model predicts, and the gap between the two grows with every contraction (13 a);
* :func:`wave_response` — the wave's tilt amplitude is smaller than commanded, and
  the palm is retarded where the motion reverses, at the limits (13 f–g);
* :func:`plateau_tilt` — where one commanded tilt holds while the other moves, the
  measured one drifts: the plateaus are tilted (13 b–c, coupling of the axes).

All inputs are the columns of ``telemetry.csv`` (:func:`wristctl.recordings.read_telemetry`);
SI inside, results in mm and degrees as their names say.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from wristctl.config.wrist import load_wrist_config, mounted
from wristctl.errors import EquilibriumError
from wristctl.kinematics.actuation import ActuationMap
from wristctl.statics import WristModel
from wristctl.statics.rotations import swing_twist

FloatArray = NDArray[np.float64]
PathLike = str | Path


def pose_rows(data: dict[str, np.ndarray]) -> np.ndarray:
    """Indices of the telemetry rows where a new pose sample arrived."""
    pt = data["pose_t_s"]
    finite = np.isfinite(pt)
    return np.flatnonzero(finite & np.concatenate(([True], pt[1:] != pt[:-1])))


def tilts_deg(q: FloatArray) -> FloatArray:
    """Swing (tilt) components about x and y [deg] of ``(n, 4)`` quaternions ``w, x, y, z``."""
    out = np.full((len(q), 2), np.nan)
    for i, qi in enumerate(q):
        if np.all(np.isfinite(qi)):
            out[i] = np.degrees(swing_twist(qi)[0])
    return out


def model_for_recording(directory: PathLike) -> tuple[WristModel, ActuationMap]:
    """The controller's model of a recording: ``wrist.yaml``, its calibration overlays
    and its mount (from ``summary.json``).

    Raises
    ------
    FileNotFoundError
        No ``summary.json``.
    ConfigError
        A calibration overlay named there is missing or bad.
    """
    summary = json.loads((Path(directory) / "summary.json").read_text(encoding="utf-8"))
    config = load_wrist_config(None, tuple(summary.get("calibration") or ()))
    mount = summary.get("mount") or {}
    load = mount.get("load")
    config = mounted(config, gravity_m_s2=tuple(mount.get("gravity_m_s2", config.gravity_m_s2)),
                     load=None if load is None else (load["mass_kg"], tuple(load["point_m"])),
                     label="recording mount")
    return WristModel.from_wrist_config(config), ActuationMap.from_config(config)


def model_prediction(model: WristModel, actuation: ActuationMap,
                     joints: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The model's palm pose at each row of measured motor positions.

    Parameters
    ----------
    model, actuation
        The controller's model and actuation map.
    joints : ndarray, shape (n, 3)
        ``(θ1 [rad], θ2 [rad], d3 [m])`` as the drives report them.

    Returns
    -------
    positions : ndarray, shape (n, 3)
        Palm origin [m] (NaN where the model has no equilibrium).
    quaternions : ndarray, shape (n, 4)
    """
    joints = np.asarray(joints, dtype=float)
    pos = np.full((len(joints), 3), np.nan)
    quat = np.full((len(joints), 4), np.nan)
    start = None
    for i, j in enumerate(joints):
        if not np.all(np.isfinite(j)):
            continue
        try:
            start = model.equilibrium(actuation.rest_lengths_from_motors(j), start=start)
        except (ValueError, EquilibriumError):
            start = None
            continue
        pos[i], quat[i] = start.palm_position, start.palm_quaternion
    return pos, quat


@dataclass(frozen=True)
class Traces:
    """Commanded, measured and model traces at each pose sample.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Capture time [s].
    cmd_mm, meas_mm, model_mm : ndarray, shape (n, 3)
        Palm position [mm].
    cmd_deg, meas_deg, model_deg : ndarray, shape (n, 2)
        Tilt about x and y [deg].
    dwell : ndarray of bool, shape (n,)
        The controller was dwelling at a waypoint.
    segment : ndarray, shape (n,)
        Waypoint segment index.
    """

    t: FloatArray
    cmd_mm: FloatArray
    meas_mm: FloatArray
    model_mm: FloatArray
    cmd_deg: FloatArray
    meas_deg: FloatArray
    model_deg: FloatArray
    dwell: NDArray[np.bool_]
    segment: FloatArray


def traces(data: dict[str, np.ndarray], model: WristModel,
           actuation: ActuationMap) -> Traces:
    """Commanded, measured and model poses at each pose sample of a recording."""
    rows = pose_rows(data)
    col = {k: v[rows] for k, v in data.items() if k != "state"}
    cmd_q = np.stack([col[f"cmd_q{c}"] for c in "wxyz"], axis=1)
    meas_q = np.stack([col[f"palm_q{c}"] for c in "wxyz"], axis=1)
    joints = np.stack([col["fb_m1_rad"], col["fb_m2_rad"], col["fb_m3_m"]], axis=1)
    mp, mq = model_prediction(model, actuation, joints)
    return Traces(
        t=col["pose_t_s"],
        cmd_mm=np.stack([col[f"cmd_p{a}_m"] for a in "xyz"], axis=1) * 1e3,
        meas_mm=np.stack([col[f"palm_p{a}_m"] for a in "xyz"], axis=1) * 1e3,
        model_mm=mp * 1e3, cmd_deg=tilts_deg(cmd_q), meas_deg=tilts_deg(meas_q),
        model_deg=tilts_deg(mq), dwell=col["dwell"] > 0.5, segment=col["segment"])


def _dwell_means(tr: Traces, values: FloatArray) -> FloatArray:
    """Mean of ``values`` over the last half of each dwell, in order."""
    out = []
    idx = np.flatnonzero(tr.dwell)
    if not idx.size:
        return np.empty((0, *values.shape[1:]))
    breaks = np.flatnonzero(np.diff(idx) > 1) + 1
    for block in np.split(idx, breaks):
        tail = block[len(block) // 2:]
        out.append(np.nanmean(values[tail], axis=0))
    return np.array(out)


@dataclass(frozen=True)
class StiffenShortfall:
    """Palm height at each dwell of a stiffening scene.

    Attributes
    ----------
    measured_mm, model_mm : ndarray, shape (n_dwells,)
        Palm z [mm], measured and as the model predicts from the measured motors.
    measured_steps_mm, model_steps_mm : ndarray, shape (n_steps,)
        Downward travel of each stiffening step [mm] (positive down).
    gap_mm : ndarray, shape (n_steps,)
        Accumulated travel the prototype lacks after each step: model − measured [mm].
    """

    measured_mm: FloatArray
    model_mm: FloatArray
    measured_steps_mm: FloatArray
    model_steps_mm: FloatArray
    gap_mm: FloatArray


def stiffen_shortfall(tr: Traces, n_steps: int) -> StiffenShortfall:
    """Measure the stiffening steps of ``stiffen`` (the first ``n_steps`` downward steps)."""
    meas = _dwell_means(tr, tr.meas_mm[:, 2])
    model = _dwell_means(tr, tr.model_mm[:, 2])
    ms = -np.diff(meas)[:n_steps]
    mo = -np.diff(model)[:n_steps]
    return StiffenShortfall(meas, model, ms, mo, np.cumsum(mo - ms))


@dataclass(frozen=True)
class WaveResponse:
    """Peaks of a one-axis wave.

    Attributes
    ----------
    commanded_deg, measured_deg, model_deg : ndarray
        Tilt at each commanded extremum dwell [deg] (signed).
    amplitude_ratio : ndarray
        measured / commanded at each extremum.
    limit_lag_s : ndarray
        At each reversal from an extremum: how much later the measured tilt than the
        commanded one has come back by ``threshold_deg`` [s].
    """

    commanded_deg: FloatArray
    measured_deg: FloatArray
    model_deg: FloatArray
    amplitude_ratio: FloatArray
    limit_lag_s: FloatArray


def _leave_time(t: FloatArray, x: FloatArray, i0: int, threshold: float) -> float:
    """First time after index ``i0`` that ``x`` has moved ``threshold`` from ``x[i0]``."""
    moved = np.flatnonzero(np.abs(x[i0:] - x[i0]) >= threshold)
    return float(t[i0 + moved[0]]) if moved.size else float("nan")


def wave_response(tr: Traces, axis: int, threshold_deg: float = 0.5,
                  min_amplitude_deg: float = 1.0) -> WaveResponse:
    """Extrema of a wave about ``axis`` (0: x, 1: y) and the lag of each reversal."""
    cmd = _dwell_means(tr, tr.cmd_deg[:, axis])
    meas = _dwell_means(tr, tr.meas_deg[:, axis])
    mod = _dwell_means(tr, tr.model_deg[:, axis])
    keep = np.abs(cmd) >= min_amplitude_deg
    # The last pose sample of each extremum dwell: where the reversal starts.
    idx = np.flatnonzero(tr.dwell)
    ends = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    lags = []
    for block, k in zip(ends, keep, strict=False):
        if not k:
            continue
        i0 = int(block[-1])
        lags.append(_leave_time(tr.t, tr.meas_deg[:, axis], i0, threshold_deg)
                    - _leave_time(tr.t, tr.cmd_deg[:, axis], i0, threshold_deg))
    return WaveResponse(cmd[keep], meas[keep], mod[keep], meas[keep] / cmd[keep],
                        np.array(lags))


def plateau_tilt(tr: Traces, min_move_deg: float = 5.0,
                 hold_tolerance_deg: float = 0.01) -> FloatArray:
    """Drift of the held tilt per degree of the moving one, on each plateau [deg/deg].

    A plateau is a move between two waypoints along which one commanded tilt stays
    within ``hold_tolerance_deg`` while the other moves by at least ``min_move_deg``.

    Returns
    -------
    ndarray, shape (n_plateaus,)
        ``|Δ held (measured)| / |Δ moving (commanded)|`` over each plateau (0 for a
        decoupled wrist).
    """
    out = []
    for seg in np.unique(tr.segment[np.isfinite(tr.segment)]):
        sel = np.flatnonzero((tr.segment == seg) & ~tr.dwell)
        if len(sel) < 3:
            continue
        c = tr.cmd_deg[sel]
        for held, moving in ((0, 1), (1, 0)):
            if (np.ptp(c[:, held]) <= hold_tolerance_deg
                    and np.ptp(c[:, moving]) >= min_move_deg):
                m = tr.meas_deg[sel]
                out.append(abs(m[-1, held] - m[0, held]) / np.ptp(c[:, moving]))
    return np.array(out)
