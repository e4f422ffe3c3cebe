"""A slower reference stepping of the virtual wrist, the baseline of the benchmarks only.

Subclasses of the simulator's classes with a plainer stepping code: per-call
``next_event`` look-ups, the motor cascade through two method calls per sub-step,
the heating applied per step, every frame through the codec's checked entry points
(decode and encode), the fault injector and the held-frame queue, owners found by
asking every drive, a plant ``update`` call per segment with its numpy reductions,
and in the loopback a receiver list built under a lock, a condition notify per frame
and ``BusABC.recv``.  They produce the same frames;
``tools/bench_sim.py`` runs them beside the simulator's own path in one process.  :func:`baseline`
swaps them into the names ``run_scene`` imports.
"""

from __future__ import annotations

import contextlib
import heapq
import math
from collections.abc import Iterator

import can
import numpy as np
from numpy.typing import ArrayLike

import wristctl.sim
import wristctl.sim.loopback
from wristctl.canbus import odrive
from wristctl.canbus.odrive import AxisError, AxisState
from wristctl.clock import SimClock
from wristctl.errors import EquilibriumError
from wristctl.sim.loopback import LoopbackBus, LoopbackChannel
from wristctl.sim.odrive_axis import _COMMANDS, _TIME_EPS, VirtualODriveAxis, _padded, _Timers
from wristctl.sim.plant import WristPlant
from wristctl.sim.wrist import VirtualWrist


class OldTimers(_Timers):
    """:class:`_Timers` with the earliest due time from a generator of ``due`` calls."""

    def earliest(self) -> float:
        if self._earliest is None:
            self._earliest = min((self.due(k) for k in self.rates), default=math.inf)
        return self._earliest


class OldWristPlant(WristPlant):
    """:class:`WristPlant` with the moved rest length from numpy reductions."""

    def update(self, joint: ArrayLike, *, force: bool = False, t: float | None = None) -> bool:
        self.joint = np.asarray(joint, dtype=float).copy()
        if not force and t is not None and t - self._last_solve_t < self.min_interval_s:
            return False
        rest = self.actuation.rest_lengths_from_motors(self.joint)
        moved = float(np.max(np.abs(rest - self._rest)))
        if moved <= (self.forced_threshold_m if force else self.threshold_m) or moved == 0.0:
            return False
        self.result = self._solve(rest, self.result)
        self._rest = rest
        if t is not None:
            self._last_solve_t = t
        return True


