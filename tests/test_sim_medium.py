"""The bus timing model: bit counts, arbitration, load and queueing delay."""

from __future__ import annotations

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wristctl.canbus.busload import frame_bits
from wristctl.clock import SimClock
from wristctl.sim.medium import (
    SimMedium,
    crc15,
    message_bits,
    stuff_bit_count,
    stuffable_bits,
)


def frame(i: int, data: bytes = bytes(8), *, remote: bool = False,
          extended: bool = False) -> can.Message:
    return can.Message(arbitration_id=i, data=b"" if remote else data, is_remote_frame=remote,
                       dlc=len(data), is_extended_id=extended)


def test_all_zero_frame_stuffs_once_per_five_bits() -> None:
    # id 0, DLC 0: SOF..CRC is 34 zero bits (the CRC of zeros is 0): a stuff bit after
    # every 5 of them, 6 in all: 47 + 6 bits.
    msg = frame(0, b"")
    assert stuffable_bits(msg) == [0] * 34
    assert message_bits(msg, "actual") == 53
    assert message_bits(msg, "none") == 47
    assert message_bits(msg, "worst") == frame_bits(0)


def test_stuffing_worst_case_pattern() -> None:
    # 5 equal bits then alternating runs of 4 give the worst case ⌊(L − 1)/4⌋.
    bits = [0] * 5 + ([1] * 4 + [0] * 4) * 4
    assert stuff_bit_count(bits) == (len(bits) - 1) // 4


@given(i=st.integers(0, 0x7FF), data=st.binary(min_size=0, max_size=8),
       ext=st.booleans(), eid=st.integers(0, 0x1FFFFFFF))
@settings(max_examples=200, deadline=None)
def test_actual_bits_lie_between_unstuffed_and_worst(i: int, data: bytes, ext: bool,
                                                     eid: int) -> None:
    msg = frame(eid if ext else i, data, extended=ext)
    bits = stuffable_bits(msg)
    # A CRC register fed its own checksum ends at zero.
    assert crc15(bits) == 0
    assert message_bits(msg, "none") <= message_bits(msg, "actual") <= message_bits(msg, "worst")


def test_lowest_id_wins_and_frames_take_their_bit_time() -> None:
    clock = SimClock()
    medium = SimMedium(clock, 500_000, stuffing="worst")
    with medium.connect() as a, medium.connect() as b, medium.connect() as rx:
        a.send(frame(0x30))
        b.send(frame(0x10))
        a.send(frame(0x20, b"\x01"))
        b.send(frame(0x10, remote=True))  # same id: the data frame wins
        clock.advance(0.01)
        got = [rx.recv(0) for _ in range(4)]
        assert rx.recv(0) is None
    order = [(m.arbitration_id, m.is_remote_frame) for m in got]
    assert order == [(0x10, False), (0x10, True), (0x20, False), (0x30, False)]
    durations = [frame_bits(8), frame_bits(0, remote=True), frame_bits(1), frame_bits(8)]
    ends = [sum(durations[: k + 1]) / 500_000 for k in range(4)]
    assert [m.timestamp for m in got] == pytest.approx(ends)
    stats = medium.stats()
    assert stats.frames == 4 and stats.busy_s == pytest.approx(ends[-1])
    assert stats.max_queue_delay_s == pytest.approx(ends[2])  # 0x30 waited for three


def test_sender_does_not_hear_itself_unless_asked() -> None:
    clock = SimClock()
    medium = SimMedium(clock)
    with medium.connect() as a, medium.connect(receive_own_messages=True) as b:
        a.send(frame(1))
        b.send(frame(2))
        clock.advance(0.001)
        assert [m.arbitration_id for m in iter(lambda: a.recv(0), None)] == [2]
        assert [m.arbitration_id for m in iter(lambda: b.recv(0), None)] == [1, 2]


def schedule(clock: SimClock, bus: can.BusABC, rate_hz: float, n_frames: int,
             seconds: float) -> None:
    period = 1.0 / rate_hz
    k = 0
    while k * period < seconds:
        clock.sleep_until(k * period)
        for j in range(n_frames):
            bus.send(frame(0x100 + j))
        k += 1
    clock.sleep_until(seconds)


