"""Motion capture through libmotioncapture: the offset maths, the ``mocap:`` section,
the source on the library's mock backend, and ``wristctl pose``."""

from __future__ import annotations

import json
import math
import re
import socket
from pathlib import Path

import numpy as np
import pytest
import yaml

from wristctl.cli import main
from wristctl.errors import ConfigError, UsageError
from wristctl.mocap import (
    check_bounds,
    compose,
    load_mocap_config,
    palm_in_forearm,
    parse_mocap_options,
    quaternion_wxyz_from_mocap,
    relative,
)
from wristctl.paths import default_config_file
from wristctl.pose import CsvPoseSource, PoseSample, write_pose_csv
from wristctl.statics.rotations import quaternion_from_tilt

motioncapture = pytest.importorskip("motioncapture", reason="needs wristctl[mocap]")

# The library carries single-precision values: poses agree to float32 resolution
# (2^-24 relative) times the metre-scale of the positions, with margin.
F32_TOL = 1e-6


def _random_pose(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    q = rng.normal(size=4)
    return rng.normal(scale=0.2, size=3), q / np.linalg.norm(q)


def _same_rotation(q: np.ndarray, r: np.ndarray, tol: float) -> bool:
    return abs(abs(float(np.dot(q, r))) - 1.0) <= tol


def test_relative_undoes_compose() -> None:
    rng = np.random.default_rng(7)
    for _ in range(50):
        a, b = _random_pose(rng), _random_pose(rng)
        p, q = relative(*a, *compose(*a, *b))
        assert np.allclose(p, b[0], atol=1e-12) and _same_rotation(q, b[1], 1e-12)


def test_palm_in_forearm_removes_both_offsets() -> None:
    rng = np.random.default_rng(11)
    for _ in range(50):
        forearm = _random_pose(rng)  # the README forearm frame in the capture world
        truth = (rng.normal(scale=0.01, size=3) + np.array([0.0, 0.0, 0.03]),
                 quaternion_from_tilt(*rng.normal(scale=0.3, size=2)))
        off_f, off_p = _random_pose(rng), _random_pose(rng)
        palm = compose(*forearm, *truth)
        # the tracked bodies: README frame = body ∘ offset, so body = frame ∘ offset⁻¹
        inv_f = relative(*off_f, np.zeros(3), np.array([1.0, 0, 0, 0]))
        inv_p = relative(*off_p, np.zeros(3), np.array([1.0, 0, 0, 0]))
        body_f, body_p = compose(*forearm, *inv_f), compose(*palm, *inv_p)
        p, q = palm_in_forearm(body_f, body_p, off_f, off_p)
        assert np.allclose(p, truth[0], atol=1e-12)
        assert _same_rotation(q, truth[1], 1e-12) and q[0] >= 0.0


def test_pose_maths_refuses_bad_shapes_and_non_unit_quaternions() -> None:
    with pytest.raises(ValueError, match=r"p_a must have shape \(3,\)"):
        compose([0, 0], [1, 0, 0, 0], [0, 0, 0], [1, 0, 0, 0])
    with pytest.raises(ValueError, match="q_b must be a unit quaternion"):
        relative([0, 0, 0], [1, 0, 0, 0], [0, 0, 0], [2, 0, 0, 0])


def test_libmotioncapture_quaternions_are_read_w_x_y_z_by_name() -> None:
    # Distinct components: Eigen stores (x, y, z, w); the attributes are unambiguous.
    mc = motioncapture.connect("mock", {"rigid_bodies": "b(0,0,0,0.1,0.2,0.4,0.8888194)"})
    mc.waitForNextFrame()
    q = quaternion_wxyz_from_mocap(mc.rigidBodies["b"].rotation)
    assert np.allclose(q, (0.1, 0.2, 0.4, 0.8888194), atol=F32_TOL)


def _config(tmp_path: Path, **changes) -> Path:
    doc = yaml.safe_load(default_config_file("mocap.yaml").read_text())
    for dotted, value in changes.items():
        node = doc["mocap"]
        *parents, leaf = dotted.split("__")
        for k in parents:
            node = node[k]
        node[leaf] = value
    path = tmp_path / "mocap.yaml"
    path.write_text(yaml.safe_dump(doc), encoding="utf-8")
    return path


@pytest.mark.parametrize(("changes", "match"), [
    ({"palm__offset_quaternion_wxyz": [1, 1, 0, 0]}, r"mocap\.palm\.offset_quaternion_wxyz.*unit"),
    ({"palm__body": "forearm"}, r"mocap\.palm\.body.*must differ"),
    ({"min_rate_hz": 0}, r"mocap\.min_rate_hz.*> 0"),
    ({"bounds__max_tilt_deg": 200}, r"mocap\.bounds\.max_tilt_deg.*<= 180"),
    ({"forearm__offset_position_m": [0, 0]}, r"mocap\.forearm\.offset_position_m.*3 numbers"),
    ({"rate": 60}, r"mocap\.rate.*unknown key"),
])
def test_the_mocap_section_is_validated_naming_the_key(tmp_path: Path, changes: dict,
                                                       match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        load_mocap_config(_config(tmp_path, **changes))


def test_bounds_name_what_is_impossible() -> None:
    cfg = load_mocap_config()
    assert check_bounds([0, 0, 0.03], [1, 0, 0, 0], cfg) is None
    assert "mm from the forearm's" in check_bounds([0, 0, 0.2], [1, 0, 0, 0], cfg)
    assert "palm tilt 90.0 deg" in check_bounds([0, 0, 0.03], quaternion_from_tilt(math.pi / 2,
                                                                                  0.0), cfg)


def test_mocap_options() -> None:
    assert parse_mocap_options("vicon:10.0.0.2", []) == ("vicon", {"hostname": "10.0.0.2"})
    assert parse_mocap_options("mock", ["rigid_bodies=a(0,0,0,1,0,0,0)"]) == (
        "mock", {"rigid_bodies": "a(0,0,0,1,0,0,0)"})
    for system, options, match in [("", [], "SYSTEM"), ("vicon:", [], "empty"),
                                   ("mock", ["novalue"], "KEY=VALUE"),
                                   ("vicon:a", ["hostname=b"], "two hosts")]:
        with pytest.raises(UsageError, match=match):
            parse_mocap_options(system, options)


# ------------------------------------------------------- the mock backend, exactly
# Forearm body 0.1 m off the origin, turned 90° about z; the palm body tilted 20°
# about the forearm's x axis and 31 mm up its z axis.  With the offsets below (each
# README frame 5 mm along its body's y, no rotation) the palm frame in the forearm
# frame is 31 mm up z, tilted 20° about x, whatever the bodies' world poses.
TILT = math.radians(20.0)
Q_FOREARM = np.array([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])
Q_REL = np.array([math.cos(TILT / 2), math.sin(TILT / 2), 0.0, 0.0])
OFFSET = (np.array([0.0, 0.005, 0.0]), np.array([1.0, 0.0, 0.0, 0.0]))
TRUTH = (np.array([0.0, 0.0, 0.031]), Q_REL)


def mock_bodies() -> str:
    """The mock backend's ``rigid_bodies`` for the poses above."""
    from wristctl.mocap import relative as rel

    inv = rel(*OFFSET, np.zeros(3), np.array([1.0, 0, 0, 0]))
    frame_f = (np.array([0.1, 0.0, 0.2]), Q_FOREARM)
    frame_p = compose(*frame_f, *TRUTH)
    parts = []
    for name, frame in (("forearm", frame_f), ("palm", frame_p)):
        p, q = compose(*frame, *inv)
        parts.append(f"{name}({','.join(f'{v:.9g}' for v in (*p, *q))})")
    return ";".join(parts)


def offset_config(tmp_path: Path) -> Path:
    """A ``mocap.yaml`` with the offsets above."""
    return _config(tmp_path, forearm__offset_position_m=OFFSET[0].tolist(),
                   palm__offset_position_m=OFFSET[0].tolist())


def test_pose_prints_the_palm_in_the_forearm_frame_from_the_mock_backend(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["pose", "--mocap", "mock", "--mocap-option", f"rigid_bodies={mock_bodies()}",
               "--mocap-config", str(offset_config(tmp_path)), "--samples", "5", "--json"])
    out = capsys.readouterr().out
    assert rc == 0
    samples = json.loads(out)["samples"]
    assert len(samples) == 5
    times = [s["t_s"] for s in samples]
    assert times == sorted(times) and len(set(times)) == 5
    for s in samples:
        assert np.allclose(s["position_m"], TRUTH[0], atol=F32_TOL)
        assert np.allclose(s["quaternion_wxyz"], TRUTH[1], atol=F32_TOL)


def test_pose_says_which_body_is_missing(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["pose", "--mocap", "mock", "--mocap-option",
               "rigid_bodies=forearm(0,0,0,1,0,0,0);hand(0,0,0.03,1,0,0,0)",
               "--samples", "1", "--timeout", "0.3"])
    err = capsys.readouterr().err
    assert rc == 1
    assert "rigid body 'palm' not in the frame (bodies seen: ['forearm', 'hand'])" in err
    assert "mocap.palm.body = 'palm'" in err


def test_an_impossible_pose_is_counted_and_never_a_sample() -> None:
    from wristctl.mocap import MocapPoseSource

    cfg = load_mocap_config()
    with MocapPoseSource.connect(
            "mock", {"rigid_bodies": "forearm(0,0,0,1,0,0,0);palm(0,0,0.5,1,0,0,0)"},
            cfg) as source:
        import threading

        tick = threading.Event()
        for _ in range(300):
            if source.stats()["frames"] >= 3:
                break
            tick.wait(0.01)
        stats = source.stats()
        assert stats["frames"] >= 3 and stats["received"] == 0
        assert stats["out_of_bounds"] == stats["frames"]
        assert "500.0 mm from the forearm's" in stats["last_problem"]
        assert source.latest() is None


def test_a_frame_without_a_body_or_with_a_broken_one_gives_no_pose() -> None:
    from types import SimpleNamespace

    from wristctl.mocap import palm_from_frame

    cfg = load_mocap_config()

    def body(p, q):
        return SimpleNamespace(position=np.array(p), rotation=SimpleNamespace(
            w=q[0], x=q[1], y=q[2], z=q[3]))

    ok = {"forearm": body([0, 0, 0], [1, 0, 0, 0]), "palm": body([0, 0, 0.03], [1, 0, 0, 0])}
    pose, kind, why = palm_from_frame(ok, cfg)
    assert kind == "" and np.allclose(pose[0], [0, 0, 0.03])
    assert palm_from_frame({"forearm": ok["forearm"]}, cfg)[1:] == (
        "lost_body", "rigid body 'palm' not in the frame (bodies seen: ['forearm'])")
    for broken in (body([math.nan, 0, 0], [1, 0, 0, 0]), body([0, 0, 0.03], [0, 0, 0, 0])):
        pose, kind, why = palm_from_frame({**ok, "palm": broken}, cfg)
        assert pose is None and kind == "out_of_bounds" and "'palm'" in why


class ScriptedClient:
    """A libmotioncapture-like client replaying frames at given receive times, then
    waiting (bounded) until released."""

    def __init__(self, frames: list[tuple[float, dict]]) -> None:
        import threading

        self._frames = list(frames)
        self.t = 0.0
        self.rigidBodies: dict = {}
        self.done = threading.Event()
        self.release = threading.Event()

    def waitForNextFrame(self) -> None:
        if not self._frames:
            self.done.set()
            self.release.wait(5.0)
            return
        self.t, self.rigidBodies = self._frames.pop(0)


def test_a_frozen_stream_and_a_lost_body_are_counted(tmp_path: Path) -> None:
    from types import SimpleNamespace

    from wristctl.mocap import MocapPoseSource

    def body(z):
        return SimpleNamespace(position=np.array([0.0, 0.0, z]),
                               rotation=SimpleNamespace(w=1.0, x=0.0, y=0.0, z=0.0))

    both = {"forearm": body(0.0), "palm": body(0.03)}
    frames = [(0.00, both), (0.01, both), (0.02, both),
              (0.50, both),  # nothing for 0.48 s > frozen_after_s = 0.2 s
              (0.51, {"forearm": body(0.0)})]  # the palm lost
    client = ScriptedClient(frames)
    source = MocapPoseSource(client, "scripted", load_mocap_config(),
                             clock_now=lambda: client.t)
    try:
        assert client.done.wait(5.0)
        stats = source.stats()
        assert (stats["frames"], stats["received"], stats["frozen"], stats["lost_body"]) == (
            5, 4, 1, 1)
        assert [s.t for s in source.samples(-1.0, 1.0)] == [0.0, 0.01, 0.02, 0.5]
        assert "rigid body 'palm' not in the frame" in stats["last_problem"]
    finally:
        client.release.set()
        source.close()


def test_pose_usage_errors(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["pose"]) == 2
    assert "give one pose source" in capsys.readouterr().err
    assert main(["pose", "--mocap", "mock", "--pose-udp", "127.0.0.1:5005"]) == 2
    assert main(["pose", "--mocap", "mock", "--json"]) == 2
    assert "add --samples N" in capsys.readouterr().err
    assert main(["pose", "--mocap", "nosuch", "--samples", "1"]) == 2
    assert "does not know this system" in capsys.readouterr().err


def test_mocap_is_refused_on_the_built_in_virtual_wrist(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    for argv in (["run", "square", "--mocap", "mock"],
                 ["calibrate", "zero", "--mocap", "mock"],
                 ["calibrate", "sweep", "--record", str(tmp_path / "s"), "--mocap", "mock"]):
        assert main(argv) == 2, argv
        assert "--mocap reads the real rig's motion capture" in capsys.readouterr().err


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_pose_without_datagrams_says_what_to_check(capsys: pytest.CaptureFixture[str]) -> None:
    port = _free_port()
    assert main(["pose", "--pose-udp", f"127.0.0.1:{port}", "--samples", "1",
                 "--timeout", "0.2"]) == 1
    err = capsys.readouterr().err
    assert f"no pose datagram on udp 127.0.0.1:{port} within 0.2 s" in err
    assert "firewall" in err


def test_pose_reads_a_csv_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "poses.csv"
    q = quaternion_from_tilt(math.radians(2.0), 0.0)
    write_pose_csv([PoseSample(0.1 * k, (0.0, 0.0, 0.03), tuple(float(v) for v in q))
                    for k in range(11)], path)
    assert main(["pose", "--pose-csv", str(path)]) == 0
    out = capsys.readouterr().out
    assert "11 samples over 1.000 s (10.0 samples/s)" in out
    assert re.search(r"rx +\+2\.000 \.\. +\+2\.000 deg", out), out
    assert main(["pose", "--pose-csv", str(path), "--samples", "2", "--json"]) == 0
    samples = json.loads(capsys.readouterr().out)["samples"]
    assert [s["t_s"] for s in samples] == [0.0, 0.1]
    assert samples[1]["quaternion_wxyz"] == list(CsvPoseSource(path).latest(0.1).quaternion_wxyz)
