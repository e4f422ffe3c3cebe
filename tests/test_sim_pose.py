"""Pose streams: the simulated motion capture and recorded CSV files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from wristctl.errors import ConfigError
from wristctl.sim.pose import (
    CsvPoseSource,
    MocapStream,
    PoseSample,
    PoseSource,
    write_pose_csv,
)

Q0 = (1.0, 0.0, 0.0, 0.0)
P0 = (0.0, 0.0, 0.03)


def filled(stream: MocapStream, seconds: float) -> list[PoseSample]:
    t = stream.next_capture_time(0.0)
    out = []
    while t <= seconds + 1e-12:
        out.append(stream.capture(t, P0, Q0))
        t = stream.next_capture_time(t + 0.5 * stream.period_s)
    return out


def test_mocap_latency_and_samples_since() -> None:
    stream = MocapStream(rate_hz=60.0, latency_s=0.05)
    assert isinstance(stream, PoseSource)
    filled(stream, 1.0)
    assert stream.latest(0.04) is None
    latest = stream.latest(0.5)
    assert latest is not None and latest.t == pytest.approx(27 / 60)  # ≤ 0.45 s
    newest = stream.latest(1.05)  # the newest sample is available from 1.05 s on
    assert newest is not None and newest.t == pytest.approx(1.0)
    older = stream.latest(1.05 - 1e-6)
    assert older is not None and older.t == pytest.approx(59 / 60)
    new = stream.samples(since=0.2, until=0.5)
    assert [s.t for s in new] == pytest.approx([k / 60 for k in range(13, 28)])
    with pytest.raises(ValueError, match="clock"):
        stream.latest()


def test_mocap_noise_is_seeded_and_has_the_configured_spread() -> None:
    a = filled(MocapStream(position_noise_std_m=1e-4, orientation_noise_std_rad=1e-3,
                           seed=7), 10.0)
    b = filled(MocapStream(position_noise_std_m=1e-4, orientation_noise_std_rad=1e-3,
                           seed=7), 10.0)
    c = filled(MocapStream(position_noise_std_m=1e-4, seed=8), 10.0)
    assert a == b and a != c
    p = np.array([s.position_m for s in a]) - P0
    assert np.std(p, axis=0) == pytest.approx([1e-4] * 3, rel=0.15)
    q = np.array([s.quaternion_wxyz for s in a])
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0) and np.all(q[:, 0] >= 0.0)
    angles = 2.0 * np.arccos(np.clip(q[:, 0], -1.0, 1.0))
    # The angle of a 3-D Gaussian rotation vector has RMS σ·√3.
    assert math.sqrt(np.mean(angles**2)) == pytest.approx(1e-3 * math.sqrt(3), rel=0.15)


def test_csv_round_trip(tmp_path: Path) -> None:
    samples = filled(MocapStream(position_noise_std_m=1e-5, seed=3), 0.5)
    path = tmp_path / "poses.csv"
    assert write_pose_csv(samples, path) == len(samples)
    src = CsvPoseSource(path)
    assert isinstance(src, PoseSource)
    assert list(src) == samples
    assert src.latest(0.1) == samples[6]
    assert src.latest(-1.0) is None
    assert src.samples(0.1, 0.2) == samples[7:13]


@pytest.mark.parametrize(("text", "key"), [
    ("a,b\n", "header"),
    ("t,px,py,pz,qw,qx,qy,qz\n0,0,0,0.03,1,0,0,0\n0,0,0,0.03,1,0,0,0\n", "line 3"),
    ("t,px,py,pz,qw,qx,qy,qz\n0,0,0,0.03,2,0,0,0\n", "line 2"),
    ("t,px,py,pz,qw,qx,qy,qz\n0,0,0,nan,1,0,0,0\n", "line 2"),
    ("t,px,py,pz,qw,qx,qy,qz\n0,0,0,x,1,0,0,0\n", "line 2"),
])
def test_csv_errors_name_the_line(tmp_path: Path, text: str, key: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        CsvPoseSource(path)
    assert info.value.key == key
