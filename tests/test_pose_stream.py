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
    encode_pose,
    parse_address,
)

SAMPLE = PoseSample(12.5, (0.001, -0.002, 0.03), (math.cos(0.1), math.sin(0.1), 0.0, 0.0))


def test_datagram_golden_bytes_and_round_trip() -> None:
    data = encode_pose(SAMPLE)
    assert len(data) == DATAGRAM_SIZE == 72
    assert data[:8] == b"WPOS\x01\x00\x00\x00"
    assert struct.unpack_from("<d", data, 8)[0] == 12.5
    assert struct.unpack_from("<3d", data, 16) == SAMPLE.position_m
    assert decode_pose(data) == SAMPLE


@pytest.mark.parametrize(("data", "match"), [
    (encode_pose(SAMPLE)[:-1], "72-byte"),
    (b"XPOS" + encode_pose(SAMPLE)[4:], "magic"),
    (encode_pose(SAMPLE)[:4] + b"\x02" + encode_pose(SAMPLE)[5:], "version"),
    (struct.pack("<4sB3x8d", b"WPOS", 1, math.nan, 0, 0, 0, 1, 0, 0, 0), "finite"),
    (struct.pack("<4sB3x8d", b"WPOS", 1, 0.0, 0, 0, 0, 2, 0, 0, 0), "unit"),
])
def test_bad_datagrams_are_rejected_with_the_reason(data: bytes, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        decode_pose(data)


def test_a_negative_scalar_part_is_reported_with_w_positive() -> None:
    flipped = PoseSample(1.0, (0.0, 0.0, 0.0), (-1.0, 0.0, 0.0, 0.0))
    assert decode_pose(encode_pose(flipped)).quaternion_wxyz == (1.0, 0.0, 0.0, 0.0)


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
        pub.publish(samples[2])  # out of order (UDP may reorder): dropped
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
            raw.sendto(b"garbage", ("127.0.0.1", port))
        # Bounded wait: the receiving thread takes the datagrams from the socket.
        tick = threading.Event()
        for _ in range(200):
            if source.received + source.rejected >= 7:
                break
            tick.wait(0.01)
        assert source.received == 5 and source.rejected == 2
        assert "72-byte" in source.last_rejection
        assert source.latest(1.025) == samples[2]
        assert source.latest(0.5) is None
        assert source.samples(1.01, 1.03) == samples[2:4]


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
