"""Smoke test of the stress tools: a handful of seeded cases through each tool's core.

Checks the structure of each report and that feasible cases converge; no timing.
The full runs (10 000 statics cases and more) are ``python tools/stress_*.py``.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from tests.tool_modules import load_tool


def test_statics_stress_cases_are_deterministic_and_classified() -> None:
    st = load_tool("stress_statics")
    a = st.draw_case(7, 3)
    b = st.draw_case(7, 3)
    assert a == b
    assert st.draw_case(7, 4) != a
    records = st.run_cases(7, list(range(12)), jobs=1)
    assert [r["index"] for r in records] == list(range(12))
    for r in records:
        assert r["class"] in ("feasible", "solvable_outside_limits", "infeasible")
        if r["class"] != "infeasible":
            assert r["cold_converged"], r
            assert r["cold_residual_ok"], r
        else:
            assert r["error_path"] in ("EquilibriumError", "stable=False"), r
        assert r["failure"] is None, r
    rep = st.summarise(records)
    for key in ("cases", "classes", "convergence_rate_feasible", "worst_residual_force_N",
                "iteration_histogram", "failures", "infeasible_error_paths"):
        assert key in rep
    assert rep["cases"] == 12
    assert sum(rep["iteration_histogram"].values()) == rep["converged_total"]
    assert rep["failures"] == []


@pytest.mark.parametrize("index", [56, 145])
def test_statics_stress_cases_that_used_to_fail(index: int) -> None:
    """Seed 1 cases 56 (tendons at 7.9e6 N/m, cold start crawled past 60 iterations) and
    145 (external torque, Newton converged only linearly) now converge."""
    st = load_tool("stress_statics")
    r = st.run_case(1, index)
    assert r["class"] != "infeasible"
    assert r["cold_converged"] and r["cold_residual_ok"]
    assert r["failure"] is None


def test_kinematics_stress_structure(tmp_path: Path) -> None:
    """Three targets near an assumed edge through every method (a 3 × 3 × 3 table)."""
    import numpy as np

    from wristctl.kinematics import InverseKinematics, TableResolution, load_motor_limits
    from wristctl.statics import WristModel

    sk = load_tool("stress_kinematics")
    ik = InverseKinematics(WristModel.from_config(), motor_limits=load_motor_limits(),
                           table_resolution=TableResolution(3, 3), cache_directory=tmp_path,
                           table_tilt_limit_rad=0.45,
                           progress=False)
    az = np.linspace(0.0, 2.0 * np.pi, 4, endpoint=False)
    edge = np.full(4, 0.39)  # about the measured edge (22-25 deg); no bisection here
    rows = []
    for i in range(3):
        t = sk.draw_target(ik, az, edge, 5, i)
        assert t == sk.draw_target(ik, az, edge, 5, i)
        t["results"] = [sk.solve_target(ik, t, m) for m in sk.METHODS]
        rows.append(t)
    rep = sk.summarise(rows)
    assert rep["targets"] == 3
    assert set(rep["methods"]) == set(sk.METHODS)
    for t in rows:
        for r in t["results"]:
            assert not r["outcome"].startswith("unexpected"), r
        exact = next(r for r in t["results"] if r["method"] == "exact")
        if t["reachable"]:
            assert exact["outcome"] == "success", (t, exact)


def test_codec_stress_structure() -> None:
    sc = load_tool("stress_codecs")
    rep = sc.run(seed=3, cases=40, pose_states=3)
    assert rep["failures"] == []
    assert len(rep["odrive_position"]) == 8
    assert all(r["max_error_ulp"] <= 0.5 for r in rep["odrive_position"])
    assert rep["odrive_feedforward"]["max_error_in_lsb"] <= 0.5 + 1e-9
    assert {r["model"] for r in rep["mit_fields"]} == {"AK80-9", "AK60-6", "DM4310"}
    schemes = rep["palm_pose"]["schemes"]
    assert rep["palm_pose"]["states"] == 3
    assert schemes["odrive float32"]["tilt_error_max_deg"] < 1e-3
