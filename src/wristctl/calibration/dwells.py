"""Dwell segments of recordings: the steady states ``calibrate fit`` explains.

A recording is a ``wristctl run`` directory (``docs/running.md``, *Recording and
plotting*): ``telemetry.csv``
(one row per control tick; the ``dwell`` column is 1 while a waypoint is held) and,
when written by wristctl, ``summary.json`` (its ``mount`` names the gravity vector and
any hung load).  The palm pose comes from the telemetry's ``palm_*`` columns (the
pose source the controller read) or from a separate motion-capture CSV
(``t, px, py, pz, qw, qx, qy, qz``; metres, forearm frame, ``t`` on the telemetry's
``t_s`` time base).

Only the settled part of each dwell is used (its last ``settle_fraction``): there the
drives hold still and the palm is in static equilibrium, which is what the statics
model predicts.  Per dwell the fit gets the mean measured motor positions and the
mean measured pose.
"""

from __future__ import annotations

import csv
import json
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from wristctl.errors import CalibrationDataError, ConfigError
from wristctl.pose import CsvPoseSource
from wristctl.statics.rotations import mean_quaternion

FloatArray = NDArray[np.float64]

POSE_COLUMNS: tuple[str, ...] = (
    "pose_t_s", "palm_px_m", "palm_py_m", "palm_pz_m",
    "palm_qw", "palm_qx", "palm_qy", "palm_qz",
)


def feedback_columns(motor_names: Sequence[str], motor_kinds: Sequence[str]) -> list[str]:
    """Telemetry columns of the measured joint positions (``fb_m1_rad`` … ``fb_m3_m``)."""
    return [f"fb_{n.lower()}_{'rad' if k == 'capstan' else 'm'}"
            for n, k in zip(motor_names, motor_kinds, strict=True)]


@dataclass(frozen=True)
class Dwells:
    """The settled dwells of one recording.

    Attributes
    ----------
    source : str
        The recording directory (or telemetry file).
    gravity_m_s2 : ndarray, shape (3,)
        The mount's gravity vector [m/s²] (from ``summary.json``; the configuration's
        when the recording has none).
    load : tuple (mass [kg], point [m] in the palm frame) or None
        A mass hung on the palm during the recording.
    motors : ndarray, shape (n, n_motors)
        Mean measured joint positions per dwell [rad, rad, m].
    position_m : ndarray, shape (n, 3)
        Mean measured palm position [m].
    quaternion_wxyz : ndarray, shape (n, 4)
        Mean measured palm orientation.
    windows_s : ndarray, shape (n, 2)
        The time window of each dwell that was averaged [s].
    pose_samples : ndarray of int, shape (n,)
        Pose samples averaged per dwell.
    motor_spread : ndarray, shape (n, n_motors)
        Peak-to-peak motor motion within each window [rad, rad, m] (a held servo: ~0).
    """

    source: str
    gravity_m_s2: FloatArray
    load: tuple[float, tuple[float, float, float]] | None
    motors: FloatArray
    position_m: FloatArray
    quaternion_wxyz: FloatArray
    windows_s: FloatArray
    pose_samples: NDArray[np.int_]
    motor_spread: FloatArray

    def __len__(self) -> int:
        return int(self.motors.shape[0])


def read_telemetry(path: str | Path, required: Sequence[str]) -> dict[str, FloatArray]:
    """Read the numeric columns of a telemetry CSV.

    Parameters
    ----------
    path : str or Path
        ``telemetry.csv``.
    required : sequence of str
        Columns that must be present.

    Returns
    -------
    dict of str to ndarray
        Every column that parses as numbers (``state`` and other text columns are
        skipped); empty cells read as NaN.

    Raises
    ------
    CalibrationDataError
        The file cannot be read, has no rows, lacks a required column, or a required
        column holds text.
    """
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise CalibrationDataError(f"{path}: cannot read the telemetry ({exc.strerror or exc})") \
            from exc
    except UnicodeDecodeError as exc:
        raise CalibrationDataError(
            f"{path}: not a text CSV (byte 0x{exc.object[exc.start]:02x} at offset "
            f"{exc.start} is not UTF-8); a telemetry.csv is written by `wristctl run "
            "--record`") from None
    except csv.Error as exc:
        raise CalibrationDataError(f"{path}: not a readable CSV ({exc})") from None
    if len(rows) < 2:
        raise CalibrationDataError(f"{path}: no telemetry rows (expected a header and data)")
    header = [c.strip() for c in rows[0]]
    if len(rows[-1]) < len(header) and len(rows) > 2:
        # A recording cut short mid-row (a killed process): the whole rows are data.
        warnings.warn(f"{path}: the last row has {len(rows[-1])} of {len(header)} columns "
                      "(the recording was cut short); it is ignored", stacklevel=2)
        rows = rows[:-1]
    missing = [c for c in required if c not in header]
    if missing:
        raise CalibrationDataError(
            f"{path}: missing column(s) {missing}; a telemetry CSV needs {list(required)} "
            "(docs/calibration.md, Input formats)"
        )
    body = [r for r in rows[1:] if r]
    out: dict[str, FloatArray] = {}
    for j, name in enumerate(header):
        try:
            out[name] = np.array([float(r[j]) if j < len(r) and r[j] != "" else math.nan
                                  for r in body])
        except ValueError as exc:
            if name in required:
                raise CalibrationDataError(f"{path}: column {name!r} is not numeric ({exc})") \
                    from exc
    return out


