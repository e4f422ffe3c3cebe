"""The virtual wrist on a python-can bus, against a client written from the ODrive docs.

The client below uses only ``struct`` and python-can, following the CANSimple page of
the ODrive documentation (firmware 0.6): ``id = node_id << 5 | cmd_id``,
Set_Axis_State 0x07 ``<I``, Set_Input_Pos 0x0C ``<fhh`` (vel_ff and torque_ff ×
0.001), Heartbeat 0x01 ``<IBBB``, Get_Encoder_Estimates 0x09 ``<ff``.  It knows
nothing of wristctl.
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Callable, Iterator
from pathlib import Path

import can
import numpy as np
import pytest

from wristctl.canbus.odrive import AxisError
from wristctl.clock import RealClock, SimClock
from wristctl.kinematics import ActuationMap
from wristctl.paths import default_config_file
from wristctl.sim import SimMedium, VirtualWrist
from wristctl.sim.loopback import LoopbackChannel
from wristctl.statics import WristModel

# ---------------------------------------------------------------- the doc client
SET_AXIS_STATE, SET_INPUT_POS, HEARTBEAT, ENCODER, RX_SDO = 0x07, 0x0C, 0x01, 0x09, 0x04
ENDPOINTS = json.loads(default_config_file("odrive_endpoints.json").read_text())["endpoints"]
CLOSED_LOOP, IDLE = 8, 1
NODES = (1, 2, 3)


class DocClient:
    """What a user writes after reading the ODrive CAN docs (no wristctl inside)."""

    def __init__(self, bus: can.BusABC) -> None:
        self.bus = bus
        self.heartbeat: dict[int, tuple[int, int]] = {}
        self.position: dict[int, float] = {}

    def set_state(self, node: int, state: int) -> None:
        self.bus.send(can.Message(arbitration_id=node << 5 | SET_AXIS_STATE,
                                  data=struct.pack("<I", state), is_extended_id=False))

    def set_pos(self, node: int, turns: float, vel_ff: float = 0.0) -> None:
        self.bus.send(can.Message(arbitration_id=node << 5 | SET_INPUT_POS,
                                  data=struct.pack("<fhh", turns, int(vel_ff * 1000), 0),
                                  is_extended_id=False))

    def write_endpoint(self, node: int, path: str, value: float | bool) -> None:
        """RxSdo write, endpoint id and type from the drive's flat_endpoints.json."""
        ep = ENDPOINTS[path]
        fmt = {"float": "<f", "bool": "<?"}[ep["type"]]
        value_bytes = (struct.pack(fmt, value) + bytes(4))[:4]
        self.bus.send(can.Message(arbitration_id=node << 5 | RX_SDO,
                                  data=struct.pack("<BHB", 1, ep["id"], 0) + value_bytes,
                                  is_extended_id=False))

    def request_encoder(self, node: int) -> None:
        self.bus.send(can.Message(arbitration_id=node << 5 | ENCODER, is_remote_frame=True,
                                  is_extended_id=False))

    def read(self, timeout: float = 0.0) -> int:
        n = 0
        msg = self.bus.recv(timeout=timeout)
        while msg is not None:
            node, cmd = msg.arbitration_id >> 5, msg.arbitration_id & 0x1F
            if cmd == HEARTBEAT:
                err, state, _result, _done = struct.unpack("<IBBB", bytes(msg.data)[:7])
                self.heartbeat[node] = (err, state)
            elif cmd == ENCODER and not msg.is_remote_frame:
                self.position[node] = struct.unpack("<ff", bytes(msg.data))[0]
            n += 1
            msg = self.bus.recv(timeout=0.0)
        return n


@pytest.fixture
def pair(virtual_bus: Callable[..., can.BusABC]) -> Iterator[tuple[can.BusABC, can.BusABC]]:
    """A host bus and the wrist's bus on one fresh virtual channel, closed afterwards."""
    with virtual_bus() as host, virtual_bus() as wbus:
        yield host, wbus


