"""Smoke test of the tools in ``tools/``: each run once, in-process, with its smallest
arguments, writing its JSON into ``tmp_path``; the JSON's structure is checked (keys,
finite numbers, row counts), never a timing.

Covered elsewhere: the stress tools (``tests/test_tools_stress.py``).  ``bench_hil``
runs in real time, across processes: its smoke test is marked ``hil``.  No
``--baseline`` runs (no git worktrees in the suite).  The tools that cannot be made
cheap are marked ``slow``.
"""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path
from typing import Any

import pytest
from tests.tool_modules import load_tool

ROOT = Path(__file__).resolve().parents[1]

#: A motor-space scene of about 1.3 s simulated: one stiffening step.
TINY_MOTOR = """\
name: tiny-motor
description: smoke test of the tools, one stiffening step
space: motor
moves: [M3]
stiffness_changes: true
waypoints:
  - {m1_deg: 0.0, m2_deg: 0.0, m3_mm: 0.0, dwell_s: 0.2}
  - {m3_mm: 1.0, dwell_s: 0.2}
"""
#: A task-space scene of about 4 s simulated, under way at 2 s (the fault campaign's
#: injection time): one tilt and back.
TINY_TASK = """\
name: tiny-task
description: smoke test of the tools, one tilt and back
space: task
moves: [M1, M2, M3]
stiffness_changes: false
ik_method: path
tilt_fraction_of_limit: 0.5
waypoints:
  - {tilt_deg: [0.0, 0.0], stiffness_N_per_m: 250.0, dwell_s: 0.5}
  - {limit_azimuth_deg: 45.0, dwell_s: 0.5}
  - {tilt_deg: [0.0, 0.0], dwell_s: 0.2}
"""




