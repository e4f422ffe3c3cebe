"""Shared fixtures: leak-checked virtual CAN buses and a small scripted ODrive.

Every test gets its own virtual channel, so frames never cross between tests.  A bus
left open at the end of a test fails that test: open buses in ``with``
blocks.  Nothing here sleeps; waits are bounded ``recv(timeout=...)`` calls.
"""

from __future__ import annotations

import os
import threading
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import can
import pytest

from wristctl.canbus import odrive
from wristctl.canbus.odrive import AxisError, AxisState, Command, commands, feedback, layout, sdo
from wristctl.clock import SimClock

BusFactory = Callable[..., can.BusABC]

# The suite tests the kernel, compiled where a command needs it (CI reruns tests on an
# empty numba cache for that): a command-line run in a subprocess must not hand the
# statics to the numpy reference while a background process compiles
# (statics/backend.py; tests/test_statics_compile.py sets the mode it tests).
os.environ.setdefault("WRISTCTL_KERNEL_COMPILE", "foreground")


@pytest.fixture
def virtual_bus(request: pytest.FixtureRequest) -> Iterator[BusFactory]:
    """Factory of ``can.Bus(interface="virtual")`` on one channel unique to the test.

    Call it once per participant (host, fake drives); all share the channel.  Any bus
    still open at teardown is shut down and the test fails.
    """
    channel = f"wristctl-test-{uuid.uuid4().hex}"
    made: list[can.BusABC] = []

    def make(**kwargs: object) -> can.BusABC:
        bus = can.Bus(interface="virtual", channel=channel, **kwargs)
        made.append(bus)
        return bus

    yield make
    leaked = [b for b in made if not b._is_shutdown]
    for b in leaked:
        b.shutdown()
    if leaked:
        pytest.fail(f"{request.node.nodeid}: {len(leaked)} CAN bus(es) left open; "
                    "open buses in `with` blocks")


@dataclass
class FakeODrive:
    """A scripted ODrive node on its own bus handle (the simulated device is a peer).

    It answers the frames the driver sends: Clear_Errors, Set_Controller_Mode,
    Set_Limits, Set_Axis_State (answered by ``heartbeats_per_request`` heartbeats),
    Set_Input_Pos (tracked as the position), Estop, RTR requests (Get_Version with
    ``fw_version`` / ``hw_version``, those of the built-in endpoint table by default)
    and RxSdo (a write stores the value, a read answers it with TxSdo, as firmware
    0.6.10 does).  Fault injection: ``closed_loop_error`` (errors raised when closed
    loop is requested), ``silent`` (never answers), ``sdo_silent`` (never answers
    an SDO read).
    """

    bus: can.BusABC
    node_id: int
    state: AxisState = AxisState.IDLE
    error: int = 0
    position_rev: float = 0.0
    velocity_rev_s: float = 0.0
    closed_loop_error: int = 0
    silent: bool = False
    heartbeats_per_request: int = 1
    received: list[can.Message] = field(default_factory=list)
    modes: tuple[int, int] | None = None
    limits: tuple[float, float] | None = None
    fw_version: tuple[int, int, int] = (0, 6, 10)
    hw_version: tuple[int, int, int] = (0, 0, 0)
    sdo: dict[int, bytes] = field(default_factory=dict)
    sdo_silent: bool = False

    def send(self, msg: can.Message) -> None:
        if not self.silent:
            self.bus.send(msg, timeout=0.1)

    def heartbeat(self) -> None:
        self.send(feedback.encode_heartbeat(self.node_id, self.error, self.state))

    def encoder(self) -> None:
        self.send(feedback.encode_encoder_estimates(self.node_id, self.position_rev,
                                                  self.velocity_rev_s))

    def react(self, msg: can.Message) -> None:
        node, cmd_id = layout.split_arbitration_id(msg.arbitration_id)
        if node != self.node_id or msg.is_extended_id:
            return
        self.received.append(msg)
        if msg.is_remote_frame:
            cmd = Command(cmd_id)
            answers = {
                Command.HEARTBEAT: lambda: feedback.encode_heartbeat(self.node_id, self.error,
                                                                   self.state),
                Command.GET_ERROR: lambda: feedback.encode_error_status(self.node_id, self.error,
                                                                      self.error),
                Command.GET_ENCODER_ESTIMATES: lambda: feedback.encode_encoder_estimates(
                    self.node_id, self.position_rev, self.velocity_rev_s),
                Command.GET_IQ: lambda: feedback.encode_iq(self.node_id, 1.25, 1.0),
                Command.GET_TORQUES: lambda: feedback.encode_torques(self.node_id, 0.5, 0.25),
                Command.GET_VERSION: lambda: feedback.encode_version(
                    self.node_id, self.hw_version, self.fw_version),
            }
            self.send(answers[cmd]())
            return
        cmd = Command(cmd_id)
        if cmd is Command.CLEAR_ERRORS:
            self.error = 0
        elif cmd is Command.SET_CONTROLLER_MODE:
            m = commands.decode_set_controller_mode(msg)
            self.modes = (int(m.control_mode), int(m.input_mode))
        elif cmd is Command.SET_LIMITS:
            lim = commands.decode_set_limits(msg)
            self.limits = (lim.velocity_limit_rev_s, lim.current_limit_A)
        elif cmd is Command.SET_AXIS_STATE:
            req = commands.decode_set_axis_state(msg).state
            if req == AxisState.CLOSED_LOOP_CONTROL and self.closed_loop_error:
                self.error |= self.closed_loop_error
                self.state = AxisState.IDLE
            else:
                self.state = AxisState(req)
            for _ in range(self.heartbeats_per_request):
                self.heartbeat()
        elif cmd is Command.SET_INPUT_POS:
            sp = commands.decode_set_input_pos(msg)
            self.position_rev = sp.position_rev
            self.velocity_rev_s = sp.velocity_ff_rev_s
        elif cmd is Command.RX_SDO:
            req = sdo.decode_rx_sdo(msg)
            if req.opcode is odrive.SdoOpcode.WRITE:
                self.sdo[req.endpoint_id] = req.value
            elif not self.sdo_silent:
                self.send(sdo.encode_tx_sdo(self.node_id, req.endpoint_id,
                                               self.sdo.get(req.endpoint_id, bytes(4))))
        elif cmd is Command.ESTOP:
            self.error |= AxisError.ESTOP_REQUESTED
            self.state = AxisState.IDLE
            self.heartbeat()

    def pump(self, timeout: float = 0.0, max_frames: int = 1000) -> int:
        """React to every frame waiting (the first wait bounded by ``timeout``)."""
        n = 0
        msg = self.bus.recv(timeout=timeout)
        while msg is not None and n < max_frames:
            self.react(msg)
            n += 1
            msg = self.bus.recv(timeout=0.0)
        return n