def run_for(clock: SimClock, client: DocClient, seconds: float, dt: float = 0.005,
            command: Callable[[float], None] | None = None) -> None:
    end = clock.now() + seconds
    while clock.now() < end - 1e-12:
        if command is not None:
            command(clock.now())
        clock.advance(dt)
        client.read()


# ---------------------------------------------------------------- tests
def test_doc_client_enables_streams_and_reads_back(pair: tuple[can.BusABC, can.BusABC]) -> None:
    host, wbus = pair
    clock = SimClock()
    client = DocClient(host)
    with VirtualWrist(wbus, clock=clock) as wrist:
        for n in NODES:
            client.set_state(n, CLOSED_LOOP)
        targets = {1: 0.02, 2: -0.03, 3: 0.5}

        def command(t: float) -> None:
            for n, x in targets.items():
                client.set_pos(n, x)

        run_for(clock, client, 1.5, command=command)
        assert all(client.heartbeat[n] == (0, CLOSED_LOOP) for n in NODES)
        for n, x in targets.items():
            assert client.position[n] == pytest.approx(x, abs=1e-5)
        # The RTR path answers too.
        client.position.clear()
        client.request_encoder(2)
        clock.advance(0.0001)
        client.read()
        assert client.position == {2: pytest.approx(-0.03, abs=1e-5)}
        joints = wrist.joint_positions()
        assert joints["M1"] == pytest.approx(0.02 * 2 * math.pi, abs=1e-4)
        assert joints["M3"] == pytest.approx(0.5 * 0.002, abs=1e-7)


def test_doc_client_with_blocking_reads_on_the_timing_model() -> None:
    """On a MediumBus a client that waits in recv(timeout) advances simulated time."""
    clock = SimClock()
    medium = SimMedium(clock)
    with medium.connect() as host, medium.connect() as wbus, VirtualWrist(wbus, clock=clock):
        client = DocClient(host)
        client.set_state(1, CLOSED_LOOP)
        while client.heartbeat.get(1, (0, IDLE))[1] != CLOSED_LOOP:
            assert client.read(timeout=0.5) > 0
        assert 0.0 < clock.now() <= 0.11  # the next 10 Hz heartbeat, in simulated time
        assert client.heartbeat[1] == (0, CLOSED_LOOP)


def test_watchdog_trips_when_commands_stop(pair: tuple[can.BusABC, can.BusABC]) -> None:
    host, wbus = pair
    clock = SimClock()
    client = DocClient(host)
    with VirtualWrist(wbus, clock=clock) as wrist:
        # As shipped the watchdog is off: silence keeps the axis armed.
        client.set_state(2, CLOSED_LOOP)
        # The client enables it over SDO, as on a real ODrive.
        client.write_endpoint(1, "axis0.config.watchdog_timeout", 0.2)
        client.write_endpoint(1, "axis0.config.enable_watchdog", True)
        client.set_state(1, CLOSED_LOOP)
        run_for(clock, client, 0.5, command=lambda t: client.set_pos(1, 0.01))
        assert client.heartbeat[1] == (0, CLOSED_LOOP)
        run_for(clock, client, 0.5)  # no more commands: 0.2 s watchdog
        err, state = client.heartbeat[1]
        assert state == IDLE and err & AxisError.WATCHDOG_TIMER_EXPIRED
        assert wrist.drive("M1").counters.watchdog_trips == 1
        assert client.heartbeat[2] == (0, CLOSED_LOOP)
        assert wrist.drive("M2").counters.watchdog_trips == 0


def static_joint_targets() -> dict[str, float]:
    return {"M1": 0.15, "M2": -0.1, "M3": 0.003}