class OldODriveAxis(VirtualODriveAxis):
    """:class:`VirtualODriveAxis` with the reference stepping and frame coding."""

    def _power_on(self, t: float) -> None:
        super()._power_on(t)
        self._timers.__class__ = OldTimers

    def handle_owned(self, msg: can.Message, t: float) -> list[can.Message]:
        if self._booting_until is not None:
            return []
        self.counters.received += 1
        cmd = _COMMANDS.get(msg.arbitration_id & odrive.CMD_ID_MASK)
        if cmd is None:
            self.counters.malformed += 1
            return []
        if odrive.is_request(msg):
            self._last_feed = t
            return self._answer_request(msg, t)
        if cmd in odrive.DRIVE_TO_HOST:
            self.counters.unsupported += 1
            return []
        self._last_feed = t
        try:
            return self._command(cmd, _padded(msg, cmd), t)
        except ValueError:
            self.counters.malformed += 1
        return []

    def _frame(self, cmd: odrive.Command, t: float) -> can.Message:
        if cmd is odrive.Command.GET_ENCODER_ESTIMATES:
            msg = odrive.encode_encoder_estimates(self.node_id, self.position_estimate,
                                                  self.velocity_turns_s)
        elif cmd is odrive.Command.GET_IQ:
            msg = odrive.encode_iq(self.node_id, self.iq_A, self.iq_A)
        else:
            return super()._frame(cmd, t)
        msg.timestamp = t
        return msg

    def next_event(self) -> float:
        if self._booting_until is not None:
            return self._booting_until
        t = self._timers.earliest()
        if self._procedure_end is not None and self._procedure_end < t:
            t = self._procedure_end
        if self.watchdog_active:
            t = min(t, self._last_feed + self.config.watchdog_timeout)
        return t

    def advance(self, t: float) -> list[can.Message]:
        out: list[can.Message] = []
        while True:
            t_next = min(t, self.next_event())
            if t_next > self._t:
                self._integrate(t_next)
                self._t = t_next
            self._events(self._t, out)
            if self._t >= t:
                return out

    def _events(self, t: float, out: list[can.Message]) -> None:
        if self._booting_until is not None:
            if t < self._booting_until:
                return
            self._booting_until = None
            self._finish_boot(t)
        if self._procedure_end is not None and t >= self._procedure_end:
            self._procedure_end = None
            self.state = AxisState.IDLE
            self.procedure_result = odrive.ProcedureResult.SUCCESS
        if self.watchdog_active and t >= self._last_feed + self.config.watchdog_timeout:
            self.counters.watchdog_trips += 1
            self._fault(AxisError.WATCHDOG_TIMER_EXPIRED)
        timers = self._timers
        for kind, rate in timers.rates.items():
            if timers.due(kind) <= t + _TIME_EPS:
                timers.count[kind] = math.floor((t - timers.start) * rate + _TIME_EPS * rate) + 1
                timers.advanced()
                if not self.silent:
                    out.append(self._frame(odrive.CYCLIC_COMMANDS[kind], t))

    def _integrate(self, t_end: float) -> None:
        m = self.model
        two_pi_j = 2.0 * math.pi * m.rotor_inertia_kg_m2
        h_max = m.max_step_s
        t = self._t
        self._heat(t_end - t)
        if self.state is not AxisState.CLOSED_LOOP_CONTROL and self.velocity_turns_s == 0.0:
            self.torque_Nm = 0.0
            return
        while t < t_end:
            h = min(h_max, t_end - t)
            if self.state is AxisState.CLOSED_LOOP_CONTROL:
                tau = self._control(h)
                acc = (tau - self.load_torque_Nm
                       - m.viscous_friction_Nm_per_rev_s * self.velocity_turns_s) / two_pi_j
                self.velocity_turns_s += acc * h
                if (m.overspeed_tolerance > 0.0 and abs(self.velocity_turns_s)
                        > m.overspeed_tolerance * self.config.velocity_limit):
                    self._fault(AxisError.VELOCITY_LIMIT_VIOLATION)
            else:
                self.torque_Nm = 0.0
                dv = m.coulomb_friction_Nm / two_pi_j * h
                v = self.velocity_turns_s
                self.velocity_turns_s = 0.0 if abs(v) <= dv else v - math.copysign(dv, v)
            self.position_turns += self.velocity_turns_s * h
            t += h

    def _heat(self, dt: float) -> None:
        m = self.model
        if dt <= 0.0:
            return
        k = 1.0 - math.exp(-dt / m.thermal_time_constant_s)
        loss = self.copper_loss_W
        for attr, r_th in (("_motor_temperature_C", m.motor_thermal_resistance_K_per_W),
                           ("_fet_temperature_C", m.fet_thermal_resistance_K_per_W)):
            now = getattr(self, attr)
            setattr(self, attr, now + k * (m.ambient_temperature_C + r_th * loss - now))


