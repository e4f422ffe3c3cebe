"""The controller's feedback check: a tick without new frames judges as one that
refilled and re-checked the feedback."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest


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
    from wristctl.session import open_scene, prepare

    def run(folder: Path) -> dict:
        # A scene prepared for each run: the first-order caches it holds (the
        # predictor's and the path inverse's points and their last-served point) grow
        # and move during a run, and the next run would start from where this one ended.
        with open_scene("square", prepared=prepare("square"), record_dir=folder) as r:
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
