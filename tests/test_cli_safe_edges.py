"""Safe at the edges: refused runs send nothing, failed enables disarm, interrupted runs
say so and exit 128 + signal, recordings and outputs are never overwritten silently,
output paths are checked before the work starts, and the exit-code table holds.

Each check reads what a user would: the exit code, the message, the CAN log.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from tests.recording_contract import axis_states_sent

from conftest import StallingClock
from wristctl.canbus.driver import LoopRateError
from wristctl.canbus.odrive import AxisState
from wristctl.canbus.stream import check_loop_rate, loop_rate_range
from wristctl.cli import main
from wristctl.config.motors import load_motors_config
from wristctl.control.timing import DurationHistogram
from wristctl.outputs import check_output_file, check_record_dir, partial_reason
from wristctl.session import open_scene, prepare, run_scene


@pytest.fixture(scope="module")
def stiffen():
    return prepare("stiffen")


# --------------------------------------------------------------------- loop rate


def test_a_refused_rate_sends_nothing_and_writes_nothing(tmp_path, capsys) -> None:
    record = tmp_path / "rec"
    assert main(["run", "stiffen", "--rate", "2000", "--record", str(record)]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    low, high = loop_rate_range(load_motors_config())
    assert "bus load" in err and f"allowed: {low:g} .. {int(high)} Hz" in err, err
    assert not record.exists()  # no folder, no CAN log: nothing was sent


@pytest.mark.parametrize(("rate", "phrase"), [("1", "watchdog_timeout_s 0.2 s"),
                                              ("1e9", "bus load"), ("0.5", "watchdog")])
def test_rates_outside_what_the_drives_and_bus_allow_are_bad_input(rate, phrase,
                                                                   capsys) -> None:
    assert main(["run", "stiffen", "--rate", rate]) == 2
    assert phrase in capsys.readouterr().err


def test_the_allowed_range_follows_the_configuration() -> None:
    motors = load_motors_config()
    low, high = loop_rate_range(motors)
    assert low == pytest.approx(2 / 0.2)  # two setpoints per watchdog window
    assert check_loop_rate(motors, 500.0) < motors.max_bus_load
    for bad in (low * 0.99, high * 1.01, float("nan"), -5.0):
        with pytest.raises(LoopRateError):
            check_loop_rate(motors, bad)


def test_run_scene_refuses_the_rate_before_the_bus(stiffen) -> None:
    with pytest.raises(LoopRateError):
        run_scene("stiffen", prepared=stiffen, rate_hz=5000.0)


# --------------------------------------------------------- failures after enabling


def test_a_drive_fault_while_enabling_leaves_every_drive_idle(stiffen, tmp_path) -> None:
    def fault_m2(controller, wrist):  # after Clear_Errors, while entering closed loop
        # The enable frames leave once the firmware check and the watchdog's read-back
        # are done (two polls at the 500 Hz loop rate): one poll later M2 faults.
        controller.clock.call_at(controller.clock.now() + 0.005,
                                 lambda: wrist.raise_error("M2"))

    with open_scene("stiffen", prepared=stiffen, record_dir=tmp_path) as run:
        fault_m2(run.controller, run.rig.wrist)
        with pytest.raises(Exception, match="M2"):
            run.run()
    sent = axis_states_sent(tmp_path)
    closed = [i for i, (_, s) in enumerate(sent) if s == AxisState.CLOSED_LOOP_CONTROL]
    idle_after = {n for n, s in sent[max(closed) + 1:] if s == AxisState.IDLE}
    assert idle_after == {1, 2, 3}, sent
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["final_state"] == "FAULT" and summary["complete"] is False
    # Every drive confirmed IDLE, the faulted one included.
    assert summary["disabled_confirmed"] == {"M1": True, "M2": True, "M3": True}


def test_a_stop_request_while_enabling_disarms_and_reports_the_signal(stiffen,
                                                                      tmp_path) -> None:
    def stop_at_once(controller, wrist):
        controller.request_stop("signal SIGTERM", signal.SIGTERM)

    with open_scene("stiffen", prepared=stiffen, record_dir=tmp_path) as run:
        stop_at_once(run.controller, run.rig.wrist)
        summary = run.run()
    assert summary["interrupted"]["signal"] == "SIGTERM"
    assert summary["complete"] is False and summary["final_state"] == "READY"
    assert {n for n, s in axis_states_sent(tmp_path) if s == AxisState.IDLE} == {1, 2, 3}
    assert partial_reason(summary) == "interrupted by SIGTERM"


# ------------------------------------------------------------------- interruptions


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupted_run_stops_disarms_and_exits_128_plus_the_signal(sig, code,
                                                                        tmp_path) -> None:
    record = tmp_path / "rec"
    proc = subprocess.Popen(
        [sys.executable, "-m", "wristctl", "run", "stiffen", "--record", str(record)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # Progress reaches a pipe as plain lines: the first one means the drives run.
        while "RUNNING" not in (line := proc.stderr.readline()):
            assert line, "the run ended before it reported progress"
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=120)
    finally:
        proc.kill()
        proc.wait(timeout=10)
    assert proc.returncode == code
    assert f"INTERRUPTED by {signal.Signals(sig).name}" in out
    assert "no faults" not in out
    summary = json.loads((record / "summary.json").read_text())
    assert summary["interrupted"]["signal"] == signal.Signals(sig).name
    assert summary["complete"] is False and summary["final_state"] == "READY"
    last = axis_states_sent(record)[-3:]
    assert {n for n, s in last if s == AxisState.IDLE} == {1, 2, 3}


def test_fit_refuses_a_partial_recording_unless_allowed(tmp_path, capsys) -> None:
    from test_calibration_inputs import synthetic_columns, write_recording

    rec = write_recording(tmp_path / "sweep", synthetic_columns(9))
    (rec / "summary.json").write_text(json.dumps(
        {"complete": False, "interrupted": {"signal": "SIGINT"}, "faults": []}))
    out = tmp_path / "cal.yaml"
    assert main(["calibrate", "fit", str(rec), "--out", str(out)]) == 2
    assert "partial recording (interrupted by SIGINT)" in capsys.readouterr().err
    assert main(["calibrate", "fit", str(rec), "--out", str(out), "--allow-partial"]) == 0
    assert out.is_file()


# -------------------------------------------------------- overwriting and outputs


def test_a_recording_is_never_replaced_without_overwrite(tmp_path, capsys) -> None:
    record = tmp_path / "rec"
    assert main(["run", "stiffen", "--record", str(record)]) == 0
    (record / "rotation.png").write_bytes(b"old plot")
    before = (record / "summary.json").read_text()
    assert main(["run", "stiffen", "--record", str(record)]) == 2
    assert "already holds a recording" in capsys.readouterr().err
    assert (record / "summary.json").read_text() == before
    assert main(["run", "stiffen", "--record", str(record), "--overwrite"]) == 0
    assert not (record / "rotation.png").exists()  # nothing of the old run is left


@pytest.mark.parametrize("where", ["file", "under-a-file", "proc"])
def test_unusable_record_folders_are_refused_before_the_run(where, tmp_path, capsys) -> None:
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    path = {"file": a_file, "under-a-file": a_file / "rec",
            "proc": Path("/proc/wristctl-rec")}[where]
    assert main(["run", "stiffen", "--record", str(path)]) == 2
    assert str(path) in capsys.readouterr().err


def test_check_output_file_rules(tmp_path) -> None:
    existing = tmp_path / "cal.yaml"
    existing.write_text("a: 1\n")
    with pytest.raises(ValueError, match="is a folder"):
        check_output_file(tmp_path, suffixes=(".yaml",))
    with pytest.raises(ValueError, match="does not exist"):
        check_output_file(tmp_path / "missing" / "x.yaml")
    with pytest.raises(ValueError, match="exists; choose another name"):
        check_output_file(existing)
    assert check_output_file(existing, overwrite=True) == existing
    with pytest.raises(ValueError, match="also an input"):
        check_output_file(existing, overwrite=True, inputs=[str(existing)])
    with pytest.raises(ValueError, match="unknown file type"):
        check_output_file(tmp_path / "x.png", suffixes=(".yaml",))
    check_record_dir(tmp_path / "new" / "deeper")  # creatable: accepted, not created
    assert not (tmp_path / "new").exists()


def test_calibration_outputs_are_checked_before_the_work(tmp_path, capsys) -> None:
    from test_calibration_inputs import synthetic_columns, write_recording

    rec = write_recording(tmp_path / "sweep", synthetic_columns(9))
    cal = tmp_path / "zero.yaml"
    cal.write_text("transmission: {}\n")
    # fit: --out a folder, --out one of the inputs, --out an existing file
    assert main(["calibrate", "fit", str(rec), "--out", str(tmp_path)]) == 2
    assert main(["calibrate", "fit", str(rec), "--calibration", str(cal), "--out", str(cal),
                 "--overwrite"]) == 2
    assert "also an input" in capsys.readouterr().err
    # zero: refused before homing starts (no progress line, no CAN traffic)
    assert main(["calibrate", "zero", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "is a folder" in err and "enabling" not in err


@pytest.mark.parametrize(("name", "phrase"), [("missing/x.png", "does not exist"),
                                              ("x.txt", "unknown file type")])
def test_workspace_plot_path_is_checked_first(name, phrase, tmp_path, capsys) -> None:
    assert main(["workspace", "--stiffness", "800", "--plot", str(tmp_path / name)]) == 2
    assert phrase in capsys.readouterr().err


def test_an_unwritable_table_cache_costs_the_cache_not_the_answer(tmp_path, capsys) -> None:
    from wristctl.kinematics import ActuationMap
    from wristctl.kinematics.table import KinematicsTable, TableResolution
    from wristctl.statics import WristModel

    model = WristModel.from_config()
    blocked = tmp_path / "a_file"
    blocked.write_text("not a folder")
    table = KinematicsTable.load_or_build(
        model, ActuationMap.from_config(model.config),
        resolution=TableResolution(n_tilt=3, n_d3=3), directory=blocked / "cache",
        progress=False)
    assert table.valid.any()
    err = capsys.readouterr().err
    assert "cannot be cached" in err and "built for this run only" in err


def test_dry_run_with_record_is_refused(capsys) -> None:
    assert main(["run", "stiffen", "--dry-run", "--record", "x"]) == 2
    assert "--dry-run" in capsys.readouterr().err


# ------------------------------------------------------------------ exit codes


@pytest.mark.parametrize("argv", [
    ["run", "no-such-scene"],
    ["run", "stiffen", "--rate", "-3"],
    ["plot", "/no/such/recording"],
    ["statics", "--tendons", "0.03", "0.03", "0.03"],
    ["ik", "--quaternion", "1", "0", "0"],
    ["workspace", "--points", "1"],
    ["bus-check", "--channel", "can0"],
    ["sim", "--duration", "-1"],
    ["calibrate", "fit", "/no/such/recording", "--out", "x.yaml"],
    ["calibrate", "sweep"],
    ["config", "show", "nothing.yaml"],
    ["run", "stiffen", "--config-dir", "/no/such/folder"],
])
def test_bad_input_exits_2_with_one_line(argv, capsys) -> None:
    try:
        code = main(argv)
    except SystemExit as exited:  # argparse's own errors
        code = exited.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err and "Traceback" not in "\n".join(err)


# -------------------------------------------------------------- configuration


def test_config_init_and_config_dir_reach_every_command(tmp_path, capsys,
                                                        monkeypatch) -> None:
    monkeypatch.setenv("WRISTCTL_CONFIG_DIR", "")  # restored (unset) after the test
    folder = tmp_path / "rig"
    assert main(["config", "init", str(folder)]) == 0
    assert (folder / "motors.yaml").is_file() and (folder / "scenes" / "square.yaml").is_file()
    assert main(["config", "init", str(folder)]) == 2  # never overwritten silently
    text = (folder / "controller.yaml").read_text()
    (folder / "controller.yaml").write_text(text.replace("rate_hz: 500.0", "rate_hz: 250.0"))
    capsys.readouterr()
    assert main(["run", "stiffen", "--config-dir", str(folder), "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["rate_hz"] == 250.0
    assert f"controller.yaml, sim.yaml, calibration.yaml, odrive_endpoints.json from {folder}" \
        in err
    assert main(["config", "path", "--config-dir", str(folder), "--json"]) == 0
    paths = json.loads(capsys.readouterr().out)
    assert paths["files"]["controller.yaml"] == str(folder / "controller.yaml")


# ------------------------------------------------------------------ recordings


def test_percentiles_never_exceed_the_maximum() -> None:
    h = DurationHistogram()
    h.add_many(np.zeros(100))
    assert h.summary()["p99"] == 0.0 == h.summary()["max"]
    h.add(3e-8)
    assert h.percentile(99) <= h.max


def test_the_asc_trigger_block_is_dated_by_the_run(stiffen, tmp_path) -> None:
    import datetime

    run_scene("stiffen", prepared=stiffen, record_dir=tmp_path)
    head = (tmp_path / "can.asc").read_text().splitlines()[:4]
    begin = next(line for line in head if line.startswith("Begin Triggerblock"))
    assert str(datetime.date.today().year) in begin and "1970" not in begin


def test_planning_and_loop_solves_are_counted_apart(stiffen) -> None:
    # The predictor is shared by the plan check and every run of a Prepared: each
    # count is its own part, not the cumulative total.
    before = stiffen.predictor.solves
    summary = run_scene("stiffen", prepared=stiffen, handle_signals=False)
    assert summary["plan"]["statics_solves_in_planning"] == stiffen.planning_solves > 0
    assert summary["statics_solves_in_loop"] == stiffen.predictor.solves - before
    assert stiffen.planning_solves <= before


def test_no_env_leak() -> None:
    # main() applies --config-dir for its process; the suite must not inherit one.
    assert "WRISTCTL_CONFIG_DIR" not in os.environ


def test_an_interrupted_homing_stops_disarms_and_raises_interrupted(tmp_path) -> None:
    from wristctl.calibration.zero import open_homing
    from wristctl.errors import Interrupted
    from wristctl.interrupts import StopFlag

    stop = StopFlag()

    def interrupt_soon(wrist):  # SIGTERM arrives while the drives are being enabled
        wrist.clock.call_at(wrist.clock.now() + 0.01, lambda: stop(signal.SIGTERM))

    with open_homing(record_dir=tmp_path, stop=stop) as homing:
        interrupt_soon(homing.rig.wrist)
        with pytest.raises(Interrupted) as err:
            homing.run()
    assert err.value.exit_code == 143 and "SIGTERM" in str(err.value)
    sent = axis_states_sent(tmp_path)
    assert {n for n, s in sent[-3:] if s == AxisState.IDLE} == {1, 2, 3}, sent


# ------------------------------------------------------------------ stalls


@pytest.mark.parametrize(("stall_s", "faults"), [(0.0405, False), (0.15, True)])
def test_a_stall_skips_the_cycles_it_missed_and_only_a_long_one_is_a_fault(
        stall_s, faults, stiffen, tmp_path) -> None:
    clock = StallingClock(at_s=3.0, stall_s=stall_s)
    summary = run_scene("stiffen", prepared=stiffen, clock=clock, record_dir=tmp_path)
    assert summary["stalls"] >= 1
    assert summary["skipped_cycles"] >= round(stall_s * 500) - 1  # no burst of late commands
    assert summary["longest_stall_s"] == pytest.approx(stall_s, abs=1e-6)
    assert summary["command_success_rate"] < 1.0
    if faults:
        assert summary["final_state"] == "FAULT"
        assert "stalled for" in summary["faults"][0]["detail"]
    else:  # 20 missed deadlines at 500 Hz: replayed, they were 20 misses in a row
        assert summary["faults"] == [] and summary["complete"] is True
        rows = [r for r in csv.DictReader((tmp_path / "telemetry.csv").open())]
        dwell_ticks = sum(1 for r in rows if r["dwell"] == "1")
        skipped_in_dwells = summary["skipped_cycles"]
        # dwells keep their length in time: ticks plus the skipped cycles
        assert dwell_ticks + skipped_in_dwells >= round(sum(
            w.dwell_s for w in stiffen.scene.waypoints) * 500) - 2