def pump(bus: can.BusABC, drives: list[FakeODrive], timeout: float = 0.0) -> int:
    """Let drives sharing ``bus`` react to every waiting frame (first wait ≤ timeout)."""
    n = 0
    msg = bus.recv(timeout=timeout)
    while msg is not None:
        for d in drives:
            d.react(msg)
        n += 1
        msg = bus.recv(timeout=0.0)
    return n


class DriveThread:
    """Runs fake drives that share one bus in a thread.

    The thread is paced by ``recv(timeout=period_s)``, never by sleeping: it reacts
    to every frame, and whenever ``period_s`` passes without traffic it publishes a
    heartbeat and encoder estimates from each drive (if ``cyclic``).
    """

    def __init__(self, bus: can.BusABC, drives: list[FakeODrive], period_s: float = 0.005,
                 cyclic: bool = True) -> None:
        self.bus = bus
        self.drives = drives
        self.period_s = period_s
        self.cyclic = cyclic
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self.error: BaseException | None = None

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                if pump(self.bus, self.drives, timeout=self.period_s) == 0 and self.cyclic:
                    for d in self.drives:
                        d.heartbeat()
                        d.encoder()
        except BaseException as exc:  # re-raised by __exit__ in the test thread
            self.error = exc

    def __enter__(self) -> DriveThread:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        assert not self._thread.is_alive(), "fake drive thread did not stop"
        if self.error is not None:
            raise self.error


class FakeClock:
    """A :class:`~wristctl.clock.Clock` tests advance by hand [s]; its waits only
    move the time."""

    simulated = True

    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def now(self) -> float:
        return self.t

    def sleep_until(self, deadline: float) -> None:
        self.t = max(self.t, deadline)

    def advance(self, dt: float) -> None:
        self.t += dt


class StallingClock(SimClock):
    """A simulated clock judged like a real one (``simulated`` False: the tick's
    compute counts) that stalls once: the wait for the first deadline after ``at_s``
    returns ``stall_s`` late, as a preempted process does."""

    def __init__(self, at_s: float, stall_s: float) -> None:
        super().__init__()
        self.simulated = False
        self._at, self._stall = at_s, stall_s

    def sleep_until(self, deadline: float) -> None:
        if self._stall and deadline >= self._at:
            deadline, self._stall = deadline + self._stall, 0.0
        super().sleep_until(deadline)


class PumpClock:
    """A driver's clock over a :class:`FakeClock`: each of the driver's waits advances
    the fake time and then runs ``answer`` (the fake drives reply), deterministically;
    nothing sleeps."""

    simulated = True

    def __init__(self, clock: FakeClock, answer: Callable[[], None]) -> None:
        self.clock, self.answer = clock, answer

    def now(self) -> float:
        return self.clock.t

    def sleep_until(self, deadline: float) -> None:
        self.clock.t = max(self.clock.t, deadline)
        self.answer()


@pytest.fixture
def fake_clock() -> FakeClock:
    return FakeClock()
