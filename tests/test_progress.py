"""Progress on stderr: a rewritten line on a terminal, throttled whole lines elsewhere,
and every long command shows it at once."""

from __future__ import annotations

import io
import json
import re

import yaml

from wristctl.cli import main
from wristctl.progress import ProgressLine, SceneProgress


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_off_a_terminal_lines_are_throttled_whole_and_the_last_state_kept() -> None:
    out, clock = io.StringIO(), _Clock()
    line = ProgressLine(out, interval_s=5.0, clock=clock, tty=False)
    for k in range(12):  # one update per second
        line.update(f"step {k}")
        clock.t += 1.0
    line.close()
    assert out.getvalue() == "step 0\nstep 5\nstep 10\nstep 11\n"


def test_on_a_terminal_the_line_is_rewritten_in_place() -> None:
    out = io.StringIO()
    line = SceneProgress(out, tty=True)
    line(1.0, 14.0, "RUNNING")
    line(2.0, 14.0, "STOP")
    line.note("a note")
    assert out.getvalue() == ("\r     1.0 /   14.0 s  RUNNING\r     2.0 /   14.0 s  STOP   \n"
                              "a note\n")
    line.close()
    assert out.getvalue().endswith("a note\n")


def test_a_nested_line_starts_below_an_open_terminal_line() -> None:
    out = io.StringIO()
    outer = ProgressLine(out, tty=True)
    outer.update("workspace 1/13")
    ProgressLine(out, tty=True).note("building the IK table")
    outer.update("workspace 2/13")
    outer.close()
    assert out.getvalue() == ("\rworkspace 1/13\nbuilding the IK table\n"
                              "\rworkspace 2/13\n")


def test_the_table_build_says_first_that_it_builds_once_and_where_it_caches(
        tmp_path, capsys) -> None:
    from wristctl.kinematics import ActuationMap
    from wristctl.kinematics.table import KinematicsTable, TableResolution
    from wristctl.statics import WristModel

    model = WristModel.from_config()
    KinematicsTable.load_or_build(model, ActuationMap.from_config(model.config),
                                  resolution=TableResolution(3, 3), directory=tmp_path,
                                  tilt_limit_rad=0.1, progress=True)
    err = capsys.readouterr().err
    first = err.splitlines()[0]
    assert first.startswith("building the IK table (3 x 3 x 3) for this configuration, once")
    assert f"cached as {tmp_path}" in first
    assert "\r" not in err and "building IK table: 9/9 grid points" in err


def test_workspace_shows_progress_on_stderr_without_carriage_returns(capsys) -> None:
    assert main(["workspace", "--points", "2", "--max-tilt-deg", "10", "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["kind"] == "tradeoff"
    assert captured.err.startswith("stiffness range about x: tilt 0.0 deg (1/2)\n")
    assert "\r" not in captured.err


def test_calibrate_sweep_json_shows_progress_on_stderr(tmp_path, capsys) -> None:
    from wristctl.paths import default_config_file

    doc = yaml.safe_load(default_config_file("calibration.yaml").read_text(encoding="utf-8"))
    doc["sweep"].update(grid_points=1, m3_levels_m=[0.002], dwell_s=0.3)
    settings = tmp_path / "calibration.yaml"
    settings.write_text(yaml.safe_dump(doc), encoding="utf-8")
    assert main(["calibrate", "sweep", "--json", "--settings", str(settings),
                 "--record", str(tmp_path / "sweep")]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["faults"] == []
    lines = captured.err.splitlines()
    assert lines and "\r" not in captured.err
    # The plan is checked before the line naming the files the motion reads.
    assert lines[0] == "  planning the sweep grid and checking it offline"
    assert lines[1].startswith("wristctl calibrate sweep: configuration: ")
    lines = lines[1:]
    assert len(lines) >= 2
    assert all(re.fullmatch(r" +[\d.]+ / +[\d.]+ s  [A-Z]+", text) for text in lines[1:])


def test_calibrate_zero_json_reports_its_phases_on_stderr(capsys) -> None:
    assert main(["calibrate", "zero", "--json"]) == 0
    captured = capsys.readouterr()
    assert set(json.loads(captured.out)["offsets"]) == {"M1", "M2", "M3"}
    first, second = captured.err.splitlines()[:2]
    assert first.startswith("wristctl calibrate zero: configuration: ")
    assert second.startswith("  enabling the drives")
    assert "  M3: backing off until |Iq|" in captured.err


def test_ik_linear_says_it_fits_first(capsys) -> None:
    assert main(["ik", "--tilt-deg", "5", "0", "--stiffness", "300", "--method", "linear",
                 "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["method"] == "linear"
    assert captured.err == "wristctl ik: fitting the linear method on the statics (a few seconds)\n"