def _read_mount(directory: Path, default_gravity: Sequence[float]) -> tuple[
        FloatArray, tuple[float, tuple[float, float, float]] | None]:
    summary = directory / "summary.json"
    if not summary.is_file():
        return np.asarray(default_gravity, dtype=float), None
    try:
        doc = json.loads(summary.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CalibrationDataError(f"{summary}: cannot read ({exc})") from exc
    mount = doc.get("mount") if isinstance(doc, dict) else doc
    if not isinstance(doc, dict) or not isinstance(mount, dict | None):
        raise CalibrationDataError(f"{summary}: expected a JSON object whose 'mount' is "
                               "{gravity_m_s2: [gx, gy, gz], load: ...} (as `run --record` "
                               f"writes it), got {mount!r:.60}")
    if mount is None:
        return np.asarray(default_gravity, dtype=float), None
    raw = mount.get("gravity_m_s2", default_gravity)
    g = np.full(3, np.nan)
    if isinstance(raw, list) and len(raw) == 3 and all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in raw):
        g = np.asarray(raw, dtype=float)
    if not np.all(np.isfinite(g)):
        raise CalibrationDataError(f"{summary}: mount.gravity_m_s2 must be 3 finite numbers "
                               f"[gx, gy, gz] in m/s², got {raw!r}")
    load = mount.get("load")
    if load is not None:
        try:
            mass = float(load["mass_kg"])
            point = tuple(float(x) for x in load["point_m"])
        except (KeyError, TypeError, ValueError) as exc:
            raise CalibrationDataError(
                f"{summary}: mount.load must be {{mass_kg: number, point_m: [x, y, z]}}, "
                f"got {load!r}") from exc
        if len(point) != 3 or not all(math.isfinite(v) for v in (mass, *point)) \
                or mass <= 0.0:
            raise CalibrationDataError(f"{summary}: mount.load needs mass_kg > 0 and a finite "
                                   f"3-vector point_m, got {load!r}")
        load = (mass, point)
    return g, load


def dwell_runs(dwell: FloatArray, segment: FloatArray) -> list[tuple[int, int]]:
    """Row ranges ``[start, stop)`` where ``dwell`` is 1, split where ``segment`` changes."""
    flag = np.nan_to_num(dwell) > 0.5
    runs: list[tuple[int, int]] = []
    start = None
    for i, f in enumerate(flag):
        if f and start is not None and segment[i] != segment[start]:
            runs.append((start, i))
            start = i
        elif f and start is None:
            start = i
        elif not f and start is not None:
            runs.append((start, i))
            start = None
    if start is not None:
        runs.append((start, len(flag)))
    return runs


