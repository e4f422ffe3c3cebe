"""Bad input at the edges gets a one-line error naming what is wrong.

Each case was a traceback (or silently accepted) before: a non-UTF-8 YAML file, CAN
interfaces python-can knows but cannot open here, reStructuredText in ``--help``.
"""

from __future__ import annotations

import pytest

from wristctl.cli import main


@pytest.fixture
def no_can_config(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    """python-can sees no interface from the environment or a ./can.ini."""
    for var in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.chdir(tmp_path)


def _error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    return err


def test_a_non_utf8_yaml_file_is_a_config_error_naming_the_line(tmp_path, capsys) -> None:
    scene = tmp_path / "latin1.yaml"
    scene.write_bytes(b"name: x\n# caf\xe9\nspace: task\n")
    assert main(["run", str(scene), "--dry-run"]) == 2
    err = _error(capsys)
    assert "latin1.yaml" in err and "not UTF-8" in err and "line 2" in err
    assert main(["statics", "--config", str(scene)]) == 2
    assert "not UTF-8" in _error(capsys)


@pytest.mark.usefixtures("no_can_config")
@pytest.mark.parametrize(("options", "needs"), [
    (["--interface", "kvaser"], "needs channel: give --channel"),
    (["--interface", "socketcand"], "needs channel, host, port: give --channel and set "
                                    "host, port in python-can's configuration"),
])
def test_an_interface_missing_arguments_names_them(options, needs, capsys) -> None:
    assert main(["bus-check", "--listen-s", "0.01", *options]) == 2
    assert needs in _error(capsys)


@pytest.mark.usefixtures("no_can_config")
def test_an_interface_whose_library_is_missing_is_a_communication_error(capsys) -> None:
    # kvaser without Kvaser's canlib fails inside python-can (a NameError here).
    assert main(["bus-check", "--listen-s", "0.01", "--interface", "kvaser",
                 "--channel", "0"]) == 1
    assert "CommunicationError: cannot open CAN bus kvaser:0" in _error(capsys)


def test_bus_check_help_is_plain_text(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["bus-check", "--help"])
    out = capsys.readouterr().out
    assert "Get_Error" in out
    for markup in ("``", ":class:", ":func:", ":mod:"):
        assert markup not in out


def test_workspace_tilt_options_are_range_checked(capsys) -> None:
    assert main_exit(["workspace", "--max-tilt-deg", "1000"]) == 2
    assert "--max-tilt-deg: expected a tilt in (0, 90) deg, got '1000'" in _error(capsys)
    assert main(["workspace", "--tilt-deg", "1000", "0"]) == 2
    assert "tilts by 1000 deg; allowed: below 180 deg" in _error(capsys)


def main_exit(argv: list[str]) -> int:
    """Exit status of ``main`` for arguments argparse itself refuses."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def _motors_without(tmp_path, name: str):
    from wristctl.paths import default_config_file

    text = default_config_file("motors.yaml").read_text(encoding="utf-8")
    start = text.index(f"  # {name}:")
    rest = text.find("  # M", start + 1)
    path = tmp_path / f"no-{name}.yaml"
    path.write_text(text[:start] + (text[rest:] if rest > 0 else ""), encoding="utf-8")
    return path


def test_ik_and_sim_name_the_motor_a_motors_file_lacks(tmp_path, capsys) -> None:
    no_m3 = _motors_without(tmp_path, "M3")
    assert main(["ik", "--tilt-deg", "5", "0", "--stiffness", "800",
                 "--motors", str(no_m3)]) == 2
    err = _error(capsys)
    assert "no-M3.yaml: motors: no drive for M3" in err and "--no-motor-limits" in err
    assert main(["sim", "--interface", "virtual", "--channel", f"edges-{tmp_path.name}",
                 "--motors", str(no_m3), "--duration", "0.01"]) == 2
    assert "no drive for M3: the wrist's transmission needs drives named" in _error(capsys)


_POSE = ("pose_t_s,palm_px_m,palm_py_m,palm_pz_m,palm_qw,palm_qx,palm_qy,palm_qz")


@pytest.mark.parametrize("mount", ['{"gravity_m_s2": "abc"}', '{"gravity_m_s2": [1, "x", 2]}',
                                   '{"gravity_m_s2": {"a": 1}}', "[1, 2]"])
def test_a_bad_gravity_in_summary_json_is_bad_input(tmp_path, mount, capsys) -> None:
    rec = tmp_path / "rec"
    rec.mkdir()
    rows = [f"{0.01 * i},0,1,0,0,0,0,0,0,0.03,1,0,0,0" for i in range(5)]
    (rec / "telemetry.csv").write_text(
        f"t_s,segment,dwell,fb_m1_rad,fb_m2_rad,fb_m3_m,{_POSE}\n" + "\n".join(rows) + "\n")
    (rec / "summary.json").write_text(f'{{"mount": {mount}}}' if mount[0] == "{" else mount)
    assert main(["calibrate", "fit", str(rec), "--out", str(tmp_path / "cal.yaml")]) == 2
    err = _error(capsys)
    assert "summary.json" in err and "error:" in err
    assert ("mount.gravity_m_s2 must be 3 finite numbers" in err
            or "expected a JSON object" in err)


def _scene_file(tmp_path, name: str, old: str, new: str):
    from wristctl.paths import default_config_dir

    text = (default_config_dir() / "scenes" / f"{name}.yaml").read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / f"{name}-edited.yaml"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    return path


@pytest.mark.parametrize(("name", "old", "new", "named"), [
    # 1e8 N/m made Ruckig fail with "-101 is not a valid Result" (a traceback).
    # A limit waypoint at an unreachable stiffness has no limit tilt to go to.
    ("square", "250.0", "100000000.0",
     "waypoint 1 (waypoints[1].limit_azimuth_deg = 0 deg, waypoints[0].stiffness_N_per_m = "
     "1e+08 N/m)"),
    ("stiffen", "m3_mm: 8.4", "m3_mm: 84000.0",
     "waypoints[4].m3_mm = 84000 mm needs M3 = 84000 mm; allowed [-10, 13] mm"),
    ("cone", "amplitude_mm: 8.0", "amplitude_mm: 80.0",
     "pattern.amplitude_mm = 80 mm needs M1 = 458.366 deg; allowed [-170, 170] deg"),
])
def test_an_unreachable_waypoint_is_named_with_the_value_written(tmp_path, name, old, new,
                                                                 named, capsys) -> None:
    scene = _scene_file(tmp_path, name, old, new)
    assert main(["run", str(scene), "--dry-run"]) == 1
    err = _error(capsys)
    assert "UnreachableTarget" in err and f"{scene}" in err and named in err


def test_ruckig_failures_name_the_axis_and_the_scene_key(tmp_path) -> None:
    from wristctl.control.plan import build_segments, plan_move
    from wristctl.errors import ConfigError
    from wristctl.scenes import load_scene
    from wristctl.trajectory import AxisLimits, TrajectoryError, plan

    limits = AxisLimits((1.0, 1.0, 1.0), (10.0, 10.0, 10.0), (100.0, 100.0, 100.0))
    with pytest.raises(TrajectoryError, match="ErrorTrajectoryDuration") as info:
        plan(limits, [0.0, 0.0, 0.0], [0.0, 0.0, 1e5])  # -101 in ruckig's enum gap
    assert info.value.axis == 2 and "needs at least 1e+05 s" in str(info.value)
    # The edited square keeps its limit waypoints; their tilt does not matter here.
    from wristctl.scenes import resolve_limits

    scene = resolve_limits(load_scene(_scene_file(tmp_path, "square", "250.0", "100000000.0")),
                           lambda azimuth, k: 0.4)
    first = build_segments(scene)[1]  # inherits its stiffness from waypoint 0
    with pytest.raises(ConfigError) as info:
        plan_move(first, limits, [0.0, 0.0, 250.0])
    assert info.value.key == "waypoints[0].stiffness_N_per_m"
    assert info.value.problem.startswith("1e+08 N/m cannot be reached by a planned move")


def test_a_quaternion_near_unit_norm_is_normalised_with_a_note(capsys) -> None:
    # cos/sin of 5 deg to four decimals: norm 1.0000 +- 1e-4, refused before.
    assert main(["ik", "--quat", "0.9962", "0.0872", "0", "0", "--stiffness", "300",
                 "--json"]) == 0
    captured = capsys.readouterr()
    assert ("wristctl ik: note: --quat had norm 1.00000914; normalised to (w, x, y, z)"
            in captured.err)
    assert '"method": "exact"' in captured.out
    assert main(["ik", "--quat", "0.99", "0.0872", "0", "0", "--stiffness", "300"]) == 2
    err = _error(capsys)
    assert "has norm 0.993833; allowed: a unit quaternion (w, x, y, z), |norm - 1| <= 0.001" \
        in err


def test_a_mocap_quaternion_off_unit_norm_names_the_tolerance(tmp_path) -> None:
    from wristctl.errors import ConfigError
    from wristctl.pose import CsvPoseSource

    path = tmp_path / "mocap.csv"
    path.write_text("t,px,py,pz,qw,qx,qy,qz\n0.0,0,0,0.03,1.0004,0,0,0\n"
                    "0.1,0,0,0.03,1.01,0,0,0\n")
    with pytest.raises(ConfigError, match=r"got norm 1\.01 \(allowed \|norm - 1\| <= 0\.001"):
        CsvPoseSource(path)


def test_sim_pose_csv_is_new_and_on_the_runs_time_base(tmp_path, capsys) -> None:
    import struct
    import threading

    import can

    from wristctl.canbus.odrive import commands
    from wristctl.pose import CsvPoseSource

    channel = f"edges-pose-{tmp_path.name}"
    csv_path = tmp_path / "poses.csv"
    csv_path.write_text("an earlier run\n")
    assert main(["sim", "--interface", "virtual", "--channel", channel,
                 "--pose-csv", str(csv_path), "--duration", "0.1"]) == 2
    assert "poses.csv exists; pass --overwrite to replace it" in _error(capsys)
    assert csv_path.read_text() == "an earlier run\n"
    result: list[int] = []
    with can.Bus(interface="virtual", channel=channel) as host:
        server = threading.Thread(target=lambda: result.append(main([
            "sim", "--interface", "virtual", "--channel", channel, "--duration", "1.5",
            "--pose-csv", str(csv_path), "--overwrite"])))
        server.start()
        try:
            heartbeat = None
            for _ in range(400):  # bounded: at most 400 x 5 ms; the sim is up once it beats
                msg = host.recv(timeout=0.005)
                if msg is not None and msg.arbitration_id == 1 << 5 | 0x01:
                    heartbeat = msg
                    break
            assert heartbeat is not None
            # The run starts now: its first command is the time base of the pose file.
            host.send(commands.encode_clear_errors(1))
            host.send(can.Message(arbitration_id=1 << 5 | 0x07, data=struct.pack("<I", 8),
                                  is_extended_id=False))
        finally:
            server.join(timeout=10.0)
    assert not server.is_alive() and result == [0]
    poses = CsvPoseSource(csv_path)
    t = [s.t for s in poses]
    assert len(t) > 5 and t[0] >= 0.0 and t[-1] < 1.5  # not the host's perf_counter
