"""Signals, bounds, concurrency and full disks at the command line never leave a drive
armed or a recording lost.

Each check reads what a user would: the exit code, the message, the files of the
recording and its CAN log.  Signals are real signals sent to a child process; the
test waits for a line on the child's output, never for a time.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import os
import random
import re
import signal
import subprocess
import sys
from pathlib import Path

import can
import pytest
from tests.recording_contract import axis_states_sent

from wristctl.canbus.odrive import AxisState, Command
from wristctl.cli import main
from wristctl.cli.run_cmd import print_summary
from wristctl.errors import InputError
from wristctl.interrupts import SignalInterrupt, deferring, signals_interrupt
from wristctl.outputs import LOCK_FILE, claim_record_dir
from wristctl.session import open_scene, prepare

SRC = str(Path(__file__).resolve().parent.parent / "src")


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "WRISTCTL_CONFIG_DIR"}
    env["PYTHONPATH"] = SRC
    return env


def _idle_confirmed(directory: Path) -> set[int]:
    """Nodes whose last heartbeat in the CAN log reports IDLE."""
    last: dict[int, int] = {}
    for msg in can.LogReader(str(directory / "can.asc")):
        if msg.is_rx and msg.arbitration_id & 0x1F == Command.HEARTBEAT:
            last[msg.arbitration_id >> 5] = msg.data[4]
    return {n for n, s in last.items() if s == AxisState.IDLE}


def _start(argv: list[str], **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "wristctl", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=_env(), **kwargs)


def _wait_for(proc: subprocess.Popen, pattern: str) -> str:
    """Read the child's stderr until a line matches ``pattern`` (it ends the wait)."""
    while True:
        line = proc.stderr.readline()
        assert line, f"the child ended before printing {pattern!r}"
        if re.search(pattern, line):
            return line


@pytest.fixture(autouse=True)
def _no_config_dir_leak(monkeypatch):
    """``--config-dir`` sets WRISTCTL_CONFIG_DIR for the process: undone after each test."""
    monkeypatch.setenv("WRISTCTL_CONFIG_DIR", "")


@pytest.fixture(scope="module")
def stiffen():
    return prepare("stiffen")


# ------------------------------------------------------------------ 1. drives armed


# SIGHUP and SIGQUIT during `run --realtime`, and a full disk during a recording, are
# cases of the fault campaign (tests/test_testing_campaign.py, PROCESS_CASES), checked
# there on their CAN logs with the other faults.


def test_a_killed_run_keeps_its_telemetry_up_to_the_last_half_second(tmp_path) -> None:
    """SIGKILL cannot be handled: what the writer flushed is what is left."""
    record = tmp_path / "rec"
    proc = _start(["run", "square", "--realtime", "--record", str(record)])
    try:
        line = _wait_for(proc, r"^\s*[2-9]\.\d / .*RUNNING")  # >= 2 s of the run passed
        proc.kill()
        proc.wait(timeout=10)
    finally:
        proc.kill()
        proc.wait(timeout=10)
    elapsed_s = float(line.split("/")[0])
    with (record / "telemetry.csv").open(newline="") as f:
        rows = list(csv.reader(f))
    assert len({len(r) for r in rows}) == 1  # whole rows only
    # Written at least every 0.5 s: of the time seen, at most about a second is missing.
    assert float(rows[-1][0]) >= elapsed_s - 1.0
    assert can.LogReader(str(record / "can.asc")) is not None


def test_a_stop_request_during_the_final_hold_ends_it_at_once(stiffen, tmp_path) -> None:
    settings = dataclasses.replace(stiffen.settings, hold_s=10.0)
    p = dataclasses.replace(stiffen, settings=settings)
    with open_scene("stiffen", prepared=p, record_dir=tmp_path) as run:
        c, clock = run.controller, run.rig.clock
        requested = {}

        def ask() -> None:
            requested["t"] = clock.now()
            c.request_stop("signal SIGINT", signal.SIGINT)

        # During the 10 s hold that follows the end of the scene.
        clock.call_at(clock.now() + p.check.duration_s + 3.0, ask)
        summary = run.run(handle_signals=False)
        ended = clock.now()
    assert summary["interrupted"]["signal"] == "SIGINT"
    stop = summary["transitions"][-1]
    assert stop["new"] == "READY" and "stopped and disabled" in stop["reason"]
    # Disabled at the next tick and IDLE confirmed by a heartbeat, not 7 s later.
    assert ended - requested["t"] < 1.0
    assert {n for n, s in axis_states_sent(tmp_path)[-3:] if s == AxisState.IDLE} == {1, 2, 3}
    assert _idle_confirmed(tmp_path) == {1, 2, 3}