def extract_dwells(
    recording: str | Path,
    motor_names: Sequence[str],
    motor_kinds: Sequence[str],
    default_gravity: Sequence[float],
    *,
    mocap: CsvPoseSource | None = None,
    settle_fraction: float = 0.5,
    min_pose_samples: int = 5,
    max_clock_mismatch_s: float = 0.5,
) -> Dwells:
    """The settled dwells of one recording.

    Parameters
    ----------
    recording : str or Path
        A recording directory (with ``telemetry.csv``) or the telemetry file itself.
    motor_names, motor_kinds : sequence of str
        The actuation's motors and kinds (``capstan`` / ``screw``), which name the
        feedback columns.
    default_gravity : sequence of float
        [m/s²] when the recording names no mount.
    mocap : CsvPoseSource, optional
        Motion capture on the telemetry's time base; the telemetry's ``palm_*``
        columns when None.
    settle_fraction : float
        The fraction of each dwell, at its end, that is averaged.
    min_pose_samples : int
        Pose samples a dwell window must hold.
    max_clock_mismatch_s : float
        How far the dwell windows may reach outside the motion capture's time span
        before the clocks count as mismatched [s].

    Raises
    ------
    CalibrationDataError
        Missing columns, no dwells, NaN in a dwell's motor feedback or pose, too few
        pose samples in a dwell, or motion capture that does not cover the dwells.
    """
    path = Path(recording)
    directory = path if path.is_dir() else path.parent
    telemetry_path = directory / "telemetry.csv" if path.is_dir() else path
    fb_cols = feedback_columns(motor_names, motor_kinds)
    required = ["t_s", "segment", "dwell", *fb_cols]
    tel = read_telemetry(telemetry_path, required)
    if mocap is None:
        missing = [c for c in POSE_COLUMNS if c not in tel]
        if missing:
            raise CalibrationDataError(
                f"{telemetry_path}: no pose in the telemetry (missing {missing}); give the "
                "motion capture with --mocap CSV"
            )
    gravity, load = _read_mount(directory, default_gravity)
    t = tel["t_s"]
    # A waypoint without a dwell is flagged for a single tick: nothing to average.
    runs = [r for r in dwell_runs(tel["dwell"], tel["segment"]) if r[1] - r[0] >= 3]
    if not runs:
        raise CalibrationDataError(
            f"{telemetry_path}: no dwell segments (the 'dwell' column is never 1); record "
            "a scene with dwells, e.g. `wristctl calibrate sweep`"
        )
    if mocap is not None:
        _check_clocks(mocap, t, runs, telemetry_path, max_clock_mismatch_s)
    fb = np.column_stack([tel[c] for c in fb_cols])
    motors, positions, quats, windows, counts, spreads = [], [], [], [], [], []
    for start, stop in runs:
        t0, t1 = t[start], t[stop - 1]
        lo = t1 - settle_fraction * (t1 - t0)
        rows = np.flatnonzero((t >= lo) & (t <= t1))
        what = f"{telemetry_path}: dwell at t = {t0:.3f}–{t1:.3f} s"
        bad = [c for j, c in enumerate(fb_cols) if not np.all(np.isfinite(fb[rows, j]))]
        if bad:
            raise CalibrationDataError(f"{what}: NaN or empty motor feedback in {bad}")
        motors.append(fb[rows].mean(axis=0))
        spreads.append(np.ptp(fb[rows], axis=0))
        if mocap is not None:
            samples = mocap.samples(lo, t1)
            pos = np.array([s.position_m for s in samples]).reshape(-1, 3)
            q = np.array([s.quaternion_wxyz for s in samples]).reshape(-1, 4)
            source = f"motion capture {mocap.path}"
        else:
            pt = tel["pose_t_s"][rows]
            if not np.all(np.isfinite(pt)):
                raise CalibrationDataError(
                    f"{what}: the telemetry has no pose (pose_t_s empty or NaN); give the "
                    "motion capture with --mocap CSV"
                )
            # The telemetry repeats the latest sample every tick: keep each once.
            _, first = np.unique(pt, return_index=True)
            sel = rows[first]
            sel = sel[tel["pose_t_s"][sel] >= lo]
            pos = np.column_stack([tel[c][sel] for c in POSE_COLUMNS[1:4]])
            q = np.column_stack([tel[c][sel] for c in POSE_COLUMNS[4:]])
            source = "the telemetry's palm_* columns"
            _check_unit(q, what, source)
        if len(pos) < min_pose_samples:
            raise CalibrationDataError(
                f"{what}: only {len(pos)} pose sample(s) from {source} in its settled "
                f"window {lo:.3f}–{t1:.3f} s; need at least {min_pose_samples} (longer "
                "dwells, a faster pose source, or clocks that match)"
            )
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(q))):
            raise CalibrationDataError(f"{what}: NaN in the pose from {source}")
        positions.append(pos.mean(axis=0))
        quats.append(mean_quaternion(q))
        windows.append((lo, t1))
        counts.append(len(pos))
    return Dwells(str(recording), gravity, load, np.array(motors), np.array(positions),
                  np.array(quats), np.array(windows), np.array(counts), np.array(spreads))


def _check_unit(q: FloatArray, what: str, source: str) -> None:
    """Recorded quaternions are unit: one further from it than a rounding is refused
    (as in a --mocap CSV), never normalised without a word."""
    from wristctl.statics.rotations import USER_QUATERNION_NORM_TOLERANCE

    tol = USER_QUATERNION_NORM_TOLERANCE
    norms = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > tol)  # NaN rows are judged later
    if bad.size:
        raise CalibrationDataError(
            f"{what}: {bad.size} quaternion(s) from {source} are not unit (norm "
            f"{norms[bad[0]]:.6g}; allowed |norm - 1| <= {tol:g}): not a recording "
            "wristctl wrote, or one edited by hand")


def _check_clocks(mocap: CsvPoseSource, t: FloatArray, runs: list[tuple[int, int]],
                  telemetry_path: Path, tolerance: float) -> None:
    """Motion capture must span the dwells on the same time base."""
    if len(mocap) == 0:
        raise CalibrationDataError(f"{mocap.path}: the motion-capture CSV has no samples")
    times = [s.t for s in mocap]
    m0, m1 = times[0], times[-1]
    d0, d1 = t[runs[0][0]], t[runs[-1][1] - 1]
    if d0 < m0 - tolerance or d1 > m1 + tolerance:
        raise CalibrationDataError(
            f"the clocks do not match: motion capture {mocap.path} covers t = {m0:.3f}–"
            f"{m1:.3f} s but the dwells of {telemetry_path} span {d0:.3f}–{d1:.3f} s; "
            "the CSV's t must be on the telemetry's t_s time base (shift it, or record "
            "both from the same start)"
        )


def load_mocap(path: str | Path) -> CsvPoseSource:
    """Read a motion-capture CSV, turning its format errors into CalibrationDataError."""
    try:
        return CsvPoseSource(path)
    except ConfigError as exc:
        raise CalibrationDataError(str(exc)) from exc

