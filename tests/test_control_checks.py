"""The controller's feedback check: a tick without new frames judges as one that
refilled and re-checked the feedback."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wristctl.control.checks import LimitCheck, SafetyFault, all_finite
from wristctl.control.plan import SafetyLimits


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


finite_or_not = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                          st.sampled_from([1.7e308, -1.7e308, math.inf, -math.inf, math.nan]))


@settings(max_examples=500, deadline=None)
@given(st.lists(finite_or_not, max_size=4), st.lists(finite_or_not, max_size=4))
def test_all_finite_is_every_value_finite(a, b) -> None:
    """The checks' one-sum finiteness test answers as a value-by-value test, also for
    finite values whose sum overflows and for opposite infinities."""
    assert all_finite(a, b) == all(map(math.isfinite, a + b))


def test_a_setpoint_with_a_nan_or_an_infinity_is_refused_as_non_finite() -> None:
    """LimitCheck refuses a non-finite setpoint or velocity before any range or statics
    check, naming it; finite values far outside the range overflow the sum and are
    refused for the range."""
    ranges = np.array([[-1.0, 1.0]] * 3)
    safety = SafetyLimits(tension_min_N=1.0, tension_max_N=50.0, min_length_m=0.01,
                          capstan_radius_m=0.01)
    check = LimitCheck(("M1", "M2", "M3"), ranges, predictor=None, safety=safety)
    with pytest.raises(SafetyFault, match=r"non-finite setpoint \[0.0, nan, 0.0\]"):
        check.check([0.0, math.nan, 0.0], [0.0] * 3, np.zeros(3))
    with pytest.raises(SafetyFault, match="non-finite setpoint"):
        check.check([0.0] * 3, [math.inf, -math.inf, 0.0], np.zeros(3))
    with pytest.raises(SafetyFault, match=r"M1 setpoint 1.7e\+308 outside \[-1, 1\]"):
        check.check([1.7e308, 1.7e308, 0.0], [0.0] * 3, np.zeros(3))