def _finite(obj: Any, where: str = "$") -> None:
    """Every number in ``obj`` (nested dicts and lists) is finite."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            _finite(v, f"{where}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            _finite(v, f"{where}[{i}]")
    elif isinstance(obj, float):
        assert math.isfinite(obj), f"{where} is {obj}"


def _load(path: Path) -> Any:
    doc = json.loads(path.read_text(encoding="utf-8"))
    _finite(doc)
    return doc


@pytest.fixture(scope="module")
def scenes(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    d = tmp_path_factory.mktemp("scenes")
    (d / "tiny-motor.yaml").write_text(TINY_MOTOR, encoding="utf-8")
    (d / "tiny-task.yaml").write_text(TINY_TASK, encoding="utf-8")
    return {"motor": str(d / "tiny-motor.yaml"), "task": str(d / "tiny-task.yaml")}


# ----------------------------------------------------------------- simulator and loop
def test_bench_sim(tmp_path: Path, scenes: dict[str, str]) -> None:
    bs = load_tool("bench_sim")
    out = tmp_path / "sim.json"
    assert bs.main(["--scene", scenes["motor"], "--repeat", "1", "--seconds", "0.2",
                    "--rate", "200", "--substep-calls", "50", "--e2e-runs", "1",
                    "--out", str(out)]) == 0
    doc = _load(out)
    assert doc["baseline"] is None
    assert list(doc["trees"]) == ["tree"]
    assert Path(doc["trees"]["tree"]) == ROOT / "src" / "wristctl"  # this tree was measured
    p1 = doc["run_scene"]
    m = p1["median"]["tree"]
    assert m["sim_s"] > 0 and m["wall_s"] > 0 and m["cpu_us_per_sim_ms"] > 0
    assert len(p1["runs"]["tree"]) == 1 and p1["paired"] == {}  # no baseline, no pairs
    split = p1["split_us_per_ms"]["tree"]
    parts = sum(split[p] for p in bs.PARTS)
    assert parts == pytest.approx(split["total"], rel=1e-9)
    assert split["sim total"] == pytest.approx(sum(split[p] for p in bs.SIM_PARTS), rel=1e-9)
    for p in ("drives", "bus", "plant", "controller"):
        assert split[p] > 0, p
    rows = doc["scripted"]
    assert [(r["bus"], r["tree"]) for r in rows] == [(b, "tree") for b in bs.BUSES]
    for r in rows:
        assert "error" not in r, r
        assert r["frames"] > 0 and r["host_received"] > 0 and r["solves"] >= 1
    assert 0 < rows[-1]["bus_load"] < 1
    e2e = doc["end_to_end"]["median"]["tree"]
    assert e2e["runs"] == 1 and e2e["sim_s"] == pytest.approx(m["sim_s"], abs=0.01)
    assert e2e["wall_s"] > 0 and e2e["cpu_s"] > 0 and e2e["backend"] in ("numba", "numpy")
    assert set(doc["three_axis_substep_us"]) >= {"scalar_us", "numpy_us"}


def test_bench_sim_pairs_each_run_with_the_baseline_run_beside_it() -> None:
    """The ratio of each interleaved pair, not of sorted runs: a drift the two runs of
    a pair share cancels in its ratio."""
    bs = load_tool("bench_sim")
    tree = [{"cpu_s": c} for c in (1.0, 2.0, 0.9, 1.8, 1.1)]  # the machine drifts
    base = [{"cpu_s": c} for c in (2.0, 4.0, 1.5, 3.6, 2.2)]  # by a factor of two
    pr = bs.paired_ratios(tree, base)
    assert pr["pairs"] == 5 and pr["ratios"] == sorted(pr["ratios"])
    assert pr["median"] == pytest.approx(0.5) and pr["max"] == pytest.approx(0.6)
    assert pr["min"] == pytest.approx(0.5) and pr["q1"] == pytest.approx(0.5)
    one = bs.paired_ratios(tree[:1], base[:1])
    assert one["q1"] == one["median"] == one["q3"] == pytest.approx(0.5)


def test_bench_sim_split_charges_shared_code_to_its_callers() -> None:
    """A pstats table by hand: a numpy function's own time goes to the parts of its
    callers in proportion to the time each edge carried; a wristctl function's to the
    part its file belongs to; a function nobody in wristctl called to "other"."""
    bs = load_tool("bench_sim")
    plant = ("/x/src/wristctl/sim/plant.py", 1, "update")
    ctl = ("/x/src/wristctl/control/controller.py", 1, "_tick")
    solver = ("/x/src/wristctl/statics/solver.py", 1, "solve")
    numpy_dot = ("~", 0, "<built-in method numpy.dot>")
    top = ("~", 0, "<built-in method builtins.exec>")
    stats = {
        plant: (1, 1, 2.0, 9.0, {}),
        ctl: (1, 1, 3.0, 9.0, {}),
        solver: (2, 2, 4.0, 6.0, {plant: (1, 1, 1.0, 1.5), ctl: (1, 1, 3.0, 4.5)}),
        numpy_dot: (5, 5, 8.0, 8.0, {solver: (4, 4, 6.0, 6.0), ctl: (1, 1, 2.0, 2.0)}),
        top: (1, 1, 0.5, 20.0, {}),
    }
    parts = bs.split_profile(stats)
    # solver: 1/4 plant, 3/4 controller; numpy: 6/8 via the solver, 2/8 the controller.
    assert parts["plant"] == pytest.approx(2.0 + 4.0 * 0.25 + 8.0 * 0.75 * 0.25)
    assert parts["controller"] == pytest.approx(3.0 + 4.0 * 0.75 + 8.0 * (0.75 * 0.75 + 0.25))
    assert parts["other"] == pytest.approx(0.5)
    assert sum(parts.values()) == pytest.approx(2.0 + 3.0 + 4.0 + 8.0 + 0.5)


def test_bench_loop(tmp_path: Path, scenes: dict[str, str]) -> None:
    """Every part, the real-time one included (its numbers depend on the machine: only
    their presence is checked)."""
    bl = load_tool("bench_loop")
    out = tmp_path / "loop.json"
    assert bl.main(["--no-baseline", "--repeat", "1", "--scenes", scenes["motor"],
                    "--skipping-scenes", scenes["motor"], "--realtime-scene", scenes["motor"],
                    "--out", str(out)]) == 0
    doc = _load(out)
    assert doc["baseline"] is None
    (row,) = doc["scenes"]
    assert row["sim_s"] > 0 and row["scene"] == scenes["motor"]
    assert set(row["tick_compute_s"]) == {"p50", "p99", "max"}
    assert set(row["stages_p50_s"]) <= set(bl.STAGES) and "send" in row["stages_p50_s"]
    inst = row["instrumented"]
    assert "skipped" not in inst, inst
    assert inst["cpu_p50_s"] > 0 and inst["loopback_mean_s"] > 0
    (skip,) = doc["skipping"]
    assert skip["statics_solves_off"] > skip["statics_solves_on"]
    assert [r["rate_hz"] for r in doc["realtime"]][1] == 1000.0
    for r in doc["realtime"]:
        assert r["ticks"] > 0 and set(r["lateness_s"]) >= {"p50", "p99", "max"}


def test_bench_loop_solve_every_tick_matches_the_predictor(scenes: dict[str, str]) -> None:
    """The skipping-off predictor answers the controller's query as the predictor does,
    to first order: at a linearisation point the two agree closely."""
    import numpy as np

    from wristctl.session import prepare

    bl = load_tool("bench_loop")
    p = prepare(scenes["motor"], table_progress=False)
    exact = bl.SolveEveryTick(p.model, p.actuation, p.predictor.gravity)
    motors = np.zeros(3)
    t_min, t_max, l_min, pos, q = exact.check_values(motors)
    a_min, a_max, al_min, apos, aq = p.predictor.check_values(motors)
    assert exact.solves == 1
    assert t_min == pytest.approx(a_min, rel=1e-6) and t_max == pytest.approx(a_max, rel=1e-6)
    assert l_min == pytest.approx(al_min, abs=1e-9)
    assert np.allclose(pos, apos, atol=1e-9) and np.allclose(q, aq, atol=1e-9)


def test_tick_trace(tmp_path: Path, scenes: dict[str, str]) -> None:
    tt = load_tool("tick_trace")
    out = tmp_path / "trace.json"
    assert tt.main([scenes["motor"], "--record", "--out", str(out)]) == 0
    (row,) = _load(out).values()
    assert row["ticks"] > 0 and 0 < row["cpu_p50_us"] <= row["cpu_p99_us"] <= row["cpu_max_us"]
    assert set(row["stage_median_us"]) == set(tt.STAGES)
    assert row["stage_median_us"]["ik"] == {"slow": None, "rest": None}  # a motor scene
    assert sum(v["ticks"] for v in row["cpu_by_frames_us"].values()) == row["ticks"]
    assert row["loop"]["faults"] == []


def test_bench_slcan(tmp_path: Path) -> None:
    bs = load_tool("bench_slcan")
    out = tmp_path / "slcan.json"
    assert bs.main(["--bursts", "5", "--burst", "3", "--repeat", "2", "--out", str(out)]) == 0
    doc = _load(out)
    assert list(doc["peers"]) == list(bs.PEERS)
    for peer in doc["peers"].values():
        assert peer["frames"] == 5 * 3 * 2 and peer["wrong_or_missing"] == 0
        assert len(peer["rounds_us_per_frame"]) == 2 and peer["median_us_per_frame"] > 0
    assert doc["ratio"] > 0


@pytest.mark.hil
def test_bench_hil(tmp_path: Path, scenes: dict[str, str]) -> None:
    """In process and behind the emulated slcan adapter, at one rate (the numbers depend
    on the machine: only the rows and their counts are checked)."""
    bh = load_tool("bench_hil")
    out = tmp_path / "hil.json"
    assert bh.main(["--scene", scenes["motor"], "--rates", "200", "--setups", "baseline",
                    "slcan", "--no-fifo", "--out", str(out)]) == 0
    rows = _load(out)["rows"]
    assert [r["setup"] for r in rows] == ["in process (baseline)", "slcan (pty)"]
    for r in rows:
        assert r["rate_hz"] == 200 and r["ticks"] > 0 and r["faults"] == [], r
        assert r["tracking_max_at_dwell_deg"] is not None


def test_fault_campaign(tmp_path: Path, scenes: dict[str, str]) -> None:
    fc = load_tool("fault_campaign")
    out = tmp_path / "faults.json"
    # Every case runs on its own in tests/test_testing_campaign.py (the process cases,
    # children of their own, there too): the tool's table and verdicts on two, a run
    # that completes and a fault whose CAN log cannot show every drive disarmed.
    picked = ["feedback drop 1 %", "drive silent"]
    assert fc.main(["--scene", scenes["task"], "--out", str(out), "--in-process-only",
                    "--case", picked[0], "--case", picked[1]]) == 0
    doc = _load(out)
    assert [r["case"] for r in doc["results"]] == picked
    for r in doc["results"]:
        assert r["faulted"] == r["expect_fault"] and r["recording_complete"], r
        assert r["can_log_ok"] or r["case"] in fc.EXPECTED_UNSAFE_LOG, r["can_log"]


def test_long_run(tmp_path: Path) -> None:
    lr = load_tool("long_run")
    out = tmp_path / "long.json"
    assert lr.main(["--hours", "0.0005", "--out", str(out)]) == 0
    doc = _load(out)
    assert doc["simulated_s"] > 0 and doc["ticks"] > 0 and doc["finite"] is True
    assert {"final_pose_error_deg", "rss_growth_mb", "wall_s"} <= set(doc)


# ----------------------------------------------------------------- start-up
def test_bench_cli(tmp_path: Path) -> None:
    bc = load_tool("bench_cli")
    out = tmp_path / "cli.json"
    assert bc.main(["--repeat", "1", "--out", str(out)]) == 0
    doc = _load(out)
    assert doc["baseline"] is None and doc["repeat"] == 1
    assert [r["command"] for r in doc["rows"]] == [" ".join(c) for c in bc.COMMANDS]
    for r in doc["rows"]:
        assert r["tree_median_ms"] > 0 and r["numpy_median_ms"] > 0 and r["tree_over_numpy"] > 0


@pytest.mark.slow
def test_bench_compile(tmp_path: Path) -> None:
    """Slow by design: the tool's first row is a cold numba compile (15-30 s here)."""
    bc = load_tool("bench_compile")
    out = tmp_path / "compile.json"
    assert bc.main(["--cached-runs", "1", "--out", str(out)]) == 0
    doc = _load(out)
    assert [r["run"] for r in doc["rows"]] == ["cold (empty cache)", "cached 1", "numpy path 1"]
    assert [r["backend"] for r in doc["rows"]] == ["numba", "numba", "numpy"]


