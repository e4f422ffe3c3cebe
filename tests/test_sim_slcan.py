"""The emulated slcan (LAWICEL) adapter: the pure state machine, and the pseudo-terminal
with python-can's own ``slcan`` interface on the host side."""

from __future__ import annotations

import itertools
import threading
import time
from pathlib import Path

import can
import pytest
from hypothesis import given
from hypothesis import strategies as st

from wristctl.canbus.busload import frame_bits
from wristctl.canbus.slcan_host import AdapterError, SlcanHostBus
from wristctl.canbus.slcan_lines import BELL, format_frame, parse_frame
from wristctl.errors import CommunicationError
from wristctl.sim.slcan import SlcanAdapter, SlcanPtyBus, StatusFlag


def feed(adapter: SlcanAdapter, text: str, now: float = 0.0) -> tuple[bytes, list[can.Message]]:
    return adapter.feed(text.encode("ascii"), now)


def test_queries_and_channel_state() -> None:
    a = SlcanAdapter(version="1013", serial_number="AB12")
    assert feed(a, "V\rv\rN\r")[0] == b"V1013\rv1013\rNAB12\r"
    assert feed(a, "F\r")[0] == BELL  # status needs an open channel
    assert feed(a, "t1230\r")[0] == BELL  # so does a frame
    assert feed(a, "S6\rO\r")[0] == b"\r\r" and a.bitrate == 500_000
    assert feed(a, "O\r")[0] == BELL  # already open
    assert feed(a, "S8\r")[0] == BELL and a.bitrate == 500_000  # bit rate only when closed
    assert feed(a, "Z1\r")[0] == BELL
    assert feed(a, "C\rC\r")[0] == b"\r\r"  # closing twice is fine (hosts close first)
    assert feed(a, "S9\r")[0] == BELL and feed(a, "X\r")[0] == BELL
    assert a.counters.errors == 7


def test_frames_are_acknowledged_and_put_on_the_wire() -> None:
    a = SlcanAdapter()
    feed(a, "O\r")
    replies, frames = feed(a, "t1232A1B2\rT1234567F8" + "00" * 8 + "\rr0013\rR1FFFFFFF0\r")
    assert replies == b"z\rZ\rz\rZ\r"
    f = frames
    assert (f[0].arbitration_id, bytes(f[0].data), f[0].is_extended_id) == (0x123, b"\xa1\xb2",
                                                                             False)
    assert (f[1].arbitration_id, f[1].dlc, f[1].is_extended_id) == (0x1234567F, 8, True)
    assert f[2].is_remote_frame and f[2].dlc == 3 and not f[2].is_extended_id
    assert f[3].is_remote_frame and f[3].arbitration_id == 0x1FFFFFFF
    # malformed: wrong data length, id out of range, bad hex, data in a remote frame
    for bad in ("t12320A\r", "t8000\r", "t12G0\r", "r12310A\r", "T2000000000\r"):
        assert feed(a, bad) == (BELL, []), bad


def test_listen_only_receives_but_refuses_to_transmit() -> None:
    a = SlcanAdapter()
    feed(a, "L\r")
    assert feed(a, "t1230\r") == (BELL, [])
    assert a.from_wire(can.Message(arbitration_id=0x7FF, data=b"\x01", is_extended_id=False),
                       0.0) == b"t7FF101\r"


def test_a_full_transmit_buffer_is_refused_with_bell_then_drains_at_the_bit_rate() -> None:
    a = SlcanAdapter(wire_bitrate=10_000, tx_capacity=4)
    feed(a, "S0\rO\r")
    replies, frames = feed(a, "t1000\r" * 5, now=0.0)
    assert replies == b"z\r" * 4 + BELL and len(frames) == 4
    assert a.counters.tx_refused_full == 1
    assert feed(a, "F\r")[0] == b"F02\r"  # transmit FIFO full
    one_frame_s = frame_bits(0) / 10_000
    # after the first frame left the wire, there is room for exactly one more
    replies, _ = feed(a, "t1000\rt1000\r", now=1.5 * one_frame_s)
    assert replies == b"z\r" + BELL


