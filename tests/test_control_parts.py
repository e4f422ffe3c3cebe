"""Controller parts: the statics predictor, the plan check, the recorder."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import can
import numpy as np
import pytest

from wristctl.control.plan import SafetyLimits, build_segments, check_plan, cone_reference
from wristctl.control.predictor import StaticsPredictor
from wristctl.control.recorder import COLUMN, TELEMETRY_COLUMNS, Recorder, RecordingBus
from wristctl.control.settings import load_controller_settings
from wristctl.errors import ConfigError, UnreachableTarget
from wristctl.kinematics import ActuationMap
from wristctl.scenes import load_scene
from wristctl.statics import WristModel
from wristctl.statics.rotations import angle_between


@pytest.fixture(scope="module")
def model() -> WristModel:
    return WristModel.from_config()


@pytest.fixture(scope="module")
def amap(model) -> ActuationMap:
    return ActuationMap.from_config(model.config)


def test_predictor_matches_exact_statics_within_its_radius(model, amap) -> None:
    pred = StaticsPredictor(model, amap, radius_m=3e-4)
    rng = np.random.default_rng(3)
    # Centres in the smooth part of the workspace of the default mechanism (no body
    # contact within 2 mm there: see test_kinematics' validity box); across a contact's
    # closing the statics has a kink and no second-order prediction holds.
    centres = rng.uniform([-0.5, -0.5, -0.003], [0.5, 0.5, 0.003], size=(15, 3))
    pred.prime(centres)
    for c in centres:
        m = c + rng.uniform(-1, 1, 3) * [0.02, 0.02, 1e-4]  # within 0.3 mm of rest length
        T, L = pred.predict(m)
        exact = model.equilibrium(amap.rest_lengths_from_motors(m))
        assert np.max(np.abs(T - exact.tendon_tensions)) < 2e-3  # N, second order
        # m, second order: the identified tendons (541 N/m) follow their rest lengths,
        # so 0.3 mm off the linearisation costs up to 0.16 um (120 samples); stiff tendons
        # (20 kN/m) hold 1e-7.  The remaining-length rule is 3 mm.
        assert np.max(np.abs(L - exact.tendon_lengths)) < 3e-7
        p, q = pred.palm_pose(m)
        assert np.linalg.norm(p - exact.palm_position) < 1e-6  # m, second order
        assert np.degrees(angle_between(q, exact.palm_quaternion)) < 2e-3


def test_predictor_solves_only_outside_its_radius(model, amap) -> None:
    pred = StaticsPredictor(model, amap, radius_m=3e-4)
    pred.predict([0.0, 0.0, 0.0])
    assert pred.solves == 1
    pred.predict([0.01, 0.0, 0.0])  # 0.1 mm of tendon: answered from the same point
    assert pred.solves == 1
    pred.predict([0.1, 0.0, 0.0])  # 1 mm: a new linearisation
    assert pred.solves == 2
    pred.predict([0.0, 0.0, 0.0])
    assert pred.solves == 2 and pred.points == 2


def test_cone_reference_is_the_papers_eq9_through_the_capstans(model, amap) -> None:
    scene = load_scene("cone")
    pat = scene.pattern
    r = model.config.transmission.capstan_radius_m
    w = 2 * np.pi / pat.period_s
    for t in np.linspace(0, pat.period_s, 7):
        p, v = cone_reference(pat, r, t)
        u = amap.rest_lengths_from_motors(p)
        qn, A = 0.030, pat.amplitude_m
        expected = [qn + A * np.sin(w * t + 2 * np.pi * i / 4) for i in (1, 2, 3, 4)]
        assert np.allclose(u, expected, atol=1e-12)
        h = 1e-6
        fd = (cone_reference(pat, r, t + h)[0] - cone_reference(pat, r, t - h)[0]) / (2 * h)
        assert np.allclose(v, fd, atol=1e-6)


def test_plan_check_rejects_a_tension_limit_before_motion(model, amap) -> None:
    scene = load_scene("stiffen")
    s = load_controller_settings()
    segs = build_segments(scene)
    pred = StaticsPredictor(model, amap, s.tension_model_radius_m)
    ranges = np.array([[-1.75, 1.75], [-1.75, 1.75], [-0.006, 0.012]])
    check = check_plan(segs, scene, np.zeros(3), s.motor_limits, s.motor_limits,
                       s.synchronization, lambda x: x, pred, ranges,
                       SafetyLimits(0.2, 60.0, 0.003, 0.010))
    assert check.max_tension_N > check.min_tension_N > 0.2
    assert check.duration_s > sum(w.dwell_s for w in scene.waypoints)
    with pytest.raises(UnreachableTarget, match="tendon tension") as info:
        check_plan(segs, scene, np.zeros(3), s.motor_limits, s.motor_limits,
                   s.synchronization, lambda x: x, pred, ranges,
                   SafetyLimits(0.2, 5.0, 0.003, 0.010))
    assert info.value.constraint == "tendon tension"
    with pytest.raises(UnreachableTarget, match="motor range M3"):
        check_plan(segs, scene, np.zeros(3), s.motor_limits, s.motor_limits,
                   s.synchronization, lambda x: x, pred,
                   np.array([[-1, 1], [-1, 1], [-0.006, 0.005]]),
                   SafetyLimits(0.2, 60.0, 0.003, 0.010))


def test_controller_settings_errors_name_the_key(tmp_path) -> None:
    bad = tmp_path / "controller.yaml"
    good = load_controller_settings().source
    text = Path(good).read_text().replace("rate_hz: 500.0", "rate_hz: -5.0")
    bad.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_controller_settings(bad)
    assert info.value.key == "loop.rate_hz"
    assert "must be > 0" in info.value.problem


def test_recorder_keeps_every_row_and_frame_through_close(tmp_path) -> None:
    rec = Recorder(tmp_path, flush_rows=7, state_names=("IDLE", "RUNNING"))
    with can.Bus(interface="virtual", channel="rec-test", receive_own_messages=False) as a, \
            can.Bus(interface="virtual", channel="rec-test") as b:
        t = [0.0]
        bus = RecordingBus(a, rec.can_logger, clock=lambda: t[0])
        for i in range(23):
            t[0] = i * 0.01
            row = rec.row()
            row[COLUMN["t_s"]] = t[0]
            row[COLUMN["state"]] = i % 2
            rec.commit()
            bus.send(can.Message(arbitration_id=0x20 + i % 3, data=[i], is_extended_id=False))
            b.send(can.Message(arbitration_id=0x29, data=[i, 1], is_extended_id=False))
            assert bus.recv(timeout=0.5) is not None
        bus.shutdown()
    rec.write_summary({"ticks": 23, "nan": float("nan")})
    rec.close()
    rec.close()  # idempotent
    with (tmp_path / "telemetry.csv").open() as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == TELEMETRY_COLUMNS
    assert len(rows) == 24 and rows[2][1] == "RUNNING"
    frames = list(can.LogReader(str(tmp_path / "can.asc")))
    assert len(frames) == 46
    assert sum(1 for m in frames if m.is_rx) == 23
    assert json.loads((tmp_path / "summary.json").read_text()) == {"ticks": 23, "nan": None}


def test_a_simulated_run_sees_a_failed_write_at_a_fixed_row(tmp_path, monkeypatch) -> None:
    """With a simulated clock the tick waits, at each wake-up, for the block before: a
    full disk under the first block stops the run by row 2 x flush_rows, however late
    the writer thread runs (it is held here until the tick waits for it)."""
    import errno
    import os
    import threading

    real_write = os.write
    tick_waits = threading.Event()
    header = []

    def write(fd: int, data) -> int:
        if not os.readlink(f"/proc/self/fd/{fd}").endswith("telemetry.csv"):
            return real_write(fd, data)
        if header:  # the header went through; the first block does not
            assert tick_waits.wait(10.0)  # the writer is late: the tick is already waiting
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        header.append(fd)
        return real_write(fd, data)

    if not Path("/proc/self/fd").is_dir():
        pytest.skip("needs /proc to tell the files apart")
    monkeypatch.setattr(os, "write", write)
    rec = Recorder(tmp_path, flush_rows=8, state_names=("IDLE",))
    rec.lossless = True
    real_wait = rec._room.wait

    def waiting(timeout: float) -> bool:
        tick_waits.set()
        return real_wait(timeout)

    monkeypatch.setattr(rec._room, "wait", waiting)
    seen_at = None
    for i in range(64):
        rec.put(np.zeros(len(TELEMETRY_COLUMNS)))
        rec.commit()
        if rec.error is not None:
            seen_at = i + 1
            break
    rec.close()
    assert seen_at == 16 and "telemetry.csv" in rec.error
    assert rec.report()["rows_written"] == 0


def _telemetry_without_compute(directory: Path) -> list[dict[str, str]]:
    with (directory / "telemetry.csv").open(newline="") as f:
        return [{k: v for k, v in r.items() if k != "tick_compute_s"}
                for r in csv.DictReader(f)]


@pytest.mark.parametrize("fault", [None, "silence", "error"])
def test_feedback_without_new_frames_is_checked_as_when_refilled(tmp_path, monkeypatch,
                                                                   fault) -> None:
    """A tick with no frame since the last checked one reuses the checked feedback and
    only re-judges staleness: the run records the same telemetry and faults (at the
    same tick) as a run that refills and re-checks the feedback every tick."""
    import itertools

    from wristctl.canbus.driver import MotorDriver
    from wristctl.control.session import open_scene, prepare

    p = prepare("square")

    def run(folder: Path) -> dict:
        with open_scene("square", prepared=p, record_dir=folder) as r:
            c, w = r.controller, r.rig.wrist
            if fault == "silence":
                c.clock.call_at(c.clock.now() + 3.0, lambda: w.silence("M2"))
            elif fault == "error":
                c.clock.call_at(c.clock.now() + 3.0, lambda: w.raise_error("M1"))
            return r.run(handle_signals=False)

    skipping = run(tmp_path / "skipping")
    counter = itertools.count()
    monkeypatch.setattr(MotorDriver, "frames_handled", property(lambda self: next(counter)))
    refilled = run(tmp_path / "refilled")
    assert skipping["faults"] == refilled["faults"]
    assert skipping["ticks"] == refilled["ticks"]
    assert (_telemetry_without_compute(tmp_path / "skipping")
            == _telemetry_without_compute(tmp_path / "refilled"))
    if fault is not None:
        assert skipping["final_state"] == "FAULT"