def test_bench_first_run_dry(tmp_path: Path) -> None:
    """The table's rows without running (a real run compiles the kernel cold, minutes)."""
    bf = load_tool("bench_first_run")
    out = tmp_path / "first_run.json"
    assert bf.main(["--dry", "--opt-levels", "1", "--out", str(out)]) == 0
    doc = _load(out)
    assert doc["dry"] and doc["runs_per_option"] == 3
    assert [r["option"] for r in doc["rows"]] == [
        "cached (baseline)", "compile in the foreground, NUMBA_OPT=3 (default)",
        "compile in the foreground, NUMBA_OPT=1", "numpy reference, no compile",
        "background compile, numpy meanwhile (default)"]
    assert len(doc["table"]) == 2 + len(doc["rows"])
    assert all(line.count("|") == 9 for line in doc["table"])


def test_bench_first_run_ratios_and_cache_census(tmp_path: Path) -> None:
    bf = load_tool("bench_first_run")
    rows = [{"option": "cached", "backends": ["numba"], "median_wall_s": 2.0,
             "median_cpu_s": 4.0},
            {"option": "cold", "backends": ["numpy"], "median_wall_s": 5.0,
             "median_cpu_s": 6.0, "median_worker_cpu_s": 20.0, "solve_us": 21.5}]
    assert bf.table(rows)[3] == "| cold | numpy | 5.00 | 6.00 | 2.50 | 1.50 | 20.0 | 21.5 |"
    folder = tmp_path / "statics_0"
    folder.mkdir()
    for name in ("kernel.solve-805.py311.nbi", "kernel.solve-805.py311.1.nbc",
                 "kernel.solve-805.py311.2.nbc", "kernel._dot-102.py311.nbi",
                 "kernel._dot-102.py311.1.nbc", "wristctl-compile.log"):
        (folder / name).write_text("", encoding="utf-8")
    assert bf.compiled_entries(tmp_path) == {"kernel._dot": 1, "kernel.solve": 2}
    row = {"runs": [{"wall_s": 3.0, "cpu_s": 2.0, "backend": "numpy", "worker_cpu_s": None},
                    {"wall_s": 1.0, "cpu_s": 4.0, "backend": "numpy", "worker_cpu_s": 9.0},
                    {"wall_s": 2.0, "cpu_s": 3.0, "backend": "numba"}]}
    bf.summarise(row)
    assert (row["median_wall_s"], row["median_cpu_s"]) == (2.0, 3.0)
    assert row["median_worker_cpu_s"] == 9.0 and row["backends"] == ["numba", "numpy"]


