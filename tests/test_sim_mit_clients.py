"""Interoperability: MIT-protocol clients from PyPI that nobody here wrote drive the
virtual MIT motors through their public APIs, only their bus replaced by a python-can
``virtual`` bus.

* ``damiao-motor`` (``DaMiaoController`` / ``DaMiaoMotor``) against a virtual DM4310;
* ``TMotorCANControl`` (``TMotorManager_mit_can``) against a virtual AK80-9.

Each test enters motor mode, follows position commands with kp/kd, reads the replies
the client decoded, exits, zeroes, and runs a fault and its recovery.  The clients run
on wall time with their own threads and sleeps; the motors are served from a thread
here, and every wait of this file is a bounded wait on the server's condition (woken
by each frame the motors handle), never a sleep.
"""

from __future__ import annotations

import copy
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from typing import Any

import can
import pytest
import yaml

from wristctl.canbus import mit
from wristctl.canbus.mit import CubeMarsError, DamiaoStatus, SpecialCommand
from wristctl.config import Where
from wristctl.config.motors import MotorSpec, load_mit_models, parse_motors_config
from wristctl.paths import default_config_file
from wristctl.sim.config import load_sim_config
from wristctl.sim.mit_motor import VirtualMitMotor

SIM = load_sim_config()
BASE = yaml.safe_load(default_config_file("motors.yaml").read_text())
KP, KD = 20.0, 0.5


def mit_spec(model: str, node_id: int, host_id: int) -> MotorSpec:
    doc = copy.deepcopy(BASE)
    doc["motors"] = [{
        "name": "J", "protocol": "mit", "node_id": node_id, "host_id": host_id,
        "model": model, "transmission": "capstan", "gear_ratio": 1.0, "sign": 1,
        "position_limits_rad": [-3.0, 3.0], "velocity_limit_rad_s": 10.0,
        "kp_Nm_per_rad": KP, "kd_Nm_s_per_rad": KD, "feedback_timeout_s": 0.1,
    }]
    return parse_motors_config(doc, Where("interop.yaml"), load_mit_models()).motors[0]


class MotorServer:
    """Virtual MIT motors served on a virtual bus channel from a thread, in wall time.

    Every frame is handled at ``now()`` and answered at once, as the motors do; the
    motors also advance while the bus is quiet so that a CAN timeout fires on time.
    """

    def __init__(self, channel: str, motors: list[VirtualMitMotor]) -> None:
        self.motors = motors
        self.frames: list[can.Message] = []
        self.cond = threading.Condition()
        self._t0 = time.monotonic()
        self._stop = threading.Event()
        self._bus = can.Bus(interface="virtual", channel=channel)
        self._thread = threading.Thread(target=self._serve, name="mit-motors", daemon=True)

    def now(self) -> float:
        return time.monotonic() - self._t0

    def __enter__(self) -> MotorServer:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._bus.shutdown()

    def _serve(self) -> None:
        while not self._stop.is_set():
            msg = self._bus.recv(timeout=0.002)
            with self.cond:
                t = self.now()
                for m in self.motors:
                    m.advance(t)
                    if msg is not None and m.owns(msg):
                        for reply in m.handle(msg, t):
                            self._bus.send(reply)
                if msg is not None:
                    self.frames.append(msg)
                self.cond.notify_all()

    def wait_for(self, what: str, predicate: Callable[[], bool], timeout_s: float = 3.0) -> None:
        """Wait, within ``timeout_s`` of wall time, until ``predicate()`` holds."""
        deadline = time.monotonic() + timeout_s
        with self.cond:
            while not predicate():
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
                self.cond.wait(min(remaining, 0.01))

    def wait_handled(self, motor: VirtualMitMotor, count: int) -> None:
        """Wait until ``motor`` has handled more than ``count`` frames."""
        self.wait_for(f"frame {count + 1} at the motor", lambda: motor.received > count)

    def specials(self) -> list[SpecialCommand]:
        with self.cond:
            return [s for f in self.frames
                    if (s := mit.special_command(bytes(f.data), mit.ReplyLayout.DAMIAO))]


def stream_until(server: MotorServer, motor: VirtualMitMotor, send: Callable[[], None],
                 done: Callable[[], bool], what: str, timeout_s: float = 3.0) -> int:
    """Send commands one at a time, each waited for at the motor, until ``done()``."""
    deadline = time.monotonic() + timeout_s
    sent = 0
    while not done():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        before = motor.received
        send()
        server.wait_handled(motor, before)
        sent += 1
    return sent


@pytest.fixture
def channel() -> str:
    return f"wristctl-interop-{uuid.uuid4().hex}"


# ----------------------------------------------------------------------------- damiao-motor