def drive_to(clock: SimClock, client: DocClient, wrist: VirtualWrist,
             joint: dict[str, float], seconds: float = 2.0) -> None:
    turns = {1: joint["M1"] / (2 * math.pi), 2: joint["M2"] / (2 * math.pi),
             3: joint["M3"] / 0.002}
    for n in NODES:
        client.set_state(n, CLOSED_LOOP)
    run_for(clock, client, seconds,
            command=lambda t: [client.set_pos(n, x) for n, x in turns.items()])


def test_static_pose_equals_the_statics_prediction(pair: tuple[can.BusABC, can.BusABC]) -> None:
    host, wbus = pair
    clock = SimClock()
    client = DocClient(host)
    with VirtualWrist(wbus, clock=clock) as wrist:
        drive_to(clock, client, wrist, static_joint_targets())
        sample = wrist.pose_source.latest()
        assert sample is not None and sample.t == pytest.approx(clock.now(), abs=1 / 60)
        joints = wrist.joint_positions()
    model = WristModel.from_config()
    amap = ActuationMap.from_config(model.config)
    rest = amap.rest_lengths_from_motors([joints["M1"], joints["M2"], joints["M3"]])
    expected = model.equilibrium(rest)
    assert np.allclose(sample.position_m, expected.palm_position, atol=1e-9)
    assert np.allclose(sample.quaternion_wxyz, expected.palm_quaternion, atol=1e-8)
    # And the drives really are where they were sent (to the feedback resolution).
    for name, x in static_joint_targets().items():
        assert joints[name] == pytest.approx(x, abs=1e-5)


def test_load_torque_follows_the_tendon_tensions(pair: tuple[can.BusABC, can.BusABC]) -> None:
    host, wbus = pair
    clock = SimClock()
    client = DocClient(host)
    with VirtualWrist(wbus, clock=clock) as wrist:
        drive_to(clock, client, wrist, {"M1": 0.2, "M2": 0.0, "M3": 0.002}, seconds=1.0)
        T = wrist.plant.tendon_tensions
        r = wrist.plant.model.config.transmission.capstan_radius_m
        ratio = wrist.plant.model.config.transmission.pulley_ratio
        # M1 shortens q3 and lengthens q1: it holds r·(T3 − T1) at the capstan.
        assert wrist.drive("M1").load_torque_Nm == pytest.approx(r * (T[2] - T[0]))
        assert T[2] > T[0]
        # M3 (lead 2 mm/rev) holds ratio·ΣT on the nut: τ = F·lead / 2π at the motor.
        assert wrist.drive("M3").load_torque_Nm == pytest.approx(
            ratio * T.sum() * 0.002 / (2 * math.pi))
        # Closed loop at rest: the motor torque equals the load (the integrator holds it).
        assert wrist.drive("M1").torque_Nm == pytest.approx(
            wrist.drive("M1").load_torque_Nm, rel=1e-2)


def test_equilibrium_is_solved_only_when_needed(pair: tuple[can.BusABC, can.BusABC]) -> None:
    host, wbus = pair
    clock = SimClock()
    client = DocClient(host)
    with VirtualWrist(wbus, clock=clock) as wrist:
        idle_start = wrist.plant.solves
        run_for(clock, client, 2.0)  # nothing moves: no solve, even at 60 pose samples/s
        assert wrist.plant.solves == idle_start
        assert wrist.mocap.captured >= 120
        drive_to(clock, client, wrist, static_joint_targets(), seconds=1.0)
        moving = wrist.plant.solves - idle_start
        # Frames arrive at ~800/s; the plant solves at most once per segment between
        # drive events and pose samples, and not at all once settled.
        assert 10 < moving < 400
        settled = wrist.plant.solves
        run_for(clock, client, 1.0, command=lambda t: [
            client.set_pos(n, x) for n, x in
            {1: 0.15 / (2 * math.pi), 2: -0.1 / (2 * math.pi), 3: 1.5}.items()])
        assert wrist.plant.solves - settled < 10