def test_bench_tools_refuse_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    """Usage errors exit 2 with a message naming the option."""
    cases = [("bench_sim", ["--repeat", "0"], "--repeat"),
             ("bench_sim", ["--baseline", "no-such-rev-h28"], "no-such-rev-h28"),
             ("bench_loop", ["--repeat", "0"], "--repeat"),
             ("bench_table", ["--resolution", "33"], "--resolution"),
             ("bench_calibration", ["--cases", "9"], "--cases"),
             ("bench_compile", ["--cached-runs", "-1"], "--cached-runs"),
             ("bench_first_run", ["--opt-levels", "3"], "--opt-levels"),
             ("bench_first_run", ["--runs", "0"], "--runs")]
    for name, argv, word in cases:
        with pytest.raises(SystemExit) as e:
            load_tool(name).main(argv)
        assert e.value.code == 2, (name, argv)
        assert word in capsys.readouterr().err, (name, argv)


# ----------------------------------------------------------------- statics and kinematics
def test_bench_statics(tmp_path: Path) -> None:
    bs = load_tool("bench_statics")
    out = tmp_path / "statics.json"
    assert bs.main(["--repeat", "3", "--numpy-repeat", "1", "--scipy-repeat", "1",
                    "--mujoco-repeat", "1", "--out", str(out)]) == 0
    doc = _load(out)
    assert [r["case"] for r in doc["rows"]] == ["neutral", "tilted", "diagonal", "stiff",
                                                "near_3mm_limit", "horizontal_gravity"]
    for r in doc["rows"]:
        assert r["kernel_warm_median_ms"] > 0 and r["residual_force_N"] <= 1e-9
        assert r["scipy_cold_median_ms"] > 0
    if importlib.util.find_spec("mujoco") is not None:
        assert all("mujoco_warm_median_ms" in r for r in doc["rows"])