def test_a_mismatched_bit_rate_carries_nothing_either_way() -> None:
    a = SlcanAdapter(wire_bitrate=1_000_000, tx_capacity=3)
    feed(a, "S6\rO\r")  # 500 kbit/s on a 1 Mbit/s bus
    replies, frames = feed(a, "t1000\r" * 4)
    assert frames == [] and replies == b"z\r" * 3 + BELL  # never acknowledged: the buffer fills
    assert a.from_wire(can.Message(arbitration_id=1, is_extended_id=False), 1.0) == b""
    flags = StatusFlag(int(feed(a, "F\r", now=10.0)[0][1:3], 16))
    assert StatusFlag.BUS_ERROR in flags and StatusFlag.ERROR_PASSIVE in flags
    assert StatusFlag.TX_FIFO_FULL in flags


def test_timestamps_and_closed_channel_on_the_wire_side() -> None:
    a = SlcanAdapter()
    msg = can.Message(arbitration_id=0x029, data=bytes(range(8)), is_extended_id=False)
    assert a.from_wire(msg, 1.0) == b""  # closed: the host hears nothing
    feed(a, "Z1\rO\r")
    # 61 250 ms modulo 60 000 = 1250 = 0x04E2
    assert a.from_wire(msg, 61.25) == b"t0298" + bytes(range(8)).hex().upper().encode() + \
        b"04E2\r"


frames = st.builds(
    lambda ext, rtr, ident, data: can.Message(
        arbitration_id=ident % (1 << 29 if ext else 1 << 11), is_extended_id=ext,
        is_remote_frame=rtr, dlc=len(data), data=b"" if rtr else data),
    st.booleans(), st.booleans(), st.integers(0, (1 << 29) - 1), st.binary(max_size=8))


@given(frames)
def test_format_and_parse_are_inverse(msg: can.Message) -> None:
    back = parse_frame(format_frame(msg))
    assert (back.arbitration_id, back.is_extended_id, back.is_remote_frame, back.dlc,
            bytes(back.data)) == (msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame,
                                  msg.dlc, bytes(msg.data))


def _key(m: can.Message) -> tuple:
    return m.arbitration_id, m.is_extended_id, m.is_remote_frame, m.dlc, bytes(m.data)


@given(frames, st.integers(0, 0xFFFF))
def test_a_time_stamped_line_parses_to_the_same_frame(msg: can.Message, stamp: int) -> None:
    line = format_frame(msg, stamp % 60_000)
    assert _key(parse_frame(line, timestamp=True)) == _key(msg)
    assert _key(parse_frame(line, timestamp=None)) == _key(msg)  # the host's reading
    assert _key(parse_frame(format_frame(msg), timestamp=None)) == _key(msg)


class _Port:
    """A serial port handing over a byte stream in the chunks given (pyserial's calls)."""

    def __init__(self, chunks: list[bytes]) -> None:
        self.chunks = chunks
        self.reads = 0

    @property
    def in_waiting(self) -> int:
        return len(self.chunks[0]) if self.chunks else 0

    def read(self, n: int) -> bytes:
        self.reads += 1
        chunk = self.chunks.pop(0)
        assert n == len(chunk)  # asked for what was waiting
        return chunk

    def fileno(self) -> int:
        raise AssertionError("recv(timeout=0) with bytes waiting never waits")


class _Inner:
    def __init__(self, port: _Port) -> None:
        self.serialPortOrig = port

    def shutdown(self) -> None:
        pass


@given(st.lists(frames, max_size=6), st.lists(st.integers(0, 400), max_size=8),
       st.data())
