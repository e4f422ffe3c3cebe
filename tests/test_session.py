"""Hardware-in-the-loop on the virtual wrist: scenes, dwell accuracy, faults, Ctrl-C.

Everything runs on the simulated clock: deterministic and faster than real time.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import signal
from pathlib import Path

import can
import numpy as np
import pytest
from tests.recording_contract import assert_recording_contract

from wristctl.clock import SimClock
from wristctl.kinematics import ActuationMap
from wristctl.rig import start_virtual_wrist
from wristctl.scenes import builtin_scene_names
from wristctl.session import open_scene, plant_for_scene, prepare, run_scene
from wristctl.sim import FaultyBus
from wristctl.statics import WristModel


def _rows(directory: Path) -> list[dict[str, str]]:
    with (directory / "telemetry.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def _assert_complete_recording(directory: Path, summary: dict) -> None:
    """Every tick is a telemetry row, the CAN log reads back, the summary is on disk."""
    rows = _rows(directory)
    assert len(rows) == summary["ticks"]
    on_disk = json.loads((directory / "summary.json").read_text())
    assert on_disk["ticks"] == summary["ticks"]
    assert on_disk["faults"] == json.loads(json.dumps(summary["faults"]))
    frames = list(can.LogReader(str(directory / "can.asc")))
    assert len(frames) > summary["ticks"]  # commands and feedback were logged
    assert float(rows[-1]["t_s"]) <= frames[-1].timestamp + 1e-9


@pytest.fixture(scope="module")
def prepared():
    cache: dict = {}

    def get(name: str):
        if name not in cache:
            cache[name] = prepare(name)
        return cache[name]

    return get


@pytest.mark.parametrize("name", builtin_scene_names())
def test_every_scene_completes_and_dwells_within_a_tenth_of_a_degree(name, prepared,
                                                                      tmp_path) -> None:
    summary = run_scene(name, prepared=prepared(name), record_dir=tmp_path)
    assert summary["faults"] == []
    assert summary["final_state"] == "READY"
    assert [t["new"] for t in summary["transitions"]] == [
        "ENABLING", "READY", "RUNNING", "STOPPING", "READY"]
    tracking = summary["tracking_error_deg"]
    assert tracking["samples"] > 10
    if summary["plan"]["space"] == "task" or name == "stiffen":
        assert tracking["at_dwell"], "scenes with dwells report the error at each"
        assert tracking["max_at_dwell"] <= 0.1
    assert summary["complete"] is True and summary["interrupted"] is None
    # On the simulated clock the tick's compute takes no time: no cycle is missed.
    assert summary["overruns"] == 0 and summary["command_success_rate"] == 1.0
    for stats in [summary["tick_compute_s"], summary["lateness_s"],
                  *summary["tick_stage_s"].values()]:
        assert stats["p50"] <= stats["p99"] <= stats["max"]
    units = {"M1": "rad", "M2": "rad", "M3": "m"}
    assert {n: set(v) for n, v in summary["following_error"].items()} == {
        n: {f"max_{u}", f"rms_{u}"} for n, u in units.items()}
    _assert_complete_recording(tmp_path, summary)
    # The schema, one bus in can.asc, the watchdog read back before closed loop, every
    # drive confirmed IDLE at the end.
    assert_recording_contract(tmp_path)
    # Every column the README promises is filled in every row where it applies.
    rows = _rows(tmp_path)
    for column in ("tick_compute_s", "iq_m1_A", "iq_m2_A", "iq_m3_A", "cmd_qw", "cmd_qz",
                   "cmd_px_m", "sp_m3_m", "fb_m3_m", "tension_min_N"):
        assert all(r[column] != "" for r in rows), column
    assert all(float(r["tick_compute_s"]) > 0 for r in rows)


def test_motor_space_scene_computes_no_inverse_kinematics(prepared, tmp_path) -> None:
    summary = run_scene("stiffen", prepared=prepared("stiffen"), record_dir=tmp_path)
    assert "ik" not in summary["tick_stage_s"]
    task = run_scene("square", prepared=prepared("square"))
    assert task["tick_stage_s"]["ik"]["p50"] > 0
    # M1 and M2 are not in stiffen's moves: their setpoints never change.
    rows = _rows(tmp_path)
    assert {r["sp_m1_rad"] for r in rows} == {rows[0]["sp_m1_rad"]}
    assert {r["sp_m2_rad"] for r in rows} == {rows[0]["sp_m2_rad"]}


def test_stiffen_raises_the_measured_stiffness_at_every_step(prepared, tmp_path) -> None:
    run_scene("stiffen", prepared=prepared("stiffen"), record_dir=tmp_path)
    rows = _rows(tmp_path)
    # The last row of each dwell: the drives' measured positions, through the plant.
    ends = [r for r, nxt in zip(rows, [*rows[1:], None], strict=True)
            if r["dwell"] == "1" and (nxt is None or nxt["dwell"] != "1")]
    model = WristModel.from_config()
    amap = ActuationMap.from_config(model.config)
    k = []
    for r in ends[:5]:  # neutral, then four 4.2 mm steps
        m = [float(r["fb_m1_rad"]), float(r["fb_m2_rad"]), float(r["fb_m3_m"])]
        k.append(model.equilibrium(amap.rest_lengths_from_motors(m)).radial_stiffness)
    assert len(k) == 5
    assert np.all(np.diff(k) > 0), k
    # The palm moves down at every step, as in the paper's Figure 13(a).
    z = [float(r["palm_pz_m"]) for r in ends[:5]]
    assert np.all(np.diff(z) < 0), z


def _fault_run(name, prepared, tmp_path, inject, **kwargs):
    with open_scene(name, prepared=prepared(name), record_dir=tmp_path, **kwargs) as run:
        inject(run.controller, run.rig.wrist)
        return run.run()


def _scheduled(t, action):
    """Run ``action(controller, wrist)`` at simulated time ``t`` into the run."""
    def inject(controller, wrist):
        controller.clock.call_at(controller.clock.now() + t, lambda: action(controller, wrist))
    return inject


@pytest.mark.parametrize(
    ("action", "kind", "phrase"),
    [
        (lambda c, w: w.silence("M2"), "safety", "stale feedback from ['M2']"),
        (lambda c, w: w.raise_error("M1"), "safety", "drive error: M1"),
    ],
)
def test_drive_faults_end_in_a_controlled_stop_with_the_recording_intact(
        prepared, tmp_path, action, kind, phrase) -> None:
    summary = _fault_run("square", prepared, tmp_path, _scheduled(3.0, action))
    assert summary["final_state"] == "FAULT"
    assert summary["faults"][0]["kind"] == kind
    assert phrase in summary["faults"][0]["detail"]
    assert [t["new"] for t in summary["transitions"]][-2:] == ["STOPPING", "FAULT"]
    assert summary["stop_time_s"] is not None and summary["stop_time_s"] < 2.0
    rows = _rows(tmp_path)
    stopping = [r for r in rows if r["state"] == "STOPPING"]
    assert stopping, "the stop was commanded and recorded"
    last = stopping[-1]
    assert abs(float(last["spv_m1_rad_s"])) < 1e-9 and abs(float(last["spv_m2_rad_s"])) < 1e-9
    _assert_complete_recording(tmp_path, summary)


@pytest.mark.parametrize("after_s", [2.0, 3.0, 4.0, 5.0])
def test_a_drive_error_behind_a_following_error_is_reported_too(after_s, tmp_path) -> None:
    """A drive that disarms under a moving setpoint shows a following error about as
    soon as its next heartbeat reports the error; whichever check trips first, the run
    reports the drive error once, naming the drive and its error bits.  Heartbeats at
    1 Hz (the watchdog and the enable wait lengthened to match) make the following
    error come first at some of these times, the drive error at others."""
    import yaml

    from wristctl.paths import default_config_dir

    motors = yaml.safe_load((default_config_dir() / "motors.yaml").read_text())
    motors["enable"]["timeout_s"] = 3.0
    for m in motors["motors"]:
        m["cyclic_rates_hz"]["heartbeat"] = 1.0
        m["watchdog_timeout_s"] = 2.0
    path = tmp_path / "motors.yaml"
    path.write_text(yaml.safe_dump(motors))
    prepared = prepare("diagonal", motors_path=path)
    with open_scene("diagonal", prepared=prepared) as run:
        c, w = run.controller, run.rig.wrist
        c.clock.call_at(c.clock.now() + after_s, lambda: w.raise_error("M1"))
        summary = run.run(handle_signals=False)
    assert summary["final_state"] == "FAULT"
    faults = summary["faults"]
    assert "M1" in faults[0]["detail"]
    named = [f for f in faults if "drive error" in f["detail"] and "M1: DRV_FAULT" in f["detail"]]
    assert len(named) == 1, faults
    assert all(f["t_s"] >= faults[0]["t_s"] for f in faults)


def test_failing_sends_end_in_an_emergency_stop_with_the_recording_intact(prepared,
                                                                          tmp_path) -> None:
    # The built-in virtual wrist with a fault-injecting bus on the host's end.
    p = prepared("square")
    with contextlib.ExitStack() as stack:
        clock = SimClock()
        host, wrist = start_virtual_wrist(stack, p.motors, clock,
                                          plant=plant_for_scene(p.scene))
        faulty = stack.enter_context(FaultyBus(host))
        clock.call_at(2.5, lambda: faulty.fail_sends(None))
        summary = run_scene("square", prepared=p, record_dir=tmp_path, bus=faulty, clock=clock,
                            pose_source=wrist.pose_source)
    assert summary["final_state"] == "FAULT"
    kinds = [f["kind"] for f in summary["faults"]]
    assert kinds[0] == "communication"
    assert "injected send failure" in summary["faults"][0]["detail"]
    assert summary["transitions"][-1]["reason"].startswith("emergency stop")
    _assert_complete_recording(tmp_path, summary)


def test_ctrl_c_during_a_run_stops_in_a_controlled_way(prepared, tmp_path) -> None:
    def inject(controller, wrist):
        controller.clock.call_at(controller.clock.now() + 2.0,
                                 lambda: os.kill(os.getpid(), signal.SIGINT))

    summary = _fault_run("square", prepared, tmp_path, inject)
    assert summary["final_state"] == "READY"
    assert summary["faults"] == []
    assert summary["transitions"][-2]["new"] == "STOPPING"
    assert "SIGINT" in summary["transitions"][-2]["reason"]
    assert summary["duration_s"] < 4.0
    _assert_complete_recording(tmp_path, summary)


def test_two_runs_on_the_simulated_clock_record_the_same_frames(prepared, tmp_path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    run_scene("stiffen", prepared=prepare("stiffen"), record_dir=a)
    run_scene("stiffen", prepared=prepare("stiffen"), record_dir=b)
    fa = [(m.timestamp, m.arbitration_id, bytes(m.data), m.is_rx)
          for m in can.LogReader(str(a / "can.asc"))]
    fb = [(m.timestamp, m.arbitration_id, bytes(m.data), m.is_rx)
          for m in can.LogReader(str(b / "can.asc"))]
    assert fa == fb and len(fa) > 1000


@pytest.mark.parametrize("name", ["square", "stiffen"])
def test_a_run_without_a_recording_reports_what_a_recorded_run_does(name, tmp_path) -> None:
    """Without a recording the tick fills no telemetry column and predicts the palm
    pose only for a new pose sample: the summary's tracking errors, counts and
    faults are those of the recorded run (a task scene and a motor scene; each run
    from its own prepared scene, whose first-order caches move during a run)."""
    recorded = run_scene(name, prepared=prepare(name), record_dir=tmp_path)
    plain = run_scene(name, prepared=prepare(name))
    assert plain["recording"]["directory"] is None
    assert plain["recording"]["rows_written"] == recorded["recording"]["rows_written"]
    for key in ("ticks", "sent", "final_state", "statics_solves_in_loop", "faults"):
        assert plain.get(key) == recorded.get(key), key
    a, b = plain["tracking_error_deg"], recorded["tracking_error_deg"]
    assert a is not None and a["samples"] == b["samples"] > 100
    # Plain float arithmetic on the same inputs: equal to rounding.
    for key in ("rms", "max", "max_at_dwell", "twist_max_abs"):
        assert a[key] == pytest.approx(b[key], rel=1e-9, abs=1e-12), key
    assert a["at_dwell"] == pytest.approx(b["at_dwell"], rel=1e-9, abs=1e-12)
    for motor, err in plain["following_error"].items():
        assert err == pytest.approx(recorded["following_error"][motor], rel=1e-9, abs=1e-15)


def test_plot_draws_the_papers_figures_from_a_recording(prepared, tmp_path) -> None:
    from wristctl.cli import main

    run_scene("diagonal", prepared=prepared("diagonal"), record_dir=tmp_path)
    assert main(["plot", str(tmp_path)]) == 0
    for name in ("displacement.png", "rotation.png", "track_xy.png"):
        png = (tmp_path / name).read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_plot_of_a_folder_without_telemetry_is_a_clear_error(tmp_path, capsys) -> None:
    from wristctl.cli import main

    assert main(["plot", str(tmp_path)]) == 2  # bad input (README Exit status)
    assert "cannot read" in capsys.readouterr().err


def test_run_cli_dry_run_and_bad_arguments(capsys) -> None:
    from wristctl.cli import main

    assert main(["run", "stiffen", "--dry-run", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["scene"] == "stiffen" and doc["duration_s"] > 10
    assert main(["run", "nosuchscene"]) == 2
    assert "built-in scenes are" in capsys.readouterr().err
    assert main(["run", "stiffen", "--plot"]) == 2
    assert "--record" in capsys.readouterr().err


def test_a_prepared_scene_keeps_its_calibration_and_refuses_another(tmp_path) -> None:
    """open_scene cannot ignore its calibration argument: a prepared scene carries the
    overlays its model was built with, and a different set is refused."""
    from wristctl.session import open_scene, prepare

    cal = tmp_path / "cal.yaml"
    cal.write_text("transmission:\n  corrections:\n    M1: {gain: 1, zero_offset_rad: 0.01}\n")
    p = prepare("stiffen", calibration=[cal])
    assert p.calibration == (str(cal),)
    with pytest.raises(ValueError, match="not the one the prepared scene was built with"), \
            open_scene("stiffen", prepared=p, calibration=[tmp_path / "other.yaml"]):
        pass
    with open_scene("stiffen", prepared=p) as run:
        assert run.calibration == (str(cal),)
    # The calibrated model is not the plant's file: the plant reads wrist.yaml itself.
    assert p.wrist_yaml is None


def test_the_plant_of_a_prepared_scene_is_wrist_yaml_as_read_from_disk() -> None:
    """A model built from wrist.yaml alone hands its parse to the virtual wrist: the
    plant is the one a fresh read gives, with a --plant overlay on top as well."""
    from wristctl.session import prepare

    p = prepare("stiffen")
    assert p.wrist_yaml is not None
    perturbed = Path(__file__).resolve().parents[1] / "config" / "plants" / "perturbed.yaml"
    for overlays in ((), (perturbed,)):
        assert plant_for_scene(p.scene, overlays, p.wrist_yaml) == \
            plant_for_scene(p.scene, overlays)
    with open_scene("stiffen", prepared=p) as run:  # the model's config, not a new parse
        assert run.rig.wrist.plant.model.config is p.config
        assert p.config == plant_for_scene(p.scene)