def test_bench_kinematics(tmp_path: Path) -> None:
    bk = load_tool("bench_kinematics")
    prefix = tmp_path / "kin"
    assert bk.main(["--targets", "5", "--resolutions", "5x4", "--cache-dir",
                    str(tmp_path / "cache"), "--out", str(prefix)]) == 0
    doc = _load(prefix.with_suffix(".json"))
    assert prefix.with_suffix(".png").stat().st_size > 0
    assert doc["targets"] == 5
    methods = {r["method"] for r in doc["rows"]}
    assert {"exact", "table"} <= methods
    for r in doc["rows"]:
        assert r["calls"] == 5 and 0 <= r["failures"] <= 5
        if r["method"] == "exact":
            # Against itself in another order: the same solutions, up to where the
            # warm-started solves stop (1.7e-6 deg on the default; the table's errors
            # are hundredths of a degree).
            assert r["failures"] == 0 and r["orientation_max_deg"] < 1e-4


def test_bench_table(tmp_path: Path) -> None:
    bt = load_tool("bench_table")
    out = tmp_path / "table.json"
    assert bt.main(["--no-baseline", "--resolution", "5x4", "--numpy-resolution", "none",
                    "--targets", "5", "--out", str(out)]) == 0
    doc = _load(out)
    (row,) = doc["rows"]
    assert row["resolution"] == "5x4" and row["backend"] == "numba"
    assert row["columns"] == 25 and 0 < row["reachable"] <= 25  # a 5 x 5 tilt grid
    (acc,) = doc["accuracy"]
    assert acc["label"] == "5x4 this tree"
    assert doc["nodes"] is None  # one table: nothing to compare node by node


def test_bench_calibration(tmp_path: Path) -> None:
    bc = load_tool("bench_calibration")
    out = tmp_path / "cal.json"
    assert bc.main(["--repeat", "1", "--cases", "1", "--out", str(out)]) == 0
    doc = _load(out)
    (row,) = doc["rows"]
    assert row["case"] == "3x3x2 exact" and row["dwells"] == 18
    assert row["same_verdicts"] is True
    for path in ("new", "old"):
        assert row[path]["evaluations"] > 0 and row[path]["max_rel_error_pct"] < 1.0