def test_the_host_reads_whole_lines_however_the_port_splits_them(
        sent: list[can.Message], cuts: list[int], data: st.DataObject) -> None:
    """Frames come out as the adapter wrote them, in order, from a stream cut anywhere;
    the replies between them are skipped, BELL and garbage lines are counted."""
    noise = [b"\r", b"z\r", b"Z\r", b"\a", b"q?\r", b"t12\r"]
    stream, bells, garbage = b"", 0, 0
    for msg in sent:
        extra = data.draw(st.lists(st.sampled_from(noise), max_size=3))
        bells += extra.count(b"\a")
        garbage += sum(e in (b"q?\r", b"t12\r") for e in extra)
        stream += b"".join(extra) + format_frame(msg).encode("ascii") + b"\r"
    ends = sorted({c % (len(stream) + 1) for c in cuts} | {0, len(stream)})
    chunks = [stream[a:b] for a, b in itertools.pairwise(ends) if b > a]
    port, n_chunks = _Port(chunks), len(chunks)
    host = SlcanHostBus(_Inner(port), "/dev/fake")  # type: ignore[arg-type]
    try:
        got = []
        while (m := host.recv(timeout=0.0)) is not None:
            got.append(m)
        assert [_key(m) for m in got] == [_key(m) for m in sent]
        assert (host.refused, host.malformed) == (bells, garbage)
        assert port.reads == n_chunks  # one read per chunk, never a byte at a time
    finally:
        host.shutdown()


# ------------------------------------------------------------ the terminal
@pytest.fixture
def adapter_link(tmp_path: Path):
    wire = SlcanPtyBus(str(tmp_path / "ttyCAN"), SlcanAdapter())
    yield wire
    wire.shutdown()


def _host(link: str) -> can.BusABC:
    inner = can.Bus(interface="slcan", channel=link, bitrate=1_000_000, sleep_after_open=0)
    return SlcanHostBus(inner, link)


def _serve(wire: SlcanPtyBus, stop: threading.Event, got: list) -> None:
    while not stop.is_set():
        try:
            msg = wire.recv(timeout=0.02)
        except can.CanOperationError:
            return  # unplugged
        if msg is not None:
            got.append(msg)


def test_python_can_slcan_talks_to_the_emulated_adapter(adapter_link: SlcanPtyBus) -> None:
    wire = adapter_link
    assert Path(wire.link).is_symlink()
    host = _host(wire.link)
    stop, got = threading.Event(), []
    server = threading.Thread(target=_serve, args=(wire, stop, got))
    server.start()
    try:
        assert host._inner.get_version(2.0) == (10, 13)
        assert host._inner.get_serial_number(2.0) == "WR26"
        for i in range(3):
            host.send(can.Message(arbitration_id=0x20C + i, data=bytes([i] * 8),
                                  is_extended_id=False))
        host.send(can.Message(arbitration_id=0x18FF1234, data=b"", is_extended_id=True))
        deadline = time.monotonic() + 5.0
        while len(got) < 4 and time.monotonic() < deadline:
            stop.wait(0.01)
        assert [m.arbitration_id for m in got] == [0x20C, 0x20D, 0x20E, 0x18FF1234]
        # The drives answer: each frame reaches the host, past the z replies in between.
        for i in range(3):
            wire.send(can.Message(arbitration_id=0x029 + i, data=bytes([i] * 8),
                                  is_extended_id=False))
        first = host.recv(timeout=5.0)
        assert first is not None and first.arbitration_id == 0x029
        rest = [host.recv(timeout=5.0) for _ in range(2)]
        assert [m.arbitration_id for m in rest] == [0x02A, 0x02B]
    finally:
        stop.set()
        server.join(timeout=5.0)
        host.shutdown()


def test_recv_without_waiting_reads_past_the_reply_lines(adapter_link: SlcanPtyBus) -> None:
    """python-can's own recv(timeout=0) stops at a ``z`` reply; the host wrapper does not."""
    wire = adapter_link
    host = _host(wire.link)
    try:
        host.send(can.Message(arbitration_id=0x20C, data=bytes(8), is_extended_id=False))
        assert wire.recv(timeout=5.0) is not None  # the adapter answers z\r
        wire.send(can.Message(arbitration_id=0x029, data=bytes(8), is_extended_id=False))
        # python-can opened with C, S8, an empty line, O and O again (answered CR, CR,
        # nothing, CR, BELL), then sent the frame (z): five lines before the frame
        expected = len(b"\r\r\r\az\r") + len(b"t0298" + b"00" * 8 + b"\r")
        port = host._inner.serialPortOrig
        deadline = time.monotonic() + 5.0
        while port.in_waiting < expected and time.monotonic() < deadline:
            pass  # bounded: the terminal hands the bytes over asynchronously
        assert port.in_waiting == expected
        msg = host.recv(timeout=0.0)
        assert msg is not None and msg.arbitration_id == 0x029
        assert host.recv(timeout=0.0) is None
    finally:
        host.shutdown()