# damiao-motor opens its bus with python-can's deprecated ``bustype`` argument.
@pytest.mark.filterwarnings("ignore:The 'bustype' argument is deprecated:DeprecationWarning")
def test_damiao_motor_client_drives_a_virtual_dm4310(channel):
    from damiao_motor import DaMiaoController

    vm = VirtualMitMotor(mit_spec("DM4310", 0x05, 0x15), SIM.mit)
    vm.temperature_C, vm.rotor_temperature_C = 33.0, 29.0
    with MotorServer(channel, [vm]) as server:
        ctl = DaMiaoController(channel=channel, bustype="virtual")
        try:
            motor = ctl.add_motor(motor_id=0x05, feedback_id=0x15, motor_type="4310")
            state: Callable[[], dict[str, Any]] = motor.get_states

            # Register access: the client checks the control mode (CTRL_MODE = MIT).
            motor.ensure_control_mode("MIT")

            # Enter motor mode.
            ctl.enable_all()
            server.wait_for("ENABLED in the client", lambda: state().get("status") == "ENABLED")
            assert vm.enabled

            # Position commands with kp/kd are followed; the client decodes the replies.
            def command(p: float) -> Callable[[], None]:
                return lambda: motor.send_cmd_mit(target_position=p, target_velocity=0.0,
                                                  stiffness=KP, damping=KD,
                                                  feedforward_torque=0.0)

            stream_until(server, vm, command(1.0),
                         lambda: abs(vm.position_estimate - 1.0) < 2e-3 and
                         abs(vm.velocity_rad_s) < 0.05, "the motor to reach 1 rad")
            assert vm._cmd is not None
            assert (vm._cmd.kp_Nm_per_rad, vm._cmd.kd_Nm_s_per_rad) == pytest.approx(
                (KP, KD), abs=0.13)
            stream_until(server, vm, command(1.0), lambda: abs(state()["pos"] - 1.0) < 3e-3,
                         "the client to read 1 rad")
            s = state()
            assert (s["can_id"], s["arbitration_id"], s["status"]) == (5, 0x15, "ENABLED")
            assert s["vel"] == pytest.approx(0.0, abs=0.1)
            assert (s["t_mos"], s["t_rotor"]) == (33.0, 29.0)
            stream_until(server, vm, command(-0.5),
                         lambda: abs(state()["pos"] + 0.5) < 3e-3, "the client to read -0.5 rad")

            # Exit motor mode.
            ctl.disable_all()
            server.wait_for("DISABLED in the client", lambda: state().get("status") == "DISABLED")
            assert not vm.enabled

            # Zero (DAMIAO honours it in either mode): the reply already reads 0.
            motor.set_zero_position()
            server.wait_for("zero in the client", lambda: abs(state()["pos"]) < 1e-3)
            assert vm.position_estimate == pytest.approx(0.0)

            # Fault: the CAN timeout (register 9, written through the client) expires.
            motor.set_can_timeout(50)  # ms
            server.wait_for("TIMEOUT register", lambda: vm.timeout_s == pytest.approx(0.05))
            ctl.enable_all()
            stream_until(server, vm, command(0.3), lambda: abs(vm.position_estimate - 0.3) < 2e-3,
                         "the motor to reach 0.3 rad")
            server.wait_for("the motor's CAN timeout",
                            lambda: vm.status is DamiaoStatus.COMMUNICATION_LOST)
            assert not vm.enabled
            # The client's next command is answered with the fault ...
            stream_until(server, vm, command(0.3), lambda: state()["status"] == "LOST_COMM",
                         "LOST_COMM in the client")
            # ... and its own recovery (clear error, then enable) succeeds.
            n = len(server.frames)
            stream_until(server, vm, command(0.3),
                         lambda: state()["status"] == "ENABLED" and vm._cmd is not None,
                         "the client's recovery")
            with server.cond:
                after = [mit.special_command(bytes(f.data), mit.ReplyLayout.DAMIAO)
                         for f in server.frames[n:]]
            specials = [s for s in after if s is not None]
            # (The client may clear twice: its state lags the reply by a polling period.)
            assert SpecialCommand.ENTER_MOTOR_MODE in specials
            enter = specials.index(SpecialCommand.ENTER_MOTOR_MODE)
            assert specials[0] is SpecialCommand.CLEAR_ERROR
            assert set(specials[:enter]) == {SpecialCommand.CLEAR_ERROR}
            # Commands keep the motor alive from here on.
            stream_until(server, vm, command(0.3), lambda: abs(state()["pos"] - 0.3) < 3e-3,
                         "position after the recovery")
            assert vm.status is DamiaoStatus.ENABLED
        finally:
            ctl.shutdown()
        server.wait_for("the exit frame of the client's shutdown",
                        lambda: server.specials()[-1:] == [SpecialCommand.EXIT_MOTOR_MODE])
        assert not vm.enabled


# ----------------------------------------------------------------------------- TMotorCANControl


@pytest.fixture
def tmotor_can_manager(channel, monkeypatch) -> Iterator[Callable[[], Any]]:
    """TMotorCANControl's CAN_Manager singleton, its bus a python-can virtual bus.

    The manager's constructor would bring up ``can0`` with ``sudo ip link`` and open a
    SocketCAN bus; its destructor would take ``can0`` down.  Here the singleton is
    made (without its constructor) with a virtual bus and a notifier on it, as the
    constructor would, in a subclass whose destructor does nothing.  ``new()`` makes a
    fresh one (what a restarted program gets).
    """
    from TMotorCANControl.mit_can import CAN_Manager

    class VirtualCanManager(CAN_Manager):
        def __del__(self) -> None:  # the original runs `sudo /sbin/ip link set can0 down`
            pass

    made: list[Any] = []

    def new() -> Any:
        if made:
            made[-1].notifier.stop()
        manager = object.__new__(VirtualCanManager)
        manager.bus = can.Bus(interface="virtual", channel=channel)
        manager.notifier = can.Notifier(bus=manager.bus, listeners=[])
        monkeypatch.setattr(CAN_Manager, "_instance", manager)
        made.append(manager)
        return manager

    yield new
    for manager in made:
        manager.notifier.stop()
        manager.bus.shutdown()