def test_identify_paper(tmp_path: Path) -> None:
    """One start, one evaluation budget, one reading: the search, the least squares,
    the identifiability screen and the rendering all run (``--write-config`` not)."""
    ip = load_tool("identify_paper")
    out = tmp_path / "identify.json"
    cfg = tmp_path / "wrist_corners.yaml"
    assert ip.main(["--starts", "1", "--max-nfev", "1", "--generations", "1", "--popsize",
                    "2", "--profile-nfev", "1", "--sections", "corners", "--out", str(out),
                    "--write-config", str(cfg)]) == 0
    doc = json.loads(out.read_text(encoding="utf-8"))  # residuals may be nan by design
    (fit,) = doc["fits"]
    assert fit["section"] == "corners"
    assert set(fit["parameters"]) == set(fit["free"]) == set(fit["std"]) == set(
        fit["profile"]) == set(doc["readings"]["corners"]["free"])
    assert "carpal_node_height_m" not in fit["free"]  # the box's corners fix it
    assert "sag_mm" not in fit["residuals_in_tolerances"]  # the prototype's, not fitted
    assert math.isfinite(fit["cost"])
    for p in fit["profile"].values():  # the interval holds the minimum
        assert p["lo"] <= p["value"] <= p["hi"]
    # The written mechanism loads and is the fitted one.
    from wristctl.config.wrist import load_wrist_config

    wc = load_wrist_config(cfg)
    assert all(pl.opening_diameter_m == 0.05 for pl in wc.contact.plates)
    q1 = next(e for e in wc.elements if e.name == "q1")
    assert q1.stiffness_N_per_m == pytest.approx(
        fit["parameters"]["tendon_stiffness_N_per_m"], rel=1e-5)


# ----------------------------------------------------------------- the virtual prototype
@pytest.mark.slow
def test_prototype_figures(tmp_path: Path) -> None:
    """Slow: three fixed scenes of 14-20 s simulated on the prototype plant, recorded
    and plotted (about 20 s here); the tool writes figures, no JSON."""
    pf = load_tool("prototype_figures")
    out = tmp_path / "figs"
    assert pf.main(["--out", str(out), "--work", str(tmp_path / "work")]) == 0
    for name in ("stiffen_displacement", "wave_rotation", "square_rotation"):
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_prototype_budget(tmp_path: Path) -> None:
    """Slow: one variant is the whole calibration chain through the command line
    (zero, sweep, fit, two runs of square: five interpreters, about a minute)."""
    pb = load_tool("prototype_budget")
    assert pb.main(["--out", str(tmp_path), "--only", "noise only"]) == 0
    (row,) = _load(tmp_path / "budget.json")
    assert row["variant"] == "noise only"
    assert {"uncalibrated", "calibrated", "friction_band"} <= set(row)


def test_bench_prototype_chain_refuses_bad_arguments(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    bench = load_tool("bench_prototype_chain")
    for argv, problem in ((["--out", str(tmp_path)], "--seeds"),
                          (["--seeds", "1", "--jobs", "0"], "--jobs must be >= 1"),
                          (["--seeds", "-1"], "--seeds must be >= 0"),
                          (["--seeds", "1", "--settings", str(tmp_path / "none.yaml")],
                           "no such file")):
        with pytest.raises(SystemExit) as exc:
            bench.main(argv)
        assert exc.value.code == 2
        assert problem in capsys.readouterr().err


@pytest.mark.slow
def test_bench_prototype_chain(tmp_path: Path) -> None:
    """Slow: one seed of the whole chain through the command line (five interpreters)
    on a 3 x 3 sweep at one stiffness level."""
    bench = load_tool("bench_prototype_chain")
    small = tmp_path / "small.yaml"
    small.write_text("sweep:\n  m3_levels_m: [0.002]\n  grid_points: 3\n  dwell_s: 0.6\n",
                     encoding="utf-8")
    assert bench.main(["--seeds", "15", "--out", str(tmp_path / "out"),
                       "--settings", str(small)]) == 0
    (row,) = _load(tmp_path / "out" / "chain.json")
    assert row["seed"] == 15 and row["failed"] is None, row
    assert row["fit_evaluations"] > 0
    assert set(row["homing_band_rad"]) == {"M1", "M2"}
    for run in ("before", "after"):
        assert math.isfinite(row[run]["rms_deg"]), row[run]
        # A run that ended before its dwells names its fault (on this small sweep the
        # calibrated one may: docs/performance.md, Calibration).
        assert row[run]["dwells"] > 0 or row[run]["faults"], row[run]
