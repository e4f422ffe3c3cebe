"""Long run of the conical motion: no drift, no NaN, no memory growth.

The fast test runs 20 s of simulated time at 1 kHz; the hour (``-m slow``, and
``tools/long_run.py``) runs the same function.
"""

from __future__ import annotations

import pytest

from wristctl.testing.longrun import long_cone


def _check(r: dict, growth_mb: float) -> None:
    assert r["faults"] == [] and r["final_state"] == "READY"
    assert r["finite"]
    assert r["final_pose_error_deg"] <= 0.01
    assert r["rss_growth_mb"] <= growth_mb
    assert r["ticks"] >= 0.99 * r["simulated_s"] * r["rate_hz"]


def test_twenty_seconds_of_cone_at_1khz_end_at_neutral() -> None:
    r = long_cone(20.0, rate_hz=1000.0, warmup_s=5.0)
    _check(r, growth_mb=10.0)
    assert abs(r["final_setpoint"][0]) < 1e-9 and abs(r["final_setpoint"][1]) < 1e-9


@pytest.mark.slow
def test_one_hour_of_cone_at_1khz() -> None:
    _check(long_cone(3600.0, rate_hz=1000.0), growth_mb=10.0)
