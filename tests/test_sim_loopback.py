"""The in-process loopback channel: what a receiver gets, and waking a blocked reader."""

from __future__ import annotations

import threading

import can
import pytest

from wristctl.sim.loopback import LoopbackChannel, received_copy

SLOTS = [s for s in can.Message.__slots__ if s != "__weakref__"]


@pytest.mark.parametrize("data", [bytearray(b"\x01\x02\x03"), b"\xff" * 8, None, [1, 2]])
@pytest.mark.parametrize("flags", [{}, {"is_extended_id": True}, {"is_remote_frame": True},
                                   {"is_error_frame": True}])
def test_received_copy_is_the_constructors_message(data: object, flags: dict) -> None:
    """Slot for slot what ``can.Message(..., is_rx=True, channel=..., check=False)`` gives,
    so a python-can release with another slot fails here rather than in a run."""
    msg = can.Message(timestamp=1.25, arbitration_id=0x2C, data=data, channel="tx-side",
                      is_fd=False, check=False, **flags)
    want = can.Message(timestamp=msg.timestamp, arbitration_id=msg.arbitration_id,
                       is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
                       is_error_frame=msg.is_error_frame, dlc=msg.dlc, data=msg.data,
                       is_rx=True, channel="rx-side", check=False)
    got = received_copy(msg, "rx-side")
    assert type(got) is can.Message
    for slot in SLOTS:
        assert getattr(got, slot) == getattr(want, slot), slot


def test_frames_reach_the_others_in_order_and_not_the_sender() -> None:
    channel = LoopbackChannel("order")
    with channel.connect() as a, channel.connect() as b, \
            channel.connect(receive_own_messages=True) as c:
        for i in range(3):
            a.send(can.Message(arbitration_id=i, data=[i], is_extended_id=False))
        assert a.recv(timeout=0.0) is None
        for bus in (b, c):
            got = [bus.recv(timeout=0.0) for _ in range(3)]
            assert [m.arbitration_id for m in got] == [0, 1, 2]
            assert all(m.is_rx and m.channel == "order" for m in got)
            assert bus.recv(timeout=0.0) is None
        c.send(can.Message(arbitration_id=7, is_extended_id=False))
        assert c.recv(timeout=0.0).arbitration_id == 7  # its own, as asked
        b.set_filters([{"can_id": 9, "can_mask": 0x7FF}])
        assert b.recv(timeout=0.0) is None  # id 7 is filtered out


def test_a_reader_blocked_in_recv_wakes_for_a_frame() -> None:
    channel = LoopbackChannel("wake")
    with channel.connect() as sender, channel.connect() as reader:
        got: list[can.Message | None] = []
        waiting = threading.Event()
        original = reader._ready.wait_for

        def wait_for(predicate, timeout=None):
            waiting.set()
            return original(predicate, timeout)

        reader._ready.wait_for = wait_for  # type: ignore[method-assign]
        thread = threading.Thread(target=lambda: got.append(reader.recv(timeout=30.0)))
        thread.start()
        assert waiting.wait(30.0)
        sender.send(can.Message(arbitration_id=5, is_extended_id=False))
        thread.join(30.0)
        assert not thread.is_alive()
        assert got and got[0] is not None and got[0].arbitration_id == 5


def test_each_receiver_owns_its_frame_whatever_the_sender_does_after_send() -> None:
    """Why the channel copies: python-can lets a sender restamp or retarget its message
    after ``send`` (the virtual wrist stamps each frame it sends), and a receiver's
    flags are not the sender's; each receiver gets a frame of its own."""
    channel = LoopbackChannel("own")
    with channel.connect() as a, channel.connect() as b, channel.connect() as c:
        msg = can.Message(timestamp=1.0, arbitration_id=0x21, data=b"\x01\x02",
                          is_extended_id=False, is_rx=False)
        a.send(msg)
        msg.timestamp, msg.arbitration_id, msg.channel = 2.0, 0x22, "elsewhere"
        got_b, got_c = b.recv(timeout=0.0), c.recv(timeout=0.0)
        assert got_b is not msg and got_c is not msg and got_b is not got_c
        for got in (got_b, got_c):
            assert (got.timestamp, got.arbitration_id, got.channel, got.is_rx) == (
                1.0, 0x21, "own", True)
            assert bytes(got.data) == b"\x01\x02"
        got_b.timestamp = 3.0  # a receiver's change is its own
        assert got_c.timestamp == 1.0