def test_unplugging_fails_the_host_with_an_error_naming_the_adapter(
        adapter_link: SlcanPtyBus) -> None:
    wire = adapter_link
    host = _host(wire.link)
    stop, got = threading.Event(), []
    server = threading.Thread(target=_serve, args=(wire, stop, got))
    server.start()
    try:
        wire.unplug()
        assert not Path(wire.link).exists()
        with pytest.raises(AdapterError, match=f"slcan adapter {wire.link}: receive failed"
                           ) as info:
            host.recv(timeout=2.0)
        assert isinstance(info.value, CommunicationError)
        with pytest.raises(AdapterError, match="send failed"):
            host.send(can.Message(arbitration_id=1, is_extended_id=False))
    finally:
        stop.set()
        server.join(timeout=5.0)
        host.shutdown()  # after the failure: closes the port without the C command
    assert host._inner.serialPortOrig.is_open is False


def test_a_full_transmit_buffer_reaches_the_host_as_bell(tmp_path: Path) -> None:
    """At 10 kbit/s a frame takes ~10 ms on the wire: a burst overflows the 32-frame
    buffer, and the host's port receives BELL for every refused frame."""
    wire = SlcanPtyBus(str(tmp_path / "ttyCAN"), SlcanAdapter(wire_bitrate=10_000))
    host = can.Bus(interface="slcan", channel=wire.link, bitrate=10_000, sleep_after_open=0)
    try:
        for _ in range(40):
            host.send(can.Message(arbitration_id=0x123, data=bytes(8), is_extended_id=False))
        deadline = time.monotonic() + 5.0
        while wire.adapter.counters.commands < 44 and time.monotonic() < deadline:
            wire.recv(timeout=0.05)  # C, S0, O, O and 40 frames (the empty line is skipped)
        a = wire.adapter.counters
        assert a.tx_frames == 32 and a.tx_refused_full == 8
        port = host.serialPortOrig
        raw = b""
        while raw.count(BELL) < 9 and time.monotonic() < deadline:
            raw += port.read(port.in_waiting or 1)
        # the second O of python-can's open, then the eight refused frames
        assert raw.count(b"z\r") == 32 and raw.count(BELL) == 9
    finally:
        host.shutdown()
        wire.shutdown()


def test_sim_slcan_usage_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from wristctl.cli import main

    link = str(tmp_path / "ttyCAN")
    cases = [
        (["--slcan", link, "--interface", "virtual", "--channel", "x"], "drop --interface"),
        (["--interface", "virtual", "--channel", "x", "--fault", "1:unplug"], "add --slcan"),
        (["--slcan", link, "--bitrate", "300000"], "one of [10000, 20000"),
    ]
    for extra, match in cases:
        assert main(["sim", "--duration", "0.1", *extra]) == 2, extra
        assert match in capsys.readouterr().err, extra
    Path(link).write_text("not a link")
    assert main(["sim", "--duration", "0.1", "--slcan", link]) == 2
    assert "exists; choose a new path" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["sim", "--slcan", link, "--fault", "1:unplug:M1"])
    assert "unplug takes no motor" in capsys.readouterr().err
    for bad in ("soon", "1:0", "-1:0.3"):
        with pytest.raises(SystemExit):
            main(["sim", "--interface", "virtual", "--channel", "x", f"--occlude={bad}"])
        assert "AFTER_S" in capsys.readouterr().err, bad