def test_plant_overlay_makes_the_true_wrist_differ(tmp_path: Path,
                                                    pair: tuple[can.BusABC, can.BusABC]) -> None:
    overlay = tmp_path / "plant.yaml"
    overlay.write_text("elements:\n  - {name: q1, stiffness_N_per_m: 10000.0}\n"
                       "  - {name: q3, stiffness_N_per_m: 10000.0}\n", encoding="utf-8")
    host, wbus = pair
    clock = SimClock()
    with VirtualWrist(wbus, plant=overlay, clock=clock) as wrist:
        drive_to(clock, DocClient(host), wrist, static_joint_targets(), seconds=1.0)
        true = wrist.plant.result
        joints = wrist.joint_positions()
    nominal = WristModel.from_config()
    amap = ActuationMap.from_config(nominal.config)
    predicted = nominal.equilibrium(amap.rest_lengths_from_motors(list(joints.values())))
    assert true.model.config.elements[0].stiffness_N_per_m == 10000.0
    assert not np.allclose(true.palm_quaternion, predicted.palm_quaternion, atol=1e-4)


def frame_run(channel: str) -> list[tuple[object, ...]]:
    clock = SimClock()
    with can.Bus(interface="virtual", channel=channel) as host, \
            can.Bus(interface="virtual", channel=channel) as wbus:
        client = DocClient(host)
        with VirtualWrist(wbus, clock=clock, record=True) as wrist:
            for n in NODES:
                client.set_state(n, CLOSED_LOOP)

            def command(t: float) -> None:
                client.set_pos(1, 0.05 * math.sin(2 * math.pi * t), 0.1 * math.cos(t))
                client.set_pos(2, 0.03 * math.cos(2 * math.pi * t))
                client.set_pos(3, 0.2 * t)
                if int(t * 200) % 50 == 0:
                    client.request_encoder(3)

            run_for(clock, client, 2.0, dt=0.003, command=command)
            log = list(wrist.frame_log)
            poses = [s.as_row() for s in wrist.mocap.samples(-1.0)]
    return [(f.t, f.direction, f.arbitration_id, f.is_remote_frame, f.data) for f in log] + poses


def test_two_runs_on_the_simulated_clock_give_identical_frame_logs() -> None:
    a = frame_run("wristctl-det-a")
    b = frame_run("wristctl-det-b")
    assert len(a) > 2000
    assert a == b


def _setpoint_after(sleeps: list[float], probe_s: float) -> tuple[list[float], float, float]:
    """Arm M1 at 0, send it a setpoint at 13.7 ms (between the drives' cyclic frames),
    then sleep the host by ``sleeps`` and to ``probe_s`` after the send: the frame log's
    reception times of the setpoint, and M1's velocity [rev/s] and position [rev]."""
    channel = LoopbackChannel("setpoint-timing")
    clock = SimClock()
    with channel.connect() as host, channel.connect() as wbus, \
            VirtualWrist(wbus, clock=clock, record=True) as wrist:
        client = DocClient(host)
        client.set_state(1, CLOSED_LOOP)
        clock.sleep_until(0.0137)
        client.set_pos(1, 0.02)
        sent = clock.now()
        for dt in sleeps:
            clock.advance(dt)
        clock.sleep_until(sent + probe_s)
        rx = [f.t for f in wrist.frame_log
              if f.direction == "rx" and f.arbitration_id == 1 << 5 | SET_INPUT_POS]
        m1 = wrist.drive("M1")
        return [t - sent for t in rx], m1.velocity_turns_s, m1.position_turns