def test_load_and_queueing_delay_grow_with_the_schedule() -> None:
    results = {}
    for rate in (200.0, 1000.0):
        clock = SimClock()
        medium = SimMedium(clock, 1_000_000, stuffing="worst", tx_queue_len=10_000)
        with medium.connect() as host, medium.connect():
            schedule(clock, host, rate, 6, 0.5)
            results[rate] = medium.stats()
    light, heavy = results[200.0], results[1000.0]
    # 6 frames × 135 bits at 200 Hz on 1 Mbit/s: 16 % load.
    assert light.load == pytest.approx(6 * 135 * 200 / 1e6, rel=0.02)
    assert heavy.load == pytest.approx(6 * 135 * 1000 / 1e6, rel=0.02)
    # Within one burst the k-th frame waits k frame times.
    assert light.max_queue_delay_s == pytest.approx(5 * 135e-6)
    assert heavy.mean_queue_delay_s > light.mean_queue_delay_s * 0.99


def test_overload_shows_up_as_growing_latency_and_full_queues() -> None:
    clock = SimClock()
    medium = SimMedium(clock, 125_000, stuffing="worst", tx_queue_len=50)
    with medium.connect() as host, medium.connect():
        # 6 frames per ms at 125 kbit/s need 6.5× the bus: the queue fills up.
        with pytest.raises(can.CanOperationError, match="queue full"):
            schedule(clock, host, 1000.0, 6, 0.5)
        stats = medium.stats()
    assert stats.load == pytest.approx(1.0, abs=0.01)
    assert stats.pending == 50
    # The queue filled after 9 ms, and the oldest waiting frame is nearly that old.
    assert clock.now() == pytest.approx(0.009)
    assert stats.oldest_pending_s > 0.005 > stats.max_queue_delay_s


def test_recv_with_timeout_advances_simulated_time() -> None:
    clock = SimClock()
    medium = SimMedium(clock)
    with medium.connect() as a, medium.connect() as b:
        assert b.recv(timeout=0.01) is None
        assert clock.now() == pytest.approx(0.01)
        clock.call_at(0.02, lambda: a.send(frame(5)))
        msg = b.recv(timeout=1.0)
        assert msg is not None and msg.arbitration_id == 5
        assert clock.now() == pytest.approx(0.02 + 135e-6, abs=1e-4)


def test_medium_rejects_a_real_clock() -> None:
    from wristctl.clock import RealClock

    with pytest.raises(ValueError, match="SimClock"):
        SimMedium(RealClock())  # type: ignore[arg-type]


def test_message_bits_agrees_with_the_bit_by_bit_reference() -> None:
    """``message_bits`` counts stuff bits on integers and runs; the bit lists of
    ``stuffable_bits`` / ``crc15`` / ``stuff_bit_count`` are the reference."""
    import random

    from wristctl.sim.medium import stuff_count_of_word

    rng = random.Random(13)
    for _ in range(3000):
        n = rng.randint(1, 160)
        bias = rng.random()
        bits = [1 if rng.random() < bias else 0 for _ in range(n)]
        assert stuff_count_of_word(int("".join(map(str, bits)), 2), n) == stuff_bit_count(bits)
    for _ in range(3000):
        ext, rtr = rng.random() < 0.3, rng.random() < 0.2
        dlc = rng.randint(0, 8)
        data = bytes(rng.choice((0x00, 0xFF, rng.getrandbits(8))) for _ in range(dlc))
        msg = can.Message(arbitration_id=rng.getrandbits(29 if ext else 11), is_extended_id=ext,
                          is_remote_frame=rtr, dlc=dlc, data=None if rtr else data, check=False)
        base = frame_bits(dlc, extended=ext, remote=rtr, stuffing=False)
        assert message_bits(msg, "actual") == base + stuff_bit_count(stuffable_bits(msg))


def test_frames_are_copied_as_the_constructor_copies_them() -> None:
    from wristctl.sim.medium import delivered_copy

    msg = can.Message(timestamp=2.5, arbitration_id=0x123, data=b"\x01\x02", channel="c0")
    want = can.Message(timestamp=msg.timestamp, arbitration_id=msg.arbitration_id,
                       is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
                       is_error_frame=msg.is_error_frame, dlc=msg.dlc, data=bytes(msg.data),
                       channel=msg.channel)
    got = delivered_copy(msg)
    for slot in (s for s in can.Message.__slots__ if s != "__weakref__"):
        assert getattr(got, slot) == getattr(want, slot), slot
    assert got.data is not msg.data