def test_hold_and_timeouts_without_a_bound_are_refused(tmp_path, capsys) -> None:
    folder = tmp_path / "cfg"
    assert main(["config", "init", str(folder)]) == 0
    text = (folder / "controller.yaml").read_text()
    for old, new, key in (("hold_s: 0.2", "hold_s: 1.0e+9", "safety.stop.hold_s"),
                          ("enable_timeout_s: 1.0", "enable_timeout_s: 1.0e+9",
                           "loop.enable_timeout_s")):
        (folder / "controller.yaml").write_text(text.replace(old, new))
        capsys.readouterr()
        assert main(["run", "stiffen", "--dry-run", "--config-dir", str(folder)]) == 2
        err = capsys.readouterr().err
        assert key in err and "allowed:" in err and "docs/configuration.md" in err


# ---------------------------------------------------------------- 2. recordings


def test_two_runs_into_one_folder_cannot_both_record(tmp_path) -> None:
    with claim_record_dir(tmp_path / "rec"), \
            pytest.raises(InputError, match=r"another wristctl .* is recording"), \
            claim_record_dir(tmp_path / "rec", overwrite=True):
        pass
    assert (tmp_path / "rec" / LOCK_FILE).is_file()
    with claim_record_dir(tmp_path / "rec"):  # released with the first claim
        pass


def test_a_run_that_finished_meanwhile_is_not_overwritten(tmp_path, capsys) -> None:
    """The check before the claim passed; a recording appeared before the claim."""
    (tmp_path / "rec").mkdir()
    (tmp_path / "rec" / "summary.json").write_text("{}")
    with pytest.raises(InputError, match="already holds a recording"), \
            claim_record_dir(tmp_path / "rec"):
        pass


def test_a_claim_refused_before_anything_was_recorded_leaves_nothing(tmp_path) -> None:
    """A command refused after its claim (a bus that does not open, say) writes nothing:
    neither the folder the claim created nor its lock file stays; a recording that had
    begun stays whole."""
    record = tmp_path / "new" / "rec"
    with pytest.raises(InputError, match="refused"), claim_record_dir(record):
        raise InputError("refused")
    assert not (tmp_path / "new").exists()
    (tmp_path / "mine").mkdir()
    with pytest.raises(InputError, match="refused"), claim_record_dir(tmp_path / "mine"):
        raise InputError("refused")
    assert list((tmp_path / "mine").iterdir()) == []  # the user's folder stays, empty

    def record_then_fail() -> None:
        with claim_record_dir(record) as d:
            (d / "telemetry.csv").write_text("t_s\n0.0\n")
            raise InputError("late")

    with pytest.raises(InputError, match="late"):
        record_then_fail()
    assert (record / "telemetry.csv").read_text() == "t_s\n0.0\n"


@pytest.mark.parametrize(("file", "old", "new", "argv"), [
    ("sim.yaml", "max_step_s: 0.001", "max_step_s: 1.0e-12", ["run", "stiffen"]),
    ("sim.yaml", "max_step_s: 0.001", "max_step_s: 1.0e-12", ["calibrate", "zero"]),
    ("sim.yaml", "max_step_s: 0.001", "max_step_s: 1.0e-12", ["calibrate", "sweep"]),
    ("calibration.yaml", "capstan_amplitude_rad: 1.9 ", "capstan_amplitude_rad: 2.5 ",
     ["calibrate", "sweep"]),
])
def test_a_refused_recording_command_prints_its_error_and_writes_nothing(
        file, old, new, argv, tmp_path, capsys) -> None:
    """Every file is read (and refused) before the line naming the files in use, the
    claim of the record folder and the first frame."""
    folder = _config_dir(tmp_path)
    _edit(folder / file, old, new)
    record = tmp_path / "rec"
    capsys.readouterr()
    assert main([*argv, "--record", str(record), "--config-dir", str(folder)]) == 2
    lines = [ln for ln in capsys.readouterr().err.splitlines()
             if "planning the sweep grid" not in ln]  # a progress line before minutes of work
    assert len(lines) == 1 and ": error: " in lines[0] and "configuration:" not in lines[0]
    assert not record.exists()


