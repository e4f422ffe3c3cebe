"""The pose datagram (golden bytes, round trip, rejections) and the UDP pose source on
loopback unicast (no multicast outside a private network namespace)."""

from __future__ import annotations

import math
import socket
import struct
import threading

import pytest

from wristctl.cli import main
from wristctl.pose import PoseSample
from wristctl.pose_stream import (
    DATAGRAM_SIZE,
    PoseStreamPublisher,
    UdpPoseSource,
    decode_pose,
    encode_lost,
    encode_pose,
    parse_address,
)

SAMPLE = PoseSample(12.5, (0.001, -0.002, 0.03), (math.cos(0.1), math.sin(0.1), 0.0, 0.0))


def test_datagram_golden_bytes_and_round_trip() -> None:
    data = encode_pose(SAMPLE, 0x01020304)
    assert len(data) == DATAGRAM_SIZE == 80
    assert data[:16] == b"WPOS\x02\x01\x00\x00\x04\x03\x02\x01\x00\x00\x00\x00"
    assert struct.unpack_from("<d", data, 16)[0] == 12.5
    assert struct.unpack_from("<3d", data, 24) == SAMPLE.position_m
    back = decode_pose(data)
    assert (back.seq, back.t, back.sample, back.valid) == (0x01020304, 12.5, SAMPLE, True)


def test_a_sample_without_tracking_carries_no_pose() -> None:
    data = encode_lost(3.25, 7)
    assert data[4:6] == b"\x02\x00"  # version 2, the tracking-valid flag off
    back = decode_pose(data)
    assert (back.seq, back.t, back.sample, back.valid) == (7, 3.25, None, False)


V2 = "<4sBB2xI4x8d"


@pytest.mark.parametrize(("data", "match"), [
    (encode_pose(SAMPLE, 0)[:-1], "80-byte"),
    (b"XPOS" + encode_pose(SAMPLE, 0)[4:], "magic"),
    (encode_pose(SAMPLE, 0)[:4] + b"\x03" + encode_pose(SAMPLE, 0)[5:], "version"),
    (struct.pack("<4sB3x8d", b"WPOS", 1, 1.0, 0, 0, 0, 1, 0, 0, 0),
     "version 1 pose datagram .* must send version 2"),
    (struct.pack(V2, b"WPOS", 2, 1, 0, math.nan, 0, 0, 0, 1, 0, 0, 0), "finite"),
    (struct.pack(V2, b"WPOS", 2, 0, 0, math.inf, *([0.0] * 7)), "capture time"),
    (struct.pack(V2, b"WPOS", 2, 1, 0, 0.0, 0, 0, 0, 2, 0, 0, 0), "unit"),
    (struct.pack(V2, b"WPOS", 2, 3, 0, 0.0, 0, 0, 0, 1, 0, 0, 0), "unknown flags"),
])
def test_bad_datagrams_are_rejected_with_the_reason(data: bytes, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        decode_pose(data)


def test_a_negative_scalar_part_is_reported_with_w_positive() -> None:
    flipped = PoseSample(1.0, (0.0, 0.0, 0.0), (-1.0, 0.0, 0.0, 0.0))
    assert decode_pose(encode_pose(flipped, 0)).sample.quaternion_wxyz == (1.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("text", ["127.0.0.1", ":5005", "h:0", "h:99999", "h:x"])
def test_parse_address_names_what_is_wrong(text: str) -> None:
    with pytest.raises(ValueError, match=r"HOST:PORT|port"):
        parse_address(text)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_udp_source_receives_what_the_publisher_sends() -> None:
    port = _free_port()
    with UdpPoseSource("127.0.0.1", port, poll_s=0.05) as source, \
            PoseStreamPublisher("127.0.0.1", port) as pub:
        samples = [PoseSample(1.0 + 0.01 * k, (0.0, 0.0, 0.03 + 1e-4 * k), (1.0, 0.0, 0.0, 0.0))
                   for k in range(5)]
        for s in samples:
            pub.publish(s)
        pub.publish_lost(1.05)  # the body was lost in the next sample: never a measurement
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
            raw.sendto(b"garbage", ("127.0.0.1", port))
        # Bounded wait: the receiving thread takes the datagrams from the socket.
        tick = threading.Event()
        for _ in range(200):
            if source.received + source.rejected + source.invalid >= 7:
                break
            tick.wait(0.01)
        assert (source.received, source.invalid, source.rejected) == (5, 1, 1)
        assert (source.lost, source.reordered) == (0, 0)
        assert "80-byte" in source.last_rejection
        assert source.latest(1.06) == samples[4]  # not the untracked one
        assert source.latest(1.025) == samples[2]
        assert source.latest(0.5) is None
        assert source.samples(1.01, 1.03) == samples[2:4]


def _wait_for(source: UdpPoseSource, n: int) -> None:
    tick = threading.Event()
    for _ in range(200):
        if source.received + source.rejected + source.invalid + source.reordered >= n:
            return
        tick.wait(0.01)


def test_udp_source_counts_lost_and_reordered_samples_by_sequence_number() -> None:
    port = _free_port()
    pose = [PoseSample(1.0 + 0.01 * k, (0.0, 0.0, 0.03), (1.0, 0.0, 0.0, 0.0))
            for k in range(10)]
    order = [0, 1, 4, 2, 5, 5, 9]  # 3, 6, 7, 8 never come; 2 comes late; 5 twice
    with UdpPoseSource("127.0.0.1", port, poll_s=0.05) as source, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        for k in order:
            raw.sendto(encode_pose(pose[k], k), ("127.0.0.1", port))
        _wait_for(source, len(order))
        stats = source.stats()
    # lost: 2 and 3 missing at 4, 2 arrives late (not lost), 6..8 missing at 9
    assert stats == {"received": 5, "invalid": 0, "lost": 4, "reordered": 2, "rejected": 0,
                     "last_rejection": None}
    # the late 2 and the second 5 were dropped: the samples kept are in sequence
    assert source.samples(0.0, 2.0) == [pose[k] for k in (0, 1, 4, 5, 9)]


def test_sim_rejects_a_bad_fault_and_a_bad_pose_address(capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    for bad in (["--fault", "soon:silence:M1"], ["--fault", "1:melt:M1"],
                ["--pose-udp", "localhost"]):
        with pytest.raises(SystemExit) as exc:
            main(["sim", "--interface", "virtual", "--channel", "x", "--duration", "0.1", *bad])
        assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "AFTER_S must be a number" in err and "fault kind must be one of" in err
    assert "HOST:PORT" in err
    rc = main(["sim", "--interface", "virtual", "--channel", "x-unknown-motor", "--duration",
               "0.1", "--fault", "1:error:M9"])
    assert rc == 2 and "M9" in capsys.readouterr().err