def test_a_setpoint_acts_at_the_instant_it_is_sent_whatever_the_host_sleeps_next() -> None:
    """On the simulated clock a frame reaches the drive when the host sends it, not at
    the wrist's next event: the rotor is moving 0.2 ms after the send, and one long
    sleep, many short ones or a sleep straight to the next cyclic frame dispatch it at
    the same instant."""
    rx, velocity, _ = _setpoint_after([], 0.0002)
    assert rx == [0.0]
    assert velocity > 0.0  # towards the setpoint (0.02 rev from rest at 0)
    for sleeps in ([], [0.0011] * 30, [0.0003] * 100, [0.0013]):
        rx, _, position = _setpoint_after(sleeps, 0.05)
        assert rx == [0.0], sleeps
        assert 0.0 < position < 0.04, sleeps


def test_real_clock_smoke(pair: tuple[can.BusABC, can.BusABC]) -> None:
    """The background thread answers in real time (bounded waits only)."""
    host, wbus = pair
    client = DocClient(host)
    with VirtualWrist(wbus, clock=RealClock()) as wrist:
        client.set_state(1, CLOSED_LOOP)
        for _ in range(200):  # at most 200 × 10 ms of waiting
            client.read(timeout=0.01)
            client.set_pos(1, 0.0)
            if client.heartbeat.get(1, (0, IDLE))[1] == CLOSED_LOOP:
                break
        assert client.heartbeat[1] == (0, CLOSED_LOOP)
        assert wrist.pose_source.latest() is not None
    assert wrist._thread is None  # joined on exit


def test_the_wrist_skips_only_plant_updates_the_plant_would_refuse() -> None:
    """The wrist does not ask the plant when no rest length can have moved past its
    threshold: whenever it skips, ``WristPlant.update`` itself says no (seeded creep
    of the rotors around a solved pose, below, near and above the threshold)."""
    from wristctl.sim.loopback import LoopbackChannel

    rng = np.random.default_rng(13)
    channel = LoopbackChannel("skip")
    with channel.connect() as bus:
        wrist = VirtualWrist(bus, clock=SimClock())
        plant = wrist.plant
        drives = [wrist.drives[n] for n in plant.motor_names]
        for d, turns in zip(drives, (0.01, -0.02, 0.5), strict=True):
            d.position_turns = turns
        wrist._update_plant(force=True, t=1.0)
        assert wrist._solved_joint is not None
        base = [d.position_turns for d in drives]
        skipped = 0
        for k in range(400):
            scale = 10.0 ** rng.uniform(-12, -5)
            for d, b in zip(drives, base, strict=True):
                d.position_turns = b + scale * rng.standard_normal()
            force = bool(k % 2)
            if wrist._plant_would_refuse(force, 2.0 + k):
                skipped += 1
                saved = plant.result
                assert not plant.update(wrist._plant_joint(), force=force, t=2.0 + k)
                assert plant.result is saved
        assert 50 < skipped < 400  # both branches were exercised


def test_frames_follow_a_node_id_reassigned_by_address() -> None:
    """The wrist looks owners up per arbitration id; an Address assignment moves a
    drive to another node id, and setpoints follow it there (not to the old id)."""
    from wristctl.canbus.odrive import feedback
    from wristctl.sim.loopback import LoopbackChannel

    channel = LoopbackChannel("address")
    with channel.connect() as host, channel.connect() as wbus:
        clock = SimClock()
        with VirtualWrist(wbus, clock=clock) as wrist:
            client = DocClient(host)
            m1 = wrist.drive("M1")
            client.set_state(1, CLOSED_LOOP)
            run_for(clock, client, 0.05, command=lambda _t: client.set_pos(1, 0.01))
            assert m1.loop.input_pos == pytest.approx(0.01)
            host.send(feedback.encode_address(9, m1.serial_number))
            run_for(clock, client, 0.01)
            assert m1.node_id == 9
            unowned = wrist.counters.unowned
            run_for(clock, client, 0.05, command=lambda _t: client.set_pos(9, 0.02))
            assert m1.loop.input_pos == pytest.approx(0.02)
            client.set_pos(1, 0.5)
            clock.advance(0.005)
            assert m1.loop.input_pos == pytest.approx(0.02)
            assert wrist.counters.unowned == unowned + 1