# -------------------------------------------------------------------- 3. Ctrl-C


def test_a_signal_inside_a_compiled_call_takes_effect_after_it() -> None:
    finished = []

    def compiled_like() -> int:
        signal.raise_signal(signal.SIGINT)  # the handler runs here, inside the call
        finished.append(True)
        return 7

    with signals_interrupt():
        with pytest.raises(SignalInterrupt) as info:
            deferring(compiled_like)()
        assert finished == [True]  # the call was not cut off
        assert info.value.exit_code == 130
        with pytest.raises(SignalInterrupt):  # outside a compiled call: at once
            compiled_like()
        assert finished == [True]


def test_sigterm_during_a_computation_exits_143_with_one_line(tmp_path) -> None:
    proc = _start(["workspace", "--points", "400"])
    try:
        _wait_for(proc, r"\(\d+/400\)")
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
        proc.wait(timeout=10)
    assert proc.returncode == 143
    assert "interrupted by SIGTERM" in err and "Traceback" not in err


def test_ctrl_c_at_seeded_random_moments_of_a_computation_exits_130(tmp_path) -> None:
    """Wherever a SIGINT lands in `workspace` (inside a compiled solve, between two, in
    the progress output) the command ends 130 with one line, never numba's SystemError.
    The moments, counted from the first progress line, are seeded."""
    rng = random.Random(25)
    for delay in (0.0, *(rng.uniform(0.0, 0.4) for _ in range(2))):
        proc = _start(["workspace", "--points", "1000"])
        try:
            _wait_for(proc, r"\(\d+/1000\)")
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=delay)  # where the signal lands; 1000 points take minutes
            proc.send_signal(signal.SIGINT)
            _, err = proc.communicate(timeout=120)
        finally:
            proc.kill()
            proc.wait(timeout=10)
        assert proc.returncode == 130, (delay, err[-2000:])
        assert "Traceback" not in err and "SystemError" not in err, (delay, err[-2000:])
        assert "interrupted by SIGINT" in err


_CHILD = """
import importlib.abc, os, runpy, signal, sys
sys.argv = ["wristctl", "config", "path"]
if sys.argv[0] and "{when}" == "loading":  # the signal arrives while the CLI is imported
    class Signal(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path, target=None):
            if name == "wristctl.cli":
                os.kill(os.getpid(), signal.SIGINT)
            return None
    sys.meta_path.insert(0, Signal())
else:  # the signal arrives once the command has returned, on the way out
    import wristctl.cli as cli
    inner = cli.main
    def main(argv=None):
        code = inner(argv)
        os.kill(os.getpid(), signal.SIGTERM)
        return code
    cli.main = main
runpy.run_module("wristctl", run_name="__main__")
"""


@pytest.mark.parametrize(("when", "code"), [("loading", 130), ("leaving", 143)])
def test_a_signal_before_or_after_the_command_is_one_line_too(when, code) -> None:
    """Outside the command's own handlers (the modules loading, the process leaving) a
    stop signal is the shell's 128 + n with one line, not a KeyboardInterrupt
    traceback or a silent kill."""
    proc = subprocess.run([sys.executable, "-c", _CHILD.replace("{when}", when)],
                          capture_output=True, text=True, env=_env(), timeout=120)
    assert proc.returncode == code, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    assert f"wristctl: interrupted by {signal.Signals(code - 128).name}" in proc.stderr
    if when == "leaving":
        assert "wrist.yaml" in proc.stdout  # what the command printed is all there


def test_an_interrupt_while_enabling_prints_its_summary(stiffen, tmp_path, capsys) -> None:
    with open_scene("stiffen", prepared=stiffen, record_dir=tmp_path) as run:
        run.controller.request_stop("signal SIGTERM", signal.SIGTERM)
        summary = run.run()
    assert summary["ticks"] == 0
    print_summary(summary)
    out = capsys.readouterr().out
    assert "INTERRUPTED by SIGTERM" in out and "overruns 0" in out
    # A run that ends before its first dwell does: the dwell metric says why it is empty.
    summary["tracking_error_deg"] = {"rms": 0.1, "max": 0.2, "max_at_dwell": None,
                                     "at_dwell": [], "samples": 3, "twist_max_abs": 0.0}
    print_summary(summary)
    assert "max at dwell none (no dwell completed)" in capsys.readouterr().out


