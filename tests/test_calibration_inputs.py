"""The input side of calibration and its error paths (the fit itself is tested elsewhere).

Covered: ``transmission.corrections`` in ``wrist.yaml`` and how the actuation map folds
them in; dwell extraction from synthetic telemetry and motion capture; the strict
``calibration.yaml`` loader; calibration overlays on disk; the parameter catalogue's
writers; and the ``calibrate`` command line's refusals.  Nothing here solves a fit or
touches a bus: recordings are CSVs written with numpy, randomness is seeded or
derandomised hypothesis, nothing sleeps.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
from collections.abc import Callable
from pathlib import Path
from tempfile import TemporaryDirectory
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from wristctl.calibration.dwells import (
    POSE_COLUMNS,
    dwell_runs,
    extract_dwells,
    feedback_columns,
    load_mocap,
)
from wristctl.calibration.overlay import combine, read_overlays, write_overlay
from wristctl.calibration.parameters import (
    PALM_TENDON_NODES,
    Parameter,
    catalogue,
    overlay_for,
    select,
)
from wristctl.calibration.settings import load_calibration_settings
from wristctl.cli import main
from wristctl.config import Where, load_yaml
from wristctl.config.wrist import WristConfig, load_wrist_config, parse_wrist_config
from wristctl.control.recorder import TELEMETRY_COLUMNS
from wristctl.errors import CalibrationError, ConfigError
from wristctl.kinematics.actuation import ActuationMap
from wristctl.paths import default_config_file

BASE = load_wrist_config()
MOTORS = ("M1", "M2", "M3")
KINDS = ("capstan", "capstan", "screw")
FB = feedback_columns(MOTORS, KINDS)
GRAVITY = (0.0, 0.0, -9.81)
DT = 0.01  # telemetry tick [s]


# ------------------------------------------------------------------------ helpers
def _wrist_doc() -> dict[str, Any]:
    data, _ = load_yaml(default_config_file("wrist.yaml"))
    return copy.deepcopy(data)


def _write_yaml(path: Path, data: Any) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def quantities(config: WristConfig) -> dict[str, float]:
    """Every number of a configuration, by a flat name (what a calibration may change)."""
    q: dict[str, float] = {f"gravity.{i}": g for i, g in enumerate(config.gravity_m_s2)}
    for b in config.bodies:
        q[f"bodies.{b.name}.mass"] = b.mass_kg
        for i in range(3):
            q[f"bodies.{b.name}.com.{i}"] = b.com_m[i]
            q[f"bodies.{b.name}.assembly_position.{i}"] = b.assembly_position_m[i]
        for i in range(4):
            q[f"bodies.{b.name}.assembly_quaternion.{i}"] = b.assembly_quaternion_wxyz[i]
    for n in config.nodes:
        for i in range(3):
            q[f"nodes.{n.name}.{i}"] = n.position_m[i]
    for e in config.elements:
        q[f"elements.{e.name}.stiffness"] = e.stiffness_N_per_m
        q[f"elements.{e.name}.rest_length"] = e.rest_length_m
        q[f"elements.{e.name}.damping"] = e.damping_N_s_per_m
    tr = config.transmission
    q["transmission.capstan_radius"] = tr.capstan_radius_m
    q["transmission.pulley_ratio"] = tr.pulley_ratio
    for m in (*tr.capstans, *tr.screw):
        q[f"transmission.gain.{m}"] = tr.gains[m]
        q[f"transmission.zero_offset.{m}"] = tr.zero_offsets[m]
    lim = config.limits
    q["limits.min_remaining"] = lim.min_remaining_tendon_length_m
    q["limits.tension_min"] = lim.tension_min_N
    q["limits.tension_max"] = lim.tension_max_N
    q["solver.force"] = config.solver.force_tolerance_N
    q["solver.moment"] = config.solver.moment_tolerance_Nm
    q["solver.iterations"] = config.solver.max_iterations
    return q


def structure(config: WristConfig) -> tuple[Any, ...]:
    """The non-numeric part of a configuration (names, kinds, topology)."""
    return (
        tuple((b.name, b.fixed) for b in config.bodies),
        tuple((n.name, n.body) for n in config.nodes),
        tuple((e.name, e.kind, e.nodes, e.tension_only) for e in config.elements),
        dict(config.transmission.capstans), dict(config.transmission.screw),
    )


def changed(a: WristConfig, b: WristConfig, rtol: float = 1e-12) -> dict[str, tuple]:
    """The quantities that differ between two configurations: name → (a, b)."""
    qa, qb = quantities(a), quantities(b)
    assert qa.keys() == qb.keys()
    assert structure(a) == structure(b)
    return {k: (qa[k], qb[k]) for k in qa
            if not math.isclose(qa[k], qb[k], rel_tol=rtol, abs_tol=1e-15)}


def write_telemetry(path: Path, columns: dict[str, Any], drop: tuple[str, ...] = ()) -> Path:
    """A telemetry CSV as the recorder writes it: TELEMETRY_COLUMNS, NaN as empty cells."""
    n = len(np.asarray(columns["t_s"]))
    header = [c for c in TELEMETRY_COLUMNS if c not in drop]
    cells = np.full((n, len(header)), "", dtype=object)
    for j, name in enumerate(header):
        if name == "state":
            cells[:, j] = "running"
        elif name in columns:
            v = np.broadcast_to(np.asarray(columns[name], dtype=float), (n,))
            cells[:, j] = np.where(np.isfinite(v), np.char.mod("%.17g", v), "")
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, cells, fmt="%s", delimiter=",", header=",".join(header), comments="")
    return path


def _quaternion(rotvec: np.ndarray) -> np.ndarray:
    theta = float(np.linalg.norm(rotvec))
    if theta == 0.0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate([[math.cos(theta / 2)], math.sin(theta / 2) * rotvec / theta])


def synthetic_columns(n_dwells: int, *, seed: int = 0, dwell_ticks: int = 40,
                      move_ticks: int = 10, pose_every: int = 2, t0: float = 1.0
                      ) -> dict[str, np.ndarray]:
    """Telemetry of a sweep-like run: a move, then a dwell, per grid point.

    In each dwell the first half is a transient (the motors still 0.05 from the
    target); the second half holds the target within 1 µ.  Pose samples arrive every
    ``pose_every`` ticks and are repeated on the ticks in between (as the recorder
    does).
    """
    rng = np.random.default_rng(seed)
    targets = rng.uniform([-0.2, -0.2, -0.002], [0.2, 0.2, 0.004], size=(n_dwells, 3))
    seg, dwell, fb = [], [], []
    prev = np.zeros(3)
    for i, target in enumerate(targets):
        for k in range(move_ticks):
            seg.append(2 * i)
            dwell.append(0.0)
            fb.append(prev + (target - prev) * (k + 1) / move_ticks)
        for k in range(dwell_ticks):
            seg.append(2 * i + 1)
            dwell.append(1.0)
            transient = 0.05 if k < dwell_ticks // 2 else 0.0
            fb.append(target + transient + rng.normal(0.0, 1e-6, 3))
        prev = target
    n = len(seg)
    t = t0 + DT * np.arange(n)
    fbm = np.array(fb)
    cols: dict[str, np.ndarray] = {"t_s": t, "segment": np.array(seg, float),
                                   "dwell": np.array(dwell)}
    for j, c in enumerate(FB):
        cols[c] = fbm[:, j]
    sample_rows = np.arange(0, n, pose_every)
    latest = sample_rows[np.searchsorted(sample_rows, np.arange(n), side="right") - 1]
    pos = np.column_stack([0.01 * fbm[:, 1], -0.01 * fbm[:, 0], 0.03 + fbm[:, 2]])
    pos = pos + rng.normal(0.0, 1e-5, pos.shape)
    quat = np.array([_quaternion(np.array([0.5 * a, 0.5 * b, 0.0])) for a, b, _ in fbm])
    cols["pose_t_s"] = t[latest]
    for j, c in enumerate(POSE_COLUMNS[1:4]):
        cols[c] = pos[latest, j]
    for j, c in enumerate(POSE_COLUMNS[4:]):
        cols[c] = quat[latest, j]
    return cols


def write_recording(directory: Path, cols: dict[str, np.ndarray],
                    mount: dict[str, Any] | None = None, drop: tuple[str, ...] = ()) -> Path:
    write_telemetry(directory / "telemetry.csv", cols, drop)
    # A recording that ran to its end has a summary (without one, fit cannot tell).
    summary = {"complete": True, **({} if mount is None else {"mount": mount})}
    (directory / "summary.json").write_text(json.dumps(summary), encoding="utf-8")
    return directory


def _extract(recording: Path, **kwargs: Any):
    return extract_dwells(recording, MOTORS, KINDS, GRAVITY, **kwargs)


def write_mocap(path: Path, t: np.ndarray, position: np.ndarray, quat: np.ndarray) -> Path:
    rows = np.column_stack([t, position, quat])
    np.savetxt(path, rows, fmt="%.17g", delimiter=",", header="t,px,py,pz,qw,qx,qy,qz",
               comments="")
    return path


# ------------------------------------------------- 1. transmission.corrections parsing
def test_corrections_default_to_gain_one_and_zero_offset_when_absent(tmp_path: Path) -> None:
    doc = _wrist_doc()
    del doc["transmission"]["corrections"]
    cfg = load_wrist_config(_write_yaml(tmp_path / "wrist.yaml", doc))
    assert dict(cfg.transmission.gains) == {"M1": 1.0, "M2": 1.0, "M3": 1.0}
    assert dict(cfg.transmission.zero_offsets) == {"M1": 0.0, "M2": 0.0, "M3": 0.0}
    amap = ActuationMap.from_config(cfg)
    np.testing.assert_array_equal(amap.zero, np.zeros(3))
    # The uncorrected map is the transmission's: ±r per capstan, −p for the screw.
    r, p = cfg.transmission.capstan_radius_m, cfg.transmission.pulley_ratio
    # Rows q1..q4, columns M1..M3: M1 shortens q3 and lengthens q1, M2 shortens q4 and
    # lengthens q2, the screw shortens all four.
    expected = np.array([[r, 0.0, -p], [0.0, r, -p], [-r, 0.0, -p], [0.0, -r, -p]])
    np.testing.assert_allclose(amap.matrix, expected, rtol=0, atol=1e-15)
    assert not changed(cfg, BASE), "the built-in corrections are the identity"


def test_a_partial_corrections_entry_leaves_the_rest_at_the_defaults(tmp_path: Path) -> None:
    doc = _wrist_doc()
    doc["transmission"]["corrections"] = {"M2": {"gain": 1.25}}
    cfg = load_wrist_config(_write_yaml(tmp_path / "wrist.yaml", doc))
    assert dict(cfg.transmission.gains) == {"M1": 1.0, "M2": 1.25, "M3": 1.0}
    assert dict(cfg.transmission.zero_offsets) == {"M1": 0.0, "M2": 0.0, "M3": 0.0}


@pytest.mark.parametrize(("motor", "entry", "key", "allowed"), [
    ("M1", {"zero_offset_m": 0.001}, "transmission.corrections.M1.zero_offset_m",
     ("gain", "zero_offset_rad")),
    ("M2", {"gain": 1.0, "zero_offset_m": 0.0}, "transmission.corrections.M2.zero_offset_m",
     ("gain", "zero_offset_rad")),
    ("M3", {"zero_offset_rad": 0.01}, "transmission.corrections.M3.zero_offset_rad",
     ("gain", "zero_offset_m")),
    ("M3", {"offset": 0.0}, "transmission.corrections.M3.offset", ("gain", "zero_offset_m")),
])
def test_an_offset_in_the_wrong_unit_is_refused_naming_the_key(
        tmp_path: Path, motor: str, entry: dict, key: str, allowed: tuple[str, ...]) -> None:
    doc = _wrist_doc()
    doc["transmission"]["corrections"][motor] = entry
    path = _write_yaml(tmp_path / "wrist.yaml", doc)
    with pytest.raises(ConfigError) as info:
        load_wrist_config(path)
    err = info.value
    assert err.source == str(path)
    assert err.key == key
    assert str(sorted(allowed)) in err.problem, err.problem


@pytest.mark.parametrize("gain", [0.0, -0.5, -1e-12, float("nan"), float("inf"), "fast"])
def test_a_gain_that_is_not_a_positive_finite_number_is_refused(tmp_path: Path,
                                                                gain: Any) -> None:
    doc = _wrist_doc()
    doc["transmission"]["corrections"]["M2"]["gain"] = gain
    path = _write_yaml(tmp_path / "wrist.yaml", doc)
    with pytest.raises(ConfigError) as info:
        load_wrist_config(path)
    assert info.value.key == "transmission.corrections.M2.gain"
    assert str(path) in str(info.value)


def test_an_unknown_motor_in_the_corrections_is_refused(tmp_path: Path) -> None:
    doc = _wrist_doc()
    doc["transmission"]["corrections"]["M4"] = {"gain": 1.0}
    path = _write_yaml(tmp_path / "wrist.yaml", doc)
    with pytest.raises(ConfigError) as info:
        load_wrist_config(path)
    assert info.value.key == "transmission.corrections.M4"
    for m in MOTORS:
        assert repr(m) in info.value.problem


def test_an_overlay_setting_corrections_loads_on_the_built_in_config(tmp_path: Path) -> None:
    path = _write_yaml(tmp_path / "cal.yaml", {"transmission": {"corrections": {
        "M1": {"gain": 1.1, "zero_offset_rad": 0.02},
        "M3": {"zero_offset_m": 0.0005},
    }}})
    cfg = load_wrist_config(None, (path,))
    assert str(path) in cfg.source
    assert dict(cfg.transmission.gains) == {"M1": 1.1, "M2": 1.0, "M3": 1.0}
    assert dict(cfg.transmission.zero_offsets) == {"M1": 0.02, "M2": 0.0, "M3": 0.0005}
    np.testing.assert_array_equal(ActuationMap.from_config(cfg).zero, [0.02, 0.0, 0.0005])
    assert set(changed(BASE, cfg)) == {"transmission.gain.M1", "transmission.zero_offset.M1",
                                       "transmission.zero_offset.M3"}


def test_an_overlay_with_an_offset_in_the_wrong_unit_is_refused(tmp_path: Path) -> None:
    path = _write_yaml(tmp_path / "cal.yaml", {"transmission": {"corrections": {
        "M1": {"zero_offset_m": 0.001}}}})
    with pytest.raises(ConfigError) as info:
        load_wrist_config(None, (path,))
    assert info.value.key == "transmission.corrections.M1.zero_offset_m"
    assert str(path) in str(info.value)


# ---------------------------------------------------- 2. ActuationMap with corrections
def _with_corrections(gains: np.ndarray, offsets: np.ndarray) -> WristConfig:
    doc = _wrist_doc()
    doc["transmission"]["corrections"] = {
        m: {"gain": float(g), ("zero_offset_rad" if k == "capstan" else "zero_offset_m"):
            float(o)}
        for m, k, g, o in zip(MOTORS, KINDS, gains, offsets, strict=True)}
    return parse_wrist_config(doc, Where("<corrections under test>"))


_gain = st.floats(0.5, 2.0)
_angle = st.floats(-0.5, 0.5)
_travel = st.floats(-0.005, 0.005)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(gains=st.tuples(_gain, _gain, _gain), offsets=st.tuples(_angle, _angle, _travel),
       motors=st.tuples(_angle, _angle, _travel))
def test_corrections_fold_into_the_actuation_map(gains: tuple, offsets: tuple,
                                                  motors: tuple) -> None:
    g, o, m = np.array(gains), np.array(offsets), np.array(motors)
    plain = ActuationMap.from_config(BASE)
    amap = ActuationMap.from_config(_with_corrections(g, o))
    assert amap.motor_names == plain.motor_names == MOTORS
    assert amap.motor_kinds == KINDS
    np.testing.assert_array_equal(amap.zero, o)
    # At the calibrated zero the tendons have their configured rest lengths.
    configured = [e.rest_length_m for e in BASE.tendons]
    np.testing.assert_allclose(amap.rest_lengths_from_motors(amap.zero), configured,
                               rtol=0, atol=1e-15)
    # Gains scale the nominal matrix column by column.
    np.testing.assert_allclose(amap.matrix, plain.matrix * g[None, :], rtol=1e-15, atol=0)
    # L0 = L0n + A diag(g) (m − o): the corrected map is the nominal one at g·(m − o).
    np.testing.assert_allclose(amap.rest_lengths_from_motors(m),
                               plain.rest_lengths_from_motors(g * (m - o)), rtol=0, atol=1e-15)
    # Round trip motors → rest lengths → motors.
    back, residual = amap.motors_from_rest_lengths(amap.rest_lengths_from_motors(m))
    np.testing.assert_allclose(back, m, rtol=0, atol=1e-12)
    assert residual < 1e-15


# ----------------------------------------------------------------- 3. dwells: runs
@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.sampled_from([0.0, 1.0, math.nan]), st.integers(0, 3)),
                max_size=40))
def test_dwell_runs_are_the_maximal_same_segment_stretches_of_dwell_rows(
        rows: list[tuple[float, int]]) -> None:
    dwell = np.array([r[0] for r in rows], dtype=float)
    segment = np.array([r[1] for r in rows], dtype=float)
    flag = dwell == 1.0
    runs = dwell_runs(dwell, segment)
    covered = np.zeros(len(rows), dtype=int)
    for start, stop in runs:
        assert 0 <= start < stop <= len(rows)
        covered[start:stop] += 1
        assert np.all(flag[start:stop]), "a run holds dwell rows only"
        assert np.all(segment[start:stop] == segment[start]), "a run stays in one segment"
        # Maximal: the rows either side end the run (not a dwell, or another segment).
        if start > 0:
            assert not flag[start - 1] or segment[start - 1] != segment[start]
        if stop < len(rows):
            assert not flag[stop] or segment[stop] != segment[start]
    np.testing.assert_array_equal(covered, flag.astype(int), err_msg="each dwell row once")
    assert runs == sorted(runs)


def test_dwell_runs_split_where_the_segment_changes_without_a_gap() -> None:
    dwell = np.array([0, 1, 1, 1, 1, 1, 0, 0, 1, 1], dtype=float)
    segment = np.array([0, 1, 1, 2, 2, 2, 3, 3, 3, 3], dtype=float)
    assert dwell_runs(dwell, segment) == [(1, 3), (3, 6), (8, 10)]


# ------------------------------------------------------------ 3. dwells: extraction
@st.composite
def layouts(draw: st.DrawFn) -> dict[str, Any]:
    n = draw(st.integers(1, 3))
    return {
        "lengths": draw(st.lists(st.integers(4, 25), min_size=n, max_size=n)),
        "gaps": draw(st.lists(st.integers(0, 4), min_size=n, max_size=n)),
        "blips": draw(st.lists(st.integers(0, 2), min_size=n, max_size=n)),
        "tail": draw(st.integers(0, 3)),
        "fraction": draw(st.floats(0.15, 1.0)),
        "seed": draw(st.integers(0, 2**32 - 1)),
    }


@settings(max_examples=60, deadline=None, derandomize=True)
@given(layouts())
def test_extract_dwells_averages_only_the_settled_window(layout: dict[str, Any]) -> None:
    """Per dwell: the mean over the rows of its last ``settle_fraction`` and each pose
    sample captured in that window once; nothing before the window, no 1–2-tick dwell
    flags, no NaN outside the windows changes the result."""
    f = layout["fraction"]
    for L in layout["lengths"]:
        x = (1.0 - f) * (L - 1)  # window = dwell rows j >= x (j from 0)
        assume(abs(x - round(x)) > 1e-6)
    rng = np.random.default_rng(layout["seed"])
    seg, dwell, windows, dwell_rows = [], [], [], []
    segment_id = 0
    for L, gap, blip in zip(layout["lengths"], layout["gaps"], layout["blips"], strict=True):
        segment_id += 1
        seg += [segment_id] * blip              # a waypoint without a dwell: ignored
        dwell += [1.0] * blip
        seg += [-1] * gap
        dwell += list(rng.choice([0.0, math.nan], size=gap))
        segment_id += 1
        start = len(seg)
        seg += [segment_id] * L
        dwell += [1.0] * L
        first = start + math.ceil((1.0 - f) * (L - 1))
        windows.append(np.arange(first, start + L))
        dwell_rows.append((start, start + L))
    seg += [-1] * layout["tail"]
    dwell += [0.0] * layout["tail"]
    n = len(seg)
    t = 2.0 + DT * np.arange(n)
    in_window = np.zeros(n, dtype=bool)
    for w in windows:
        in_window[w] = True
    # Motors: near a target in the windows, far away (or missing) everywhere else.
    fb = rng.normal(0.0, 1e-3, (n, 3)) + rng.uniform(-0.2, 0.2, 3)
    far = ~in_window
    fb[far] += rng.uniform(5.0, 50.0, (int(far.sum()), 3))
    fb[far & (rng.random(n) < 0.2)] = math.nan
    # Pose: samples on random ticks (always on a dwell's last tick), held in between,
    # quaternions of small tilts with random signs (q and −q are the same rotation).
    is_sample = rng.random(n) < 0.5
    is_sample[0] = True
    for _, stop in dwell_rows:
        is_sample[stop - 1] = True
    latest = np.maximum.accumulate(np.where(is_sample, np.arange(n), 0))
    pos = rng.normal(0.0, 0.005, (n, 3)) + np.array([0.0, 0.0, 0.03])
    quat = np.array([_quaternion(rng.normal(0.0, 0.1, 3)) for _ in range(n)])
    quat *= rng.choice([-1.0, 1.0], size=(n, 1))
    cols: dict[str, Any] = {"t_s": t, "segment": np.array(seg, float), "dwell": np.array(dwell)}
    for j, c in enumerate(FB):
        cols[c] = fb[:, j]
    cols["pose_t_s"] = t[latest]
    for j, c in enumerate(POSE_COLUMNS[1:4]):
        cols[c] = pos[latest, j]
    for j, c in enumerate(POSE_COLUMNS[4:]):
        cols[c] = quat[latest, j]
    with TemporaryDirectory() as tmp:
        rec = write_recording(Path(tmp), cols)
        d = _extract(rec, settle_fraction=f, min_pose_samples=1)
    assert len(d) == len(windows)
    for i, ((start, stop), w) in enumerate(zip(dwell_rows, windows, strict=True)):
        np.testing.assert_allclose(d.motors[i], fb[w].mean(axis=0), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(d.motor_spread[i], np.ptp(fb[w], axis=0), atol=1e-12)
        t0, t1 = t[start], t[stop - 1]
        np.testing.assert_allclose(d.windows_s[i], [t1 - f * (t1 - t0), t1], atol=1e-12)
        samples = w[is_sample[w]]
        assert d.pose_samples[i] == len(samples)
        np.testing.assert_allclose(d.position_m[i], pos[samples].mean(axis=0), atol=1e-15)
        q = quat[samples] * np.where(quat[samples] @ quat[samples[0]] < 0, -1.0, 1.0)[:, None]
        q_mean = q.mean(axis=0) / np.linalg.norm(q.mean(axis=0))
        assert abs(float(d.quaternion_wxyz[i] @ q_mean)) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(d.gravity_m_s2, GRAVITY)
    assert d.load is None


def test_a_sweep_like_recording_yields_its_targets(tmp_path: Path) -> None:
    cols = synthetic_columns(4, seed=3)
    rec = write_recording(tmp_path / "rec", cols)
    d = _extract(rec, settle_fraction=0.5, min_pose_samples=5)
    assert len(d) == 4
    targets = np.random.default_rng(3).uniform([-0.2, -0.2, -0.002], [0.2, 0.2, 0.004],
                                              size=(4, 3))
    np.testing.assert_allclose(d.motors, targets, atol=1e-6)  # the transient stays out
    assert np.all(d.motor_spread < 1e-5)
    assert np.all(d.pose_samples == 10)  # 20 settled ticks, a pose every other tick
    # The telemetry file itself may be given instead of its directory.
    d2 = _extract(rec / "telemetry.csv", settle_fraction=0.5, min_pose_samples=5)
    np.testing.assert_array_equal(d2.motors, d.motors)


def test_mount_gravity_and_load_come_from_summary_json(tmp_path: Path) -> None:
    cols = synthetic_columns(2)
    mount = {"gravity_m_s2": [0.0, -9.81, 0.0],
             "load": {"mass_kg": 0.2, "point_m": [0.0, 0.0, 0.05]}}
    d = _extract(write_recording(tmp_path / "sag", cols, mount=mount))
    np.testing.assert_array_equal(d.gravity_m_s2, [0.0, -9.81, 0.0])
    assert d.load == (0.2, (0.0, 0.0, 0.05))
    # No summary, or one without a mount: the default gravity, no load.
    for name, summary in (("none", None), ("no-mount", {"duration_s": 1.0})):
        rec = write_recording(tmp_path / name, cols)
        if summary is not None:
            (rec / "summary.json").write_text(json.dumps(summary), encoding="utf-8")
        d = extract_dwells(rec, MOTORS, KINDS, (1.0, 2.0, -3.0))
        np.testing.assert_array_equal(d.gravity_m_s2, [1.0, 2.0, -3.0])
        assert d.load is None


def test_a_malformed_mount_gravity_is_a_calibration_error(tmp_path: Path) -> None:
    rec = write_recording(tmp_path / "rec", synthetic_columns(2),
                          mount={"gravity_m_s2": [0.0, -9.81]})
    with pytest.raises(CalibrationError, match="gravity_m_s2"):
        _extract(rec)


def test_a_malformed_mount_load_is_a_calibration_error(tmp_path: Path) -> None:
    rec = write_recording(tmp_path / "rec", synthetic_columns(2),
                          mount={"gravity_m_s2": [0.0, 0.0, -9.81], "load": {"mass_kg": 0.2}})
    with pytest.raises(CalibrationError, match="load"):
        _extract(rec)


def test_missing_columns_are_listed(tmp_path: Path) -> None:
    rec = write_recording(tmp_path / "rec", synthetic_columns(2), drop=("fb_m3_m", "segment"))
    with pytest.raises(CalibrationError, match="missing column") as info:
        _extract(rec)
    assert "'fb_m3_m'" in str(info.value) and "'segment'" in str(info.value)
    assert "'pose_t_s'" not in str(info.value).split(";")[0]


def test_a_recording_without_dwells_is_refused(tmp_path: Path) -> None:
    cols = synthetic_columns(3)
    cols["dwell"] = np.zeros_like(cols["dwell"])
    with pytest.raises(CalibrationError, match="no dwell segments"):
        _extract(write_recording(tmp_path / "none", cols))
    # Dwell flags of one or two ticks (waypoints without a dwell) are not dwells either.
    blips = np.zeros_like(cols["dwell"])
    blips[[5, 20, 21, 60]] = 1.0
    cols["dwell"] = blips
    with pytest.raises(CalibrationError, match="no dwell segments"):
        _extract(write_recording(tmp_path / "blips", cols))


def test_nan_motor_feedback_in_a_settled_window_is_refused(tmp_path: Path) -> None:
    cols = synthetic_columns(3)
    rows = np.flatnonzero(cols["dwell"] == 1.0)
    cols["fb_m2_rad"] = cols["fb_m2_rad"].copy()
    # A gap in the transient part of a dwell does not matter …
    cols["fb_m2_rad"][rows[42]] = math.nan  # dwell 2, tick 2 of 40
    assert len(_extract(write_recording(tmp_path / "early", cols))) == 3
    # … one in its settled window does.
    cols["fb_m2_rad"][rows[-1]] = math.nan
    with pytest.raises(CalibrationError, match="motor feedback") as info:
        _extract(write_recording(tmp_path / "late", cols))
    assert "fb_m2_rad" in str(info.value) and "fb_m1_rad" not in str(info.value)


def test_telemetry_without_pose_and_no_mocap_points_to_mocap(tmp_path: Path) -> None:
    cols = synthetic_columns(2)
    for c in POSE_COLUMNS:
        cols[c] = np.full_like(cols["t_s"], math.nan)  # no pose source: empty cells
    with pytest.raises(CalibrationError, match="--mocap"):
        _extract(write_recording(tmp_path / "rec", cols))


def test_telemetry_lacking_pose_columns_and_no_mocap_points_to_mocap(tmp_path: Path) -> None:
    rec = write_recording(tmp_path / "rec", synthetic_columns(2), drop=POSE_COLUMNS)
    with pytest.raises(CalibrationError, match="--mocap"):
        _extract(rec)


def test_too_few_pose_samples_in_a_window_are_refused(tmp_path: Path) -> None:
    rec = write_recording(tmp_path / "rec", synthetic_columns(2, pose_every=8))
    with pytest.raises(CalibrationError, match=r"only [1-4] pose sample\(s\)") as info:
        _extract(rec, min_pose_samples=5)
    assert "need at least 5" in str(info.value)
    assert len(_extract(rec, min_pose_samples=2)) == 2


def _mocap_for(cols: dict[str, np.ndarray], path: Path, shift_s: float = 0.0,
               rate_hz: float = 250.0, span: tuple[float, float] | None = None) -> Path:
    t0, t1 = span or (float(cols["t_s"][0]), float(cols["t_s"][-1]))
    t = np.arange(t0, t1 + 0.5 / rate_hz, 1.0 / rate_hz)
    rng = np.random.default_rng(7)
    pos = rng.normal(0.0, 1e-3, (len(t), 3)) + np.array([0.0, 0.0, 0.03])
    quat = np.array([_quaternion(v) for v in rng.normal(0.0, 0.01, (len(t), 3))])
    return write_mocap(path, t + shift_s, pos, quat)


def test_motion_capture_supplies_the_pose_on_the_telemetry_time_base(tmp_path: Path) -> None:
    cols = synthetic_columns(3)
    for c in POSE_COLUMNS:
        cols[c] = np.full_like(cols["t_s"], math.nan)
    rec = write_recording(tmp_path / "rec", cols)
    mocap = load_mocap(_mocap_for(cols, tmp_path / "mocap.csv"))
    d = _extract(rec, mocap=mocap)
    assert len(d) == 3
    times = np.array([s.t for s in mocap])
    pos = np.array([s.position_m for s in mocap])
    for i, (lo, hi) in enumerate(d.windows_s):
        inside = (times > lo) & (times <= hi)
        assert d.pose_samples[i] == inside.sum() >= 45  # 0.195 s at 250 Hz
        np.testing.assert_allclose(d.position_m[i], pos[inside].mean(axis=0), atol=1e-15)


@pytest.mark.parametrize(("shift_s", "span"), [
    (1000.0, None),             # the capture's own clock, not the telemetry's
    (-1000.0, None),
    (0.0, (0.0, 1.5)),          # ends 1 s before the last dwell (tolerance 0.5 s)
])
def test_motion_capture_that_does_not_cover_the_dwells_is_refused(
        tmp_path: Path, shift_s: float, span: tuple[float, float] | None) -> None:
    cols = synthetic_columns(3)
    rec = write_recording(tmp_path / "rec", cols)
    mocap = load_mocap(_mocap_for(cols, tmp_path / "mocap.csv", shift_s, span=span))
    with pytest.raises(CalibrationError, match="clocks do not match") as info:
        _extract(rec, mocap=mocap, max_clock_mismatch_s=0.5)
    assert "mocap.csv" in str(info.value)


def test_an_empty_motion_capture_is_refused(tmp_path: Path) -> None:
    cols = synthetic_columns(2)
    path = tmp_path / "mocap.csv"
    path.write_text("t,px,py,pz,qw,qx,qy,qz\n", encoding="utf-8")
    with pytest.raises(CalibrationError, match="no samples"):
        _extract(write_recording(tmp_path / "rec", cols), mocap=load_mocap(path))


@pytest.mark.parametrize(("text", "phrase"), [
    ("time,px,py,pz,qw,qx,qy,qz\n0.0,0,0,0.03,1,0,0,0\n", "expected columns"),
    ("t,px,py,pz,qw,qx,qy\n0.0,0,0,0.03,1,0,0\n", "expected columns"),
    ("", "expected columns"),
    ("t,px,py,pz,qw,qx,qy,qz\n0.0,0,0,nan,1,0,0,0\n", "finite"),
    ("t,px,py,pz,qw,qx,qy,qz\n0.0,0,0,0.03,1,0,0,0\n0.1,0,0,x,1,0,0,0\n", "not a number"),
    ("t,px,py,pz,qw,qx,qy,qz\n0.0,0,0,0.03,1,0,0\n", "8 values"),
    ("t,px,py,pz,qw,qx,qy,qz\n0.0,0,0,0.03,2,0,0,0\n", "unit"),
    ("t,px,py,pz,qw,qx,qy,qz\n0.1,0,0,0.03,1,0,0,0\n0.1,0,0,0.03,1,0,0,0\n", "increase"),
])
def test_a_malformed_motion_capture_csv_is_a_calibration_error(
        tmp_path: Path, text: str, phrase: str) -> None:
    path = tmp_path / "mocap.csv"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(CalibrationError, match=phrase) as info:
        load_mocap(path)
    assert str(path) in str(info.value)
    assert not isinstance(info.value, ConfigError)


def test_a_missing_motion_capture_file_is_a_calibration_error(tmp_path: Path) -> None:
    with pytest.raises(CalibrationError, match="cannot read"):
        load_mocap(tmp_path / "absent.csv")


# --------------------------------------------------------------------- 4. settings
CALIBRATION_YAML = default_config_file("calibration.yaml")


def _settings_doc() -> dict[str, Any]:
    return yaml.safe_load(CALIBRATION_YAML.read_text(encoding="utf-8"))


def test_the_built_in_calibration_settings_load_as_written() -> None:
    doc = _settings_doc()
    s = load_calibration_settings()
    assert s.source == str(CALIBRATION_YAML)
    sw = doc["sweep"]
    assert s.sweep.m3_levels_m == tuple(sw["m3_levels_m"])
    assert (s.sweep.capstan_amplitude_rad, s.sweep.grid_points, s.sweep.tension_margin,
            s.sweep.dwell_s, s.sweep.settle_fraction) == (
        sw["capstan_amplitude_rad"], sw["grid_points"], sw["tension_margin"], sw["dwell_s"],
        sw["settle_fraction"])
    fit = doc["fit"]
    assert s.fit.min_dwells == fit["min_dwells"]
    assert s.min_pose_samples_per_dwell == fit["min_pose_samples_per_dwell"]
    assert s.max_clock_mismatch_s == fit["max_clock_mismatch_s"]
    assert s.fit.identifiability_threshold == fit["identifiability_threshold"]
    assert s.zero.rate_hz == doc["zero"]["rate_hz"]
    assert s.sweep.grid_points % 2 == 1


def test_a_copy_of_the_settings_with_boundary_values_loads(tmp_path: Path) -> None:
    doc = _settings_doc()
    doc["sweep"].update(grid_points=1, tension_margin=1.0, settle_fraction=1.0)
    doc["fit"].update(min_dwells=1, max_clock_mismatch_s=0.0)
    s = load_calibration_settings(_write_yaml(tmp_path / "cal.yaml", doc))
    assert (s.sweep.grid_points, s.sweep.tension_margin, s.fit.min_dwells) == (1, 1.0, 1)


def _set(section: str, key: str, value: Any) -> Callable[[dict], None]:
    return lambda d: d[section].__setitem__(key, value)


@pytest.mark.parametrize(("mutate", "key", "phrase"), [
    (lambda d: d.__setitem__("homing", {}), "homing", "allowed keys"),
    (_set("sweep", "dwell_time_s", 1.0), "sweep.dwell_time_s", "allowed keys"),
    (_set("fit", "min_dwell", 8), "fit.min_dwell", "allowed keys"),
    (_set("zero", "speed_deg_s", 10.0), "zero.speed_deg_s", "allowed keys"),
    (lambda d: d.pop("fit"), "<document>", "missing required key"),
    (lambda d: d["sweep"].pop("dwell_s"), "sweep", "missing required key"),
    (_set("sweep", "grid_points", 4), "sweep.grid_points", "odd"),
    (_set("sweep", "grid_points", 0), "sweep.grid_points", ">= 1"),
    (_set("sweep", "grid_points", 5.0), "sweep.grid_points", "integer"),
    (_set("sweep", "tension_margin", 1.2), "sweep.tension_margin", "(0, 1]"),
    (_set("sweep", "tension_margin", 0.0), "sweep.tension_margin", "> 0"),
    (_set("sweep", "settle_fraction", 1.5), "sweep.settle_fraction", "(0, 1]"),
    (_set("sweep", "dwell_s", -1.0), "sweep.dwell_s", "> 0"),
    (_set("sweep", "dwell_s", 0.0), "sweep.dwell_s", "> 0"),
    (_set("sweep", "capstan_amplitude_rad", -0.1), "sweep.capstan_amplitude_rad", "> 0"),
    (_set("sweep", "m3_levels_m", []), "sweep.m3_levels_m", "at least 1"),
    (_set("sweep", "m3_levels_m", [0.0, "2 mm"]), "sweep.m3_levels_m[1]", "number"),
    (_set("fit", "min_dwells", 0), "fit.min_dwells", ">= 1"),
    (_set("fit", "max_clock_mismatch_s", -0.1), "fit.max_clock_mismatch_s", ">= 0"),
    (_set("fit", "position_weight_per_mm", 0.0), "fit.position_weight_per_mm", "> 0"),
    (_set("zero", "settle_s", -0.3), "zero.settle_s", "> 0"),
])
def test_a_bad_settings_file_is_refused_naming_file_and_key(
        tmp_path: Path, mutate: Callable[[dict], Any], key: str, phrase: str) -> None:
    doc = _settings_doc()
    mutate(doc)
    path = _write_yaml(tmp_path / "calibration.yaml", doc)
    with pytest.raises(ConfigError) as info:
        load_calibration_settings(path)
    assert info.value.source == str(path)
    assert info.value.key == key
    assert phrase in info.value.problem, info.value.problem


def test_a_partial_settings_overlay_changes_only_the_keys_it_names(tmp_path: Path) -> None:
    """``--settings`` takes a two-key file, as ``--calibration`` takes a partial overlay."""
    path = _write_yaml(tmp_path / "cal.yaml",
                       {"zero": {"tilt_tolerance_rad": 0.002, "max_centring_steps": 20}})
    base = load_calibration_settings()
    s = load_calibration_settings(overlays=[path])
    assert (s.zero.tilt_tolerance_rad, s.zero.max_centring_steps) == (0.002, 20)
    assert s.zero.tilt_tolerance_rad != base.zero.tilt_tolerance_rad
    assert s.sweep == base.sweep and s.fit == base.fit
    assert dataclasses.replace(s.zero, tilt_tolerance_rad=base.zero.tilt_tolerance_rad,
                               max_centring_steps=base.zero.max_centring_steps,
                               source=base.zero.source) == base.zero
    assert s.source == f"{CALIBRATION_YAML} + {path}"


@pytest.mark.parametrize(("overlay", "key", "phrase"), [
    ({"zero": {"tilt_tolerance": 0.002}}, "zero.tilt_tolerance", "not present in the base"),
    ({"homing": {}}, "homing", "not present in the base"),
    (["zero"], "<document>", "must be a mapping"),
])
def test_a_settings_overlay_with_an_unknown_key_is_refused_naming_it(
        tmp_path: Path, overlay: Any, key: str, phrase: str) -> None:
    path = _write_yaml(tmp_path / "cal.yaml", overlay)
    with pytest.raises(ConfigError) as info:
        load_calibration_settings(overlays=[path])
    assert (info.value.source, info.value.key) == (str(path), key)
    assert phrase in info.value.problem, info.value.problem


def test_an_overlaid_value_is_still_validated(tmp_path: Path) -> None:
    path = _write_yaml(tmp_path / "cal.yaml", {"sweep": {"grid_points": 4}})
    with pytest.raises(ConfigError, match="odd") as info:
        load_calibration_settings(overlays=[path])
    assert info.value.key == "sweep.grid_points" and str(path) in info.value.source


def test_fit_reads_a_partial_settings_overlay(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rec = write_recording(tmp_path / "short", synthetic_columns(3))
    out = tmp_path / "cal.yaml"
    settings = _write_yaml(tmp_path / "settings.yaml", {"fit": {"min_dwells": 4}})
    assert main(["calibrate", "fit", str(rec), "--settings", str(settings),
                 "--out", str(out)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "3 dwell(s)" in line and "at least 4" in line, line
    assert not out.exists()


# ---------------------------------------------------------------------- 5. overlays
def test_combine_merges_mappings_and_named_lists_later_winning() -> None:
    a = {"transmission": {"corrections": {"M1": {"gain": 1.1, "zero_offset_rad": 0.01}}},
         "elements": [{"name": "q1", "stiffness_N_per_m": 1.0},
                      {"name": "q2", "stiffness_N_per_m": 2.0}],
         "gravity_m_s2": [0.0, 0.0, -9.81], "tag": "a"}
    b = {"transmission": {"corrections": {"M1": {"gain": 1.2}, "M3": {"zero_offset_m": 1e-4}}},
         "elements": [{"name": "q2", "rest_length_m": 0.03}, {"name": "q9", "damping": 0.1}],
         "gravity_m_s2": [0.0, -9.81, 0.0], "bodies": {"palm": {"mass_kg": 0.2}}}
    a0, b0 = copy.deepcopy(a), copy.deepcopy(b)
    c = combine(a, b)
    assert c == {
        "transmission": {"corrections": {"M1": {"gain": 1.2, "zero_offset_rad": 0.01},
                                         "M3": {"zero_offset_m": 1e-4}}},
        "elements": [{"name": "q1", "stiffness_N_per_m": 1.0},
                     {"name": "q2", "stiffness_N_per_m": 2.0, "rest_length_m": 0.03},
                     {"name": "q9", "damping": 0.1}],
        "gravity_m_s2": [0.0, -9.81, 0.0],  # a plain list is replaced
        "tag": "a",
        "bodies": {"palm": {"mass_kg": 0.2}},
    }
    assert (a, b) == (a0, b0), "combine must not modify its arguments"
    c["elements"][0]["stiffness_N_per_m"] = 99.0
    c["transmission"]["corrections"]["M1"]["gain"] = 99.0
    assert (a, b) == (a0, b0), "the result must not share structure with the arguments"
    assert combine({}, b) == b and combine(a, {}) == a


def _random_overlay(rng: np.random.Generator) -> dict[str, Any]:
    """A calibration-like overlay touching a random part of wrist.yaml."""
    o: dict[str, Any] = {}
    corr = {}
    for m, k in zip(MOTORS, KINDS, strict=True):
        entry = {}
        if rng.random() < 0.5:
            entry["gain"] = float(rng.uniform(0.8, 1.2))
        if rng.random() < 0.5:
            key = "zero_offset_rad" if k == "capstan" else "zero_offset_m"
            entry[key] = float(rng.uniform(-1e-3, 1e-3))
        if entry:
            corr[m] = entry
    if corr:
        o["transmission"] = {"corrections": corr}
    names = [e.name for e in BASE.elements]
    picked = rng.choice(names, size=int(rng.integers(0, 5)), replace=False)
    if len(picked):
        o["elements"] = [{"name": str(n), **({"stiffness_N_per_m": float(rng.uniform(100, 900))}
                                            if rng.random() < 0.7 else {}),
                          **({"rest_length_m": float(rng.uniform(0.02, 0.04))}
                             if rng.random() < 0.5 else {})} for n in picked]
    if rng.random() < 0.5:
        o.setdefault("bodies", {})["palm"] = {"mass_kg": float(rng.uniform(0.1, 0.3))}
    if rng.random() < 0.5:
        o.setdefault("bodies", {}).setdefault("palm", {})["com_m"] = \
            [0.0, float(rng.uniform(-1e-3, 1e-3)), 0.015]
    if rng.random() < 0.5:
        n = str(rng.choice(PALM_TENDON_NODES))
        o["nodes"] = {n: {"position_m": [float(v) for v in rng.uniform(-0.03, 0.03, 3)]}}
    return o


@pytest.mark.parametrize("seed", range(8))
def test_combined_overlays_load_like_the_overlays_in_sequence(tmp_path: Path,
                                                              seed: int) -> None:
    rng = np.random.default_rng(seed)
    overlays = [_random_overlay(rng) for _ in range(3)]
    paths = [_write_yaml(tmp_path / f"o{i}.yaml", o) for i, o in enumerate(overlays)]
    a, b, c = overlays
    combined = combine(combine(a, b), c)
    assert combined == combine(a, combine(b, c)), "combine is associative"
    assert read_overlays(paths) == combined
    one = write_overlay(tmp_path / "combined.yaml", combined, ["combined"])
    assert not changed(load_wrist_config(None, tuple(paths)),
                       load_wrist_config(None, (one,)))


def test_read_overlays_of_nothing_or_an_empty_file_is_empty(tmp_path: Path) -> None:
    empty = tmp_path / "empty.yaml"
    empty.write_text("# nothing calibrated yet\n", encoding="utf-8")
    assert read_overlays([]) == {}
    assert read_overlays([empty]) == {}


def test_a_written_overlay_keeps_its_header_and_loads_back(tmp_path: Path) -> None:
    overlay = {"transmission": {"corrections": {"M2": {"gain": 0.97, "zero_offset_rad": -0.01}}},
               "elements": [{"name": "q5", "stiffness_N_per_m": 812.5}]}
    path = write_overlay(tmp_path / "nested" / "dir" / "cal.yaml", overlay,
                         ["wristctl calibration overlay", "", "residual 0.1 deg"])
    assert path == tmp_path / "nested" / "dir" / "cal.yaml"
    text = path.read_text(encoding="utf-8")
    assert text.startswith("# wristctl calibration overlay\n#\n# residual 0.1 deg\n")
    assert load_yaml(path)[0] == overlay
    assert read_overlays([path]) == overlay
    cfg = load_wrist_config(None, (path,))
    assert set(changed(BASE, cfg)) == {"transmission.gain.M2", "transmission.zero_offset.M2",
                                       "elements.q5.stiffness"}
    assert cfg.transmission.gains["M2"] == 0.97


# -------------------------------------------------------------------- 6. parameters
CATALOGUE = catalogue(BASE, node_offsets=True)
NAMES = [p.name for p in CATALOGUE]


def _load_with(tmp_path: Path, params: list[Parameter], values: list[float]) -> WristConfig:
    path = write_overlay(tmp_path / "params.yaml", overlay_for(params, np.array(values)),
                         ["parameters under test"])
    return load_wrist_config(None, (path,))


def test_the_catalogue_is_well_formed() -> None:
    assert len(set(NAMES)) == len(NAMES)
    plain = [p.name for p in catalogue(BASE)]
    nodes = [f"{n}.{a}" for n in PALM_TENDON_NODES for a in ("x", "y")]
    assert [n for n in NAMES if n not in plain] == nodes
    assert set(plain) == {*(f"{m}.gain" for m in MOTORS), *(f"{m}.zero_offset" for m in MOTORS),
                          "springs.stiffness", "tendons.stiffness", "springs.free_length",
                          "palm.com_x", "palm.com_y", "palm.com_z", "palm.mass"}
    for p in CATALOGUE:
        assert p.lower < p.nominal < p.upper, p.name
        assert p.scale > 0 and p.display > 0, p.name


@pytest.mark.parametrize("name", NAMES)
def test_writing_a_parameters_nominal_value_changes_nothing(tmp_path: Path, name: str) -> None:
    (p,) = select(CATALOGUE, [name])
    assert not changed(BASE, _load_with(tmp_path, [p], [p.nominal]))


def test_writing_every_nominal_value_at_once_changes_nothing(tmp_path: Path) -> None:
    assert not changed(BASE, _load_with(tmp_path, CATALOGUE, [p.nominal for p in CATALOGUE]))


def _expected_change(name: str) -> set[str]:
    head, _, tail = name.partition(".")
    springs = [e.name for e in BASE.elements if e.kind == "spring"]
    if tail == "gain":
        return {f"transmission.gain.{head}"}
    if tail == "zero_offset":
        return {f"transmission.zero_offset.{head}"}
    if name == "springs.stiffness":
        return {f"elements.{e}.stiffness" for e in springs}
    if name == "tendons.stiffness":
        return {f"elements.{e.name}.stiffness" for e in BASE.tendons}
    if name == "springs.free_length":
        return {f"elements.{e}.rest_length" for e in springs}
    if name == "palm.mass":
        return {"bodies.palm.mass"}
    if name.startswith("palm.com_"):
        return {f"bodies.palm.com.{'xyz'.index(name[-1])}"}
    assert head in PALM_TENDON_NODES, name
    return {f"nodes.{head}.{'xy'.index(tail)}"}


@pytest.mark.parametrize("name", NAMES)
def test_writing_a_changed_value_changes_exactly_its_quantity(tmp_path: Path,
                                                              name: str) -> None:
    (p,) = select(CATALOGUE, [name])
    value = p.nominal + 0.5 * p.scale
    assert p.lower <= value <= p.upper
    cfg = _load_with(tmp_path, [p], [value])
    diff = changed(BASE, cfg)
    assert set(diff) == _expected_change(name)
    # Read back from the loaded configuration, the parameter has the value written.
    (again,) = select(catalogue(cfg, node_offsets=True), [name])
    assert again.nominal == pytest.approx(value, rel=1e-12, abs=1e-15)
    if name in ("springs.stiffness", "tendons.stiffness"):
        ratios = {round(new / old, 12) for old, new in diff.values()}
        assert ratios == {round(value / p.nominal, 12)}, "one factor on the whole group"
    if name == "springs.free_length":
        shifts = {round(new - old, 12) for old, new in diff.values()}
        assert shifts == {round(0.5 * p.scale, 12)}, "one shift for the whole group"


def test_a_zero_offset_parameter_moves_the_actuation_zero(tmp_path: Path) -> None:
    (p,) = select(CATALOGUE, ["M3.zero_offset"])
    cfg = _load_with(tmp_path, [p], [7e-4])
    amap, plain = ActuationMap.from_config(cfg), ActuationMap.from_config(BASE)
    np.testing.assert_array_equal(amap.zero, [0.0, 0.0, 7e-4])
    np.testing.assert_array_equal(amap.matrix, plain.matrix)
    np.testing.assert_allclose(amap.rest_lengths_from_motors(amap.zero),
                               [e.rest_length_m for e in BASE.tendons], atol=1e-15)


def test_a_gain_parameter_scales_its_actuation_column(tmp_path: Path) -> None:
    (p,) = select(CATALOGUE, ["M1.gain"])
    amap = ActuationMap.from_config(_load_with(tmp_path, [p], [1.07]))
    plain = ActuationMap.from_config(BASE)
    np.testing.assert_allclose(amap.matrix[:, 0], 1.07 * plain.matrix[:, 0], rtol=1e-15)
    np.testing.assert_array_equal(amap.matrix[:, 1:], plain.matrix[:, 1:])


def test_springs_stiffness_scales_every_spring(tmp_path: Path) -> None:
    (p,) = select(CATALOGUE, ["springs.stiffness"])
    cfg = _load_with(tmp_path, [p], [1.5 * p.nominal])
    for old, new in zip(BASE.elements, cfg.elements, strict=True):
        factor = 1.5 if old.kind == "spring" else 1.0
        assert new.stiffness_N_per_m == pytest.approx(factor * old.stiffness_N_per_m,
                                                      rel=1e-12)


def test_select_keeps_catalogue_order_and_refuses_unknown_names() -> None:
    assert select(CATALOGUE, None) == CATALOGUE
    assert [p.name for p in select(CATALOGUE, ["palm.mass", "M1.gain"])] == [
        "M1.gain", "palm.mass"]
    with pytest.raises(ValueError, match="nonsense") as info:
        select(CATALOGUE, ["M1.gain", "nonsense"])
    message = str(info.value)
    assert all(repr(n) in message for n in NAMES), "the message lists the known names"
    assert "'M1.gain'" not in message.split("known")[0]


# ------------------------------------------------------------------------- 7. CLI
def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_fit_of_a_directory_without_telemetry_is_a_usage_error(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "empty").mkdir()
    out = tmp_path / "cal.yaml"
    for rec in (tmp_path / "empty", tmp_path / "absent"):
        assert main(["calibrate", "fit", str(rec), "--out", str(out)]) == 2
        line = _one_line(capsys.readouterr().err)
        assert str(rec) in line and "no telemetry.csv" in line
    assert not out.exists()


@pytest.mark.parametrize(("n_recordings", "n_mocap"), [(2, 1), (1, 2)])
def test_fit_needs_one_mocap_per_recording(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], n_recordings: int,
        n_mocap: int) -> None:
    cols = synthetic_columns(2)
    recs = [str(write_recording(tmp_path / f"r{i}", cols)) for i in range(n_recordings)]
    mocap = [a for i in range(n_mocap) for a in ("--mocap", str(tmp_path / f"m{i}.csv"))]
    out = tmp_path / "cal.yaml"
    assert main(["calibrate", "fit", *recs, *mocap, "--out", str(out)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"{n_recordings} recording(s), {n_mocap} --mocap" in line
    assert not out.exists()


def test_fit_with_unknown_params_names_the_known_ones(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rec = write_recording(tmp_path / "sweep", synthetic_columns(9))
    out = tmp_path / "cal.yaml"
    rc = main(["calibrate", "fit", str(rec), "--out", str(out), "--params", "M1.gain,nonsense"])
    assert rc == 2
    line = _one_line(capsys.readouterr().err)
    assert "error" in line and "'nonsense'" in line
    assert all(repr(p.name) in line for p in catalogue(BASE))
    assert not out.exists()


def test_fit_with_params_naming_nothing_says_so(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rec = write_recording(tmp_path / "sweep", synthetic_columns(9))
    out = tmp_path / "cal.yaml"
    assert main(["calibrate", "fit", str(rec), "--out", str(out), "--params", " , "]) == 2
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert "--params" in line or "'M1.gain'" in line, line


def test_fit_with_fewer_dwells_than_min_dwells_is_bad_input(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rec = write_recording(tmp_path / "short", synthetic_columns(3))
    out = tmp_path / "cal.yaml"
    assert main(["calibrate", "fit", str(rec), "--out", str(out)]) == 2  # the data, not a fault
    line = _one_line(capsys.readouterr().err)
    min_dwells = load_calibration_settings().fit.min_dwells
    assert "error:" in line
    assert "3 dwell(s)" in line and f"at least {min_dwells}" in line
    assert not out.exists()


def test_sweep_refuses_a_plant_on_a_real_bus(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    record = tmp_path / "sweep"
    rc = main(["calibrate", "sweep", "--interface", "virtual", "--channel", "x",
               "--plant", str(tmp_path / "p.yaml"), "--record", str(record)])
    assert rc == 2
    line = _one_line(capsys.readouterr().err)
    assert "--plant" in line
    assert not record.exists(), "nothing may be recorded"


def test_a_calibration_applies_to_a_wrist_yaml_without_corrections(tmp_path: Path) -> None:
    """Files written before corrections existed take a calibration overlay too."""
    doc = yaml.safe_load(default_config_file("wrist.yaml").read_text())
    del doc["transmission"]["corrections"]
    base = tmp_path / "old_wrist.yaml"
    base.write_text(yaml.safe_dump(doc, sort_keys=False))
    overlay = tmp_path / "cal.yaml"
    overlay.write_text("transmission:\n  corrections:\n    M3: {gain: 0.9, zero_offset_m: 0.001}\n")
    config = load_wrist_config(base, (overlay,))
    assert config.transmission.gains == {"M1": 1.0, "M2": 1.0, "M3": 0.9}
    assert config.transmission.zero_offsets["M3"] == 0.001
