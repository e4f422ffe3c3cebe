"""The virtual-wrist server's parts (``wristctl sim``'s loop runs across processes in
tests/test_sim_process.py): which faults it accepts, the occlusion window and where
each motion-capture sample goes."""

from __future__ import annotations

import csv
import io

import can
import pytest

from wristctl.pose import CSV_COLUMNS, PoseSample
from wristctl.sim import VirtualWrist
from wristctl.sim.serve import Injection, PoseOutputs, Server, occluded


@pytest.fixture(scope="module")
def wrist():
    with can.Bus(interface="virtual", channel="serve-test") as bus:
        yield VirtualWrist(bus)


def test_a_fault_on_an_unknown_motor_or_an_unplug_without_adapter_is_refused(wrist) -> None:
    with pytest.raises(ValueError, match=r"unknown motor\(s\) \['M9'\]; configured: "
                                         r"\['M1', 'M2', 'M3'\]"):
        Server(wrist, [Injection(1.0, "silence", "M9")], PoseOutputs())
    with pytest.raises(ValueError, match="needs the emulated adapter"):
        Server(wrist, [Injection(1.0, "unplug")], PoseOutputs())
    with pytest.raises(ValueError, match="fault kind must be one of"):
        Server(wrist, [Injection(1.0, "melt", "M1")], PoseOutputs())
    server = Server(wrist, [Injection(2.0, "reboot", "M2"), Injection(0.5, "error", "M1")],
                    PoseOutputs())
    assert [i.after_s for i in server.pending] == [0.5, 2.0]  # in the order they fall due


def test_the_occlusion_window_starts_after_closed_loop_and_is_half_open() -> None:
    window = (0.5, 0.3)  # from 0.5 s to 0.8 s after closed loop at t = 10 s
    assert not occluded(10.49, 10.0, window)
    assert occluded(10.5, 10.0, window) and occluded(10.79, 10.0, window)
    assert not occluded(10.8, 10.0, window)


class _Publisher:
    def __init__(self) -> None:
        self.sent: list[tuple[str, float]] = []

    def publish(self, sample: PoseSample) -> None:
        self.sent.append(("pose", sample.t))

    def publish_lost(self, t: float) -> None:
        self.sent.append(("lost", t))


def test_hidden_samples_go_out_lost_and_the_csv_is_on_the_runs_time_base() -> None:
    samples = [PoseSample(t, (0.001 * t, 0.0, 0.1), (1.0, 0.0, 0.0, 0.0))
               for t in (4.0, 5.0, 6.0, 7.0)]
    out = PoseOutputs(publisher=_Publisher(), csv_file=io.StringIO())
    out.start()
    out.send(samples[:2], [], None)  # before the first command: published, not written
    out.send(samples[2:], [samples[2]], 5.0)  # the run's t_s = 0 at 5 s of wall time
    assert out.publisher.sent == [("pose", 4.0), ("pose", 5.0), ("lost", 6.0), ("pose", 7.0)]
    rows = list(csv.reader(io.StringIO(out.csv_file.getvalue())))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert [float(r[0]) for r in rows[1:]] == [2.0]  # 7 s - 5 s; the hidden one left out
    assert float(rows[1][1]) == pytest.approx(0.007)