# The client's connection check ends with a 0.1 s sleep after the last reply, so its
# first update() finds the newest reply 0.1 s old and warns of missing data.
@pytest.mark.filterwarnings("ignore:State update requested but no data:RuntimeWarning")
def test_tmotor_can_control_drives_a_virtual_ak80_9(channel, tmotor_can_manager, monkeypatch):
    from TMotorCANControl.mit_can import TMotorManager_mit_can

    vm = VirtualMitMotor(mit_spec("AK80-9", 5, 0), SIM.mit)
    with MotorServer(channel, [vm]) as server:
        tmotor_can_manager()
        # TMotorCANControl reads reply byte 6 as °C without the manual's 40 °C offset,
        # so a 25 °C motor reads 65 there: raise its (default 50 °C) limit.
        dev = TMotorManager_mit_can(motor_type="AK80-9", motor_ID=5, max_mosfett_temp=100)

        # Enter motor mode: the client's connection check wants ten 8-byte replies.
        with dev:
            assert vm.enabled
            # Position commands with kp/kd are followed; the client decodes the replies.
            dev.set_impedance_gains_real_unit(K=KP, B=KD)

            def goto(p: float) -> None:
                dev.position = p
                stream_until(server, vm, dev.update,
                             lambda: abs(vm.position_estimate - p) < 2e-3
                             and abs(vm.velocity_rad_s) < 0.05
                             and abs(dev.position - p) < 3e-3, f"both to read {p} rad")

            goto(1.0)
            assert dev.error == 0 and dev.temperature == 25 + mit.CUBEMARS_TEMPERATURE_OFFSET_C
            assert vm._cmd is not None
            assert (vm._cmd.kp_Nm_per_rad, vm._cmd.kd_Nm_s_per_rad) == pytest.approx(
                (KP, KD), abs=0.13)
            assert dev.velocity == pytest.approx(0.0, abs=0.2)
            goto(-0.5)

            # Zero in motor mode: Katz's firmware (the AK80-9 model) ignores it.
            before = vm.received
            dev.set_zero_position()
            server.wait_handled(vm, before)
            assert vm.zeroes_ignored == 1
            assert vm.position_estimate == pytest.approx(-0.5, abs=2e-3)

            # Outside motor mode it is honoured; re-entering reads zero.
            dev.power_off()
            server.wait_for("exit", lambda: not vm.enabled)
            before = vm.received
            dev.set_zero_position()
            server.wait_handled(vm, before)
            assert vm.position_estimate == pytest.approx(0.0)
            dev.power_on()
            dev.position = 0.0
            stream_until(server, vm, dev.update, lambda: vm.enabled and abs(dev.position) < 1e-3,
                         "the client to read the new zero")
        # Exit motor mode (leaving the with block).
        server.wait_for("exit", lambda: not vm.enabled)

        # Fault: the motor reports over current in byte 7; the client raises with its
        # own text for the code from its listener thread.
        raised: list[BaseException] = []
        monkeypatch.setattr(threading, "excepthook", lambda args: raised.append(args.exc_value))
        dev = TMotorManager_mit_can(motor_type="AK80-9", motor_ID=5, max_mosfett_temp=100)
        with dev:
            dev.set_impedance_gains_real_unit(K=KP, B=KD)
            vm.raise_fault(CubeMarsError.OVER_CURRENT, server.now())
            before = vm.received
            dev.update()
            server.wait_handled(vm, before)
            server.wait_for("the client's listener to fail", lambda: bool(raised))
        assert "Driver board error for device: AK80-9  ID: 5: Over current fault" in str(raised[0])
        # The motor still reports the error in its answer to the client's exit frame;
        # let that answer go out before the restarted client opens its bus.
        server.wait_for("the exit frame", lambda: server.specials()[-1:] == [
            SpecialCommand.EXIT_MOTOR_MODE])
        assert not vm.enabled

        # Recovery: a restarted client (a fresh manager) enters again, which re-arms the
        # motor; the connection check passes and the error code reads 0.
        raised.clear()
        tmotor_can_manager()
        dev = TMotorManager_mit_can(motor_type="AK80-9", motor_ID=5, max_mosfett_temp=100)
        with dev:
            assert vm.enabled and vm.error_code is CubeMarsError.NONE
            dev.set_impedance_gains_real_unit(K=KP, B=KD)
            dev.position = 0.4
            stream_until(server, vm, dev.update, lambda: abs(dev.position - 0.4) < 3e-3,
                         "position after the recovery")
            assert dev.error == 0
        assert raised == []