class OldVirtualWrist(VirtualWrist):
    """:class:`VirtualWrist` with the reference stepping (and its drives')."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        for d in self.drives.values():
            if type(d) is VirtualODriveAxis:
                d.__class__ = OldODriveAxis
                d._timers.__class__ = OldTimers
        if type(self.plant) is WristPlant:
            self.plant.__class__ = OldWristPlant

    def _tick(self, t: float, first: can.Message | None = None) -> None:
        with self._lock:
            msg = first if first is not None else self.bus.recv(timeout=0.0)
            received = msg is not None
            while msg is not None:
                self._receive_old(msg, t)
                msg = self.bus.recv(timeout=0.0)
            if not received and t <= self._t and self._next_wakeup() > t:
                return
            out: list[can.Message] = []
            self._advance(t, out)
            while self._held and self._held[0][0] <= t:
                _rel, _seq, direction, held = heapq.heappop(self._held)
                if direction == "rx":
                    self._dispatch(held, t, out)
                else:
                    self._send_now(held, t)
            for frame in out:
                self._send(frame, t)
            if isinstance(self.clock, SimClock):
                self._schedule_wakeup()

    def _receive_old(self, msg: can.Message, t: float) -> None:
        self.counters.rx += 1
        if self.first_command_t is None and self._is_host_command(msg):
            self.first_command_t = t
        if self.record:
            from wristctl.sim.wrist import LoggedFrame

            self.frame_log.append(LoggedFrame.of(t, "rx", msg))
        fate = self.faults.process(msg, t, "rx")
        if fate is not None:
            heapq.heappush(self._held, (fate[0], next(self._seq), "rx", fate[1]))

    def _dispatch(self, msg: can.Message, t: float, out: list[can.Message]) -> None:
        owned = False
        for name, d in self.drives.items():
            if not d.owns(msg):
                continue
            owned = True
            if name in self._deaf:
                continue
            out.extend(d.handle(msg, t))
        if not owned:
            self.counters.unowned += 1

    def _send(self, msg: can.Message, t: float) -> None:
        fate = self.faults.process(msg, t, "tx")
        if fate is None:
            return
        release, frame = fate
        if release > t:
            heapq.heappush(self._held, (release, next(self._seq), "tx", frame))
        else:
            self._send_now(frame, t)

    def _next_event(self) -> float:
        return min([d.next_event() for d in self.drives.values()] + [self._next_pose_t])

    def _schedule_wakeup(self) -> None:
        if not isinstance(self.clock, SimClock) or not self._started:
            return
        now = self.clock.now()
        self._wakeups = {w for w in self._wakeups if w > now}
        t = self._next_wakeup()
        if math.isfinite(t) and t not in self._wakeups:
            self._wakeups.add(t)
            self.clock.call_at(max(t, now), _noop)

    def _advance(self, t: float, out: list[can.Message] | None = None) -> None:
        sink: list[can.Message] = [] if out is None else out
        while True:
            t_next = max(self._t, min(t, self._next_event()))
            for d in self.drives.values():
                sink.extend(d.advance(t_next))
            self._t = t_next
            pose_due = t_next >= self._next_pose_t
            self._update_plant(force=pose_due, t=t_next)
            if pose_due:
                self.mocap.capture(self._next_pose_t, self.plant.palm_position,
                                   self.plant.palm_quaternion)
                self._next_pose_t = self.mocap.next_capture_time(
                    self._next_pose_t + 0.5 * self.mocap.period_s)
            if t_next >= t:
                return

    def _update_plant(self, force: bool, t: float | None = None) -> None:
        joint = self._plant_joint()
        try:
            solved = self.plant.update(joint, force=force, t=t)
        except (ValueError, EquilibriumError) as exc:
            if not self._loads_set:
                raise
            self._plant_fault(joint, exc, self._t if t is None else t)
            return
        if solved or not self._loads_set:
            self._valid_joint = joint
        if not solved and self._loads_set:
            return
        self._loads_set = True
        for spec, effort in zip(self._plant_specs, self.plant.joint_efforts(), strict=True):
            self.drives[spec.name].load_torque_Nm = float(
                spec.torque_from_effort(float(effort)))


def _noop() -> None:
    return None


class OldLoopbackBus(LoopbackBus):
    """:class:`LoopbackBus` with a notify per frame and ``BusABC.recv``."""

    recv = can.BusABC.recv

    def _put(self, msg: can.Message) -> None:
        with self._ready:
            self._queue.append(msg)
            self._ready.notify()


class OldLoopbackChannel(LoopbackChannel):
    """:class:`LoopbackChannel` that builds its receiver list under the lock per frame."""

    def connect(self, *, receive_own_messages: bool = False) -> LoopbackBus:
        bus = OldLoopbackBus(self, receive_own_messages)
        with self._lock:
            self._buses = (*self._buses, bus)
        return bus

    def _deliver(self, sender: LoopbackBus, msg: can.Message) -> None:
        with self._lock:
            receivers = [b for b in self._buses if b is not sender or b.receive_own_messages]
        for bus in receivers:
            bus._put(can.Message(
                timestamp=msg.timestamp, arbitration_id=msg.arbitration_id,
                is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
                is_error_frame=msg.is_error_frame, dlc=msg.dlc, data=msg.data,
                is_rx=True, channel=self.name, check=False,
            ))


@contextlib.contextmanager
def baseline() -> Iterator[None]:
    """Within the block, ``run_scene`` builds the old wrist on the old loopback."""
    saved = wristctl.sim.VirtualWrist, wristctl.sim.loopback.LoopbackChannel
    wristctl.sim.VirtualWrist = OldVirtualWrist
    wristctl.sim.loopback.LoopbackChannel = OldLoopbackChannel
    try:
        yield
    finally:
        wristctl.sim.VirtualWrist, wristctl.sim.loopback.LoopbackChannel = saved


__all__ = ["OldLoopbackChannel", "OldODriveAxis", "OldVirtualWrist", "baseline"]