# ---------------------------------------------------- 5. configuration fallbacks


def test_a_config_folder_that_is_not_there_is_refused(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setenv("WRISTCTL_CONFIG_DIR", str(tmp_path / "missing"))
    assert main(["run", "stiffen", "--dry-run"]) == 2
    assert "WRISTCTL_CONFIG_DIR" in capsys.readouterr().err


@pytest.mark.parametrize("case", ["folder", "loop"])
def test_a_config_entry_that_is_not_a_file_is_refused(case, tmp_path, capsys) -> None:
    folder = tmp_path / "cfg"
    (folder / "scenes").mkdir(parents=True)
    if case == "folder":
        (folder / "wrist.yaml").mkdir()
        argv, name = ["run", "stiffen", "--dry-run"], "wrist.yaml"
    else:
        (folder / "scenes" / "square.yaml").symlink_to("other.yaml")
        (folder / "scenes" / "other.yaml").symlink_to("square.yaml")
        argv, name = ["run", "square", "--dry-run"], "square.yaml"
    assert main([*argv, "--config-dir", str(folder)]) == 2
    err = capsys.readouterr().err
    assert name in err and "not a configuration file" in err


# ----------------------------------------------------------- 8. numbers we print


@pytest.mark.parametrize("argv", [
    ["statics", "--wrench", "0.1", "0", "0", "0", "-3.5e-05", "0", "--json"],
    ["ik", "--tilt-deg", "-1e-3", "5", "--level", "0.5", "--json"],
])
def test_numbers_in_exponent_form_are_values(argv, capsys) -> None:
    assert main(argv) == 0
    json.loads(capsys.readouterr().out)


@pytest.mark.parametrize(("fault", "phrase"), [("-1:silence:M1", "AFTER_S must be a time"),
                                               ("inf:silence:M1", "AFTER_S must be a time")])
def test_fault_times_are_read_and_bounded(fault, phrase, capsys) -> None:
    with pytest.raises(SystemExit) as exited:
        main(["sim", "--fault", fault])
    assert exited.value.code == 2
    err = capsys.readouterr().err
    assert phrase in err and "expected one argument" not in err


# ------------------------------------------------------ 4. bounds on every setting


def _config_dir(tmp_path: Path) -> Path:
    folder = tmp_path / "cfg"
    assert main(["config", "init", str(folder)]) == 0
    return folder


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new))


@pytest.mark.parametrize(("file", "old", "new", "key", "argv"), [
    ("sim.yaml", "max_step_s: 0.001", "max_step_s: 1.0e-12", "odrive.max_step_s",
     ["run", "stiffen"]),
    ("calibration.yaml", "  dwell_s: 1.0", "  dwell_s: 1.0e+9", "sweep.dwell_s",
     ["calibrate", "sweep", "--record", "REC"]),
    ("scenes/cone.yaml", "cycles: 3.0", "cycles: 1.0e+9", "pattern.cycles",
     ["run", "cone", "--dry-run"]),
    ("wrist.yaml", "capstan_radius_m: 0.01", "capstan_radius_m: 10",
     "transmission.capstan_radius_m", ["run", "stiffen", "--dry-run"]),
    ("wrist.yaml", "capstan_radius_m: 0.01", "capstan_radius_m: 1000",
     "transmission.capstan_radius_m", ["run", "stiffen", "--dry-run"]),
    # A move Ruckig cannot plan (longer than its ~7.6e3 s): refused at load.
    ("controller.yaml", "tilt: {max_velocity: 0.5,", "tilt: {max_velocity: 1.0e-6,",
     "trajectory.task.tilt.max_velocity", ["run", "square", "--dry-run"]),
    ("controller.yaml", "max_acceleration: 2.5,", "max_acceleration: 1.0e-9,",
     "trajectory.task.tilt.max_acceleration", ["run", "square", "--dry-run"]),
    ("controller.yaml", "M3: {max_velocity: 0.004,", "M3: {max_velocity: 1.0e-9,",
     "trajectory.motors.M3.max_velocity", ["run", "stiffen", "--dry-run"]),
])
def test_a_value_beyond_its_range_is_exit_2_naming_key_and_range(file, old, new, key, argv,
                                                                  tmp_path, capsys) -> None:
    folder = _config_dir(tmp_path)
    _edit(folder / file, old, new)
    argv = [str(tmp_path / "rec") if a == "REC" else a for a in argv]
    capsys.readouterr()
    assert main([*argv, "--config-dir", str(folder)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err  # not after the line naming the files in use
    assert "Traceback" not in err and ": error: " in err
    assert key in err and "allowed:" in err
    assert not (tmp_path / "rec").exists()


def test_a_move_ruckig_cannot_plan_names_the_limit_to_raise(tmp_path) -> None:
    """Within the ranges a move may still be too long for Ruckig (a stiffness jump of
    1e8 N/m): the error names the scene key and the controller.yaml limit."""
    from wristctl.control.plan import build_segments, plan_move
    from wristctl.control.settings import load_controller_settings
    from wristctl.errors import ConfigError
    from wristctl.scenes import load_scene, resolve_limits

    text = (Path(SRC).parent / "config" / "scenes" / "square.yaml").read_text()
    path = tmp_path / "square.yaml"
    path.write_text(text.replace("250.0", "100000000.0", 1))
    scene = resolve_limits(load_scene(path), lambda azimuth, k: 0.4)
    limits = load_controller_settings().task_limits
    with pytest.raises(ConfigError) as info:
        plan_move(build_segments(scene)[1], limits, [0.0, 0.0, 250.0])
    assert info.value.key == "waypoints[0].stiffness_N_per_m"
    assert "controller.yaml: trajectory.task.stiffness" in info.value.problem
    assert "docs/configuration.md" in info.value.problem


def test_an_unusual_capstan_radius_is_read_with_a_warning(tmp_path, capsys) -> None:
    folder = _config_dir(tmp_path)
    _edit(folder / "wrist.yaml", "capstan_radius_m: 0.01", "capstan_radius_m: 0.1")
    capsys.readouterr()
    assert main(["run", "stiffen", "--dry-run", "--config-dir", str(folder)]) == 0
    err = capsys.readouterr().err
    assert "warning:" in err and "transmission.capstan_radius_m" in err and "unusual" in err


def test_workspace_points_are_bounded(capsys) -> None:
    assert main(["workspace", "--points", "1000000"]) == 2
    assert "between 2 and 1000" in capsys.readouterr().err


def test_a_scene_mounted_at_100_g_names_the_mount(tmp_path, capsys) -> None:
    scene = tmp_path / "heavy.yaml"
    text = (Path(SRC).parent / "config" / "scenes" / "stiffen.yaml").read_text()
    scene.write_text(text + "\nmount: {gravity_m_s2: [0, 0, -981.0]}\n")
    assert main(["run", str(scene), "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert "mount.gravity_m_s2" in err and "3 g" in err


# ------------------------------------------------ 6, 7. input that was accepted


def _recording(tmp_path: Path) -> Path:
    from test_calibration_inputs import synthetic_columns, write_recording

    return write_recording(tmp_path / "sweep", synthetic_columns(9))


def test_fit_on_a_binary_telemetry_is_one_line(tmp_path, capsys) -> None:
    rec = _recording(tmp_path)
    (rec / "telemetry.csv").write_bytes(b"t_s,state\n\xff\xfe\x00\x01" * 50)
    assert main(["calibrate", "fit", str(rec), "--out", str(tmp_path / "c.yaml")]) == 2
    err = capsys.readouterr().err.strip()
    assert "not a text CSV" in err and len(err.splitlines()) == 1


def test_fit_reads_a_recording_whose_last_row_was_cut(tmp_path, capsys) -> None:
    rec = _recording(tmp_path)
    path = rec / "telemetry.csv"
    text = path.read_text()
    path.write_text(text[:len(text) - len(text.splitlines()[-1]) // 2 - 2])
    assert main(["calibrate", "fit", str(rec), "--out", str(tmp_path / "c.yaml")]) == 0
    err = capsys.readouterr().err
    assert "cut short" in err and "no pose" not in err


def test_fit_without_a_summary_cannot_tell_and_says_so(tmp_path, capsys) -> None:
    rec = _recording(tmp_path)
    (rec / "summary.json").unlink()
    out = tmp_path / "c.yaml"
    assert main(["calibrate", "fit", str(rec), "--out", str(out)]) == 2
    assert "cannot tell whether it is complete" in capsys.readouterr().err
    assert not out.exists()
    assert main(["calibrate", "fit", str(rec), "--out", str(out), "--allow-partial"]) == 0


def test_fit_refuses_non_unit_quaternions_in_a_recording(tmp_path, capsys) -> None:
    from test_calibration_inputs import synthetic_columns, write_recording

    cols = synthetic_columns(9)
    cols["palm_qw"] = cols["palm_qw"] * 1.5
    rec = write_recording(tmp_path / "sweep", cols)
    assert main(["calibrate", "fit", str(rec), "--out", str(tmp_path / "c.yaml")]) == 2
    assert "not unit" in capsys.readouterr().err


@pytest.mark.parametrize(("argv", "phrase"), [
    (["statics", "--plot", "x.foo"], "unknown file type '.foo'"),
    (["statics", "--plot", "EXISTING"], "exists; choose another name, or add --overwrite"),
    (["paper", "--plot", "EXISTING"], "is a file; name a folder"),
    (["run", "stiffen", "--pose-udp", ":abc"], "expected HOST:PORT"),
    (["run", "stiffen", "--pose-udp", "127.0.0.1:5005"], "brings its own motion capture"),
])
def test_outputs_and_addresses_are_checked_before_the_work(argv, phrase, tmp_path,
                                                           capsys) -> None:
    existing = tmp_path / "old.png"
    existing.write_bytes(b"an image")
    argv = [str(existing) if a == "EXISTING" else a for a in argv]
    try:
        code = main(argv)
    except SystemExit as exited:  # argparse's own errors
        code = exited.code
    assert code == 2
    assert phrase in capsys.readouterr().err
    assert existing.read_bytes() == b"an image"


class _BrokenBus(can.BusABC):
    """A bus whose receive fails as udp_multicast's does on a malformed datagram."""

    def __init__(self) -> None:
        self.channel_info = "udp_multicast 239.0.0.1"
        super().__init__(channel=None)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Frames leave."""

    def _recv_internal(self, timeout: float | None):
        raise can.CanOperationError("could not unpack the datagram")


def test_a_bus_receive_error_is_a_communication_error_naming_the_bus() -> None:
    from wristctl.canbus.driver import MotorDriver
    from wristctl.config.motors import load_motors_config
    from wristctl.errors import CommunicationError

    with _BrokenBus() as bus:
        driver = MotorDriver(bus, load_motors_config())
        with pytest.raises(CommunicationError, match=r"udp_multicast 239\.0\.0\.1: could not"):
            driver.poll()


# ---------------------------------------------------------- 9. messages


def test_a_drive_reporting_every_error_makes_a_short_line() -> None:
    from wristctl.canbus.odrive import describe_errors
    from wristctl.control.checks import first_errors

    every = describe_errors(0xFFFFFFFF)
    assert len(every) > 1000
    short = first_errors(every)
    assert len(short) < 300 and short.endswith("more")


def test_a_sweep_beyond_the_motor_range_names_the_key(tmp_path, capsys) -> None:
    folder = _config_dir(tmp_path)
    _edit(folder / "calibration.yaml", "capstan_amplitude_rad: 1.9 ", "capstan_amplitude_rad: 3.1 ")
    capsys.readouterr()
    code = main(["calibrate", "sweep", "--record", str(tmp_path / "rec"), "--config-dir",
                 str(folder)])
    assert code == 2
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert "sweep.capstan_amplitude_rad" in line and "motor range M1" in line
    assert "allowed: < 2.96706 rad (170 deg)" in line
    assert not (tmp_path / "rec").exists()


def test_a_virtual_bus_with_no_answer_says_where_it_came_from_and_why(monkeypatch,
                                                                      capsys) -> None:
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", f"edges-{os.getpid()}")
    assert main(["bus-check", "--listen-s", "0.05"]) == 1
    err = capsys.readouterr().err
    assert "interface from the CAN_INTERFACE environment variable" in err
    assert "inside one process" in err and "udp_multicast" in err
