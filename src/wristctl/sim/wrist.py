"""The virtual wrist: emulated drives and the statics plant, serving a CAN bus.

:class:`VirtualWrist` puts one virtual drive per configured motor (ODrive CANSimple
or MIT) on a python-can bus and moves the simulated mechanism with them:

    drive rotor positions → joint coordinates (MotorSpec) → tendon rest lengths
    (ActuationMap) → warm-started equilibrium (WristPlant) → palm pose (MocapStream)
    and tendon tensions → load torque on each drive (Iq, torque feedback, lag).

On a :class:`~wristctl.clock.SimClock` it is a clock pump: whenever simulated time
advances it drains ``bus.recv(timeout=0)`` (each frame acting at the instant it was
sent), advances drives and plant to the new time and sends the frames that fell due;
it also schedules clock events at its own
due times (cyclic frames, pose samples, watchdog expiry), so frames leave exactly on
time whatever step the host's loop takes.  No threads, no wall time, no unseeded
randomness: two runs give the same frames in the same order.  With a real clock (the
default) a daemon thread serves the bus with bounded ``recv`` timeouts; it is
stopped and joined on exit, and an exception in it is re-raised there.

No client input stops the serving: a frame a drive cannot parse is counted; a
setpoint the mechanism cannot follow (the plant has no equilibrium there, e.g. rest
lengths ≤ 0) is a hard stop, as on the rig: the rotors stay at the last position
the plant could solve, and every drive that was driving the plant there disarms
with POSITION_LIMIT_VIOLATION in its heartbeat (counted in
:attr:`WristCounters.plant_faults`, the reason in ``last_plant_fault``).
"""

from __future__ import annotations

import heapq
import itertools
import math
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import can
import numpy as np

from wristctl.canbus import mit, odrive
from wristctl.canbus.mit import DamiaoStatus
from wristctl.canbus.odrive import AxisError, layout
from wristctl.canbus.odrive.endpoints import virtual_endpoints
from wristctl.clock import Clock, RealClock, SimClock
from wristctl.config.motors import TWO_PI, MotorsConfig, MotorSpec, load_motors_config
from wristctl.config.wrist import WristConfig, load_wrist_config, overlaid
from wristctl.errors import ConfigError, EquilibriumError
from wristctl.sim.config import SimConfig, load_sim_config
from wristctl.sim.faults import FaultInjector
from wristctl.sim.mit_motor import VirtualMitMotor
from wristctl.sim.odrive import VirtualODriveAxis
from wristctl.sim.plant import WristPlant
from wristctl.sim.pose import MocapStream
from wristctl.sim.prototype import build_plant
from wristctl.sim.sensors import SensorLayer
from wristctl.statics import WristModel

VirtualDrive = VirtualODriveAxis | VirtualMitMotor
_ADDRESS = int(odrive.Command.ADDRESS)
PathLike = str | Path


@dataclass(frozen=True)
class LoggedFrame:
    """One frame the virtual wrist received (``"rx"``) or sent (``"tx"``).

    ``t`` is the simulated (or clock) time [s] at which the wrist handled it.
    """

    t: float
    direction: str
    arbitration_id: int
    is_extended_id: bool
    is_remote_frame: bool
    dlc: int
    data: bytes

    @classmethod
    def of(cls, t: float, direction: str, msg: can.Message) -> LoggedFrame:
        """Log entry for ``msg``."""
        return cls(float(t), direction, msg.arbitration_id, msg.is_extended_id,
                   msg.is_remote_frame, msg.dlc, bytes(msg.data))


@dataclass
class WristCounters:
    """Traffic of the virtual wrist.

    Attributes
    ----------
    rx : int
        Frames taken from the bus, before an injected fault drops or delays them.
    tx : int
        Frames the bus accepted (a frame an injected fault dropped, or the bus
        refused, is not counted).
    unowned : int
        Received frames, as delivered after injected faults, that no virtual drive is
        addressed by (the host's own traffic for other nodes, other devices).
    tx_failed : int
        Sends the bus refused (any ``can.CanError``); a real drive's frame is lost
        then too, so the simulation goes on.
    last_tx_error : str
        The text of the last refused send ("" when none).
    plant_faults : int
        Times the plant could not follow the drives (see the module docstring).
    last_plant_fault : str
        When and why the last plant fault happened ("" when none).
    """

    rx: int = 0
    tx: int = 0
    unowned: int = 0
    tx_failed: int = 0
    last_tx_error: str = ""
    plant_faults: int = 0
    last_plant_fault: str = ""


def _plant_config(plant: PathLike | Sequence[PathLike] | WristConfig | None) -> WristConfig:
    if isinstance(plant, WristConfig):
        return plant
    overlays = () if plant is None else (plant,) if isinstance(plant, (str, Path)) else plant
    return overlaid(load_wrist_config(), tuple(overlays))


class VirtualWrist:
    """Three (or however many are configured) virtual drives plus the plant, on a bus.

    Parameters
    ----------
    bus : can.BusABC
        An open bus (python-can ``virtual``, a :class:`~wristctl.sim.medium.MediumBus`,
        SocketCAN ``vcan0`` …).  The wrist never closes it.
    plant : WristConfig, str, Path, sequence of them, or WristPlant, optional
        The true mechanism: a configuration, ``--plant`` overlay(s) on the built-in
        ``wrist.yaml`` that make it differ from the controller's model, or a ready
        plant; the built-in ``wrist.yaml`` when None.
    clock : Clock, optional
        A :class:`~wristctl.clock.SimClock` (served as a pump, deterministic) or a
        real clock (served by a thread); a :class:`RealClock` when None.
    motors : MotorsConfig, str or Path, optional
        The drives (``motors.yaml``; built-in when None).
    sim : SimConfig, str or Path, optional
        Drive-model and motion-capture parameters (``sim.yaml``; built-in when None).
    faults : FaultInjector, optional
        Frame faults at the wrist's bus boundary; an empty one when None.
    initial_joint : mapping name -> float, optional
        Joint positions at power-on [rad, m]; zero when None.
    record : bool
        Keep :attr:`frame_log`.
    poll_s : float
        Real-clock mode: longest wait in ``bus.recv`` before the thread re-checks its
        timers and the stop flag [s].

    Attributes
    ----------
    drives : dict str -> VirtualODriveAxis or VirtualMitMotor
    plant : WristPlant
    mocap : MocapStream
        The motion-capture stream (also :attr:`pose_source`).
    faults : FaultInjector
    frame_log : list of LoggedFrame
    counters : WristCounters
    first_command_t : float or None
        Clock time of the first data (not remote) frame received: a controller's
        first enable command, sent at its run's t = 0.  None until then.
    """

    def __init__(
        self,
        bus: can.BusABC,
        *,
        plant: WristConfig | PathLike | Sequence[PathLike] | WristPlant | None = None,
        clock: Clock | None = None,
        motors: MotorsConfig | PathLike | None = None,
        sim: SimConfig | PathLike | None = None,
        faults: FaultInjector | None = None,
        initial_joint: Mapping[str, float] | None = None,
        record: bool = False,
        poll_s: float = 0.002,
    ) -> None:
        if not (math.isfinite(poll_s) and poll_s > 0.0):
            raise ValueError(f"poll_s must be finite and > 0 s, got {poll_s}")
        self.bus = bus
        self.clock: Clock = RealClock() if clock is None else clock
        self._simulated = isinstance(self.clock, SimClock)
        self.sim = sim if isinstance(sim, SimConfig) else load_sim_config(sim)
        self.motors = motors if isinstance(motors, MotorsConfig) else load_motors_config(motors)
        if isinstance(plant, WristPlant):
            self.plant = plant
        else:
            # sim.rig (the virtual prototype's physics) makes it more than the model.
            self.plant = build_plant(WristModel.from_wrist_config(_plant_config(plant)),
                                     self.sim.rig,
                                     threshold_m=self.sim.plant.recompute_threshold_m,
                                     forced_threshold_m=self.sim.plant.pose_threshold_m,
                                     min_interval_s=self.sim.plant.min_solve_interval_s)
        self.faults = FaultInjector(self.sim.mocap.seed) if faults is None else faults
        self.record = record
        self.frame_log: list[LoggedFrame] = []
        self.counters = WristCounters()
        self.first_command_t: float | None = None
        self.poll_s = float(poll_s)
        self._lock = threading.RLock()

        t0 = self.clock.now()
        self._t = t0
        self._served_from = t0  # the clock's time at start() (the simulated clock's)
        joint0 = dict(initial_joint or {})
        unknown = sorted(set(joint0) - set(self.motors.names))
        if unknown:
            raise ValueError(f"initial_joint names unknown motors {unknown}; "
                             f"configured: {list(self.motors.names)}")
        self.drives: dict[str, VirtualDrive] = {}
        endpoints = virtual_endpoints()
        for spec in self.motors.motors:
            turns = float(spec.turns_from_joint(float(joint0.get(spec.name, 0.0))))
            if spec.protocol == "odrive":
                self.drives[spec.name] = VirtualODriveAxis(spec, self.sim.odrive, t0, turns,
                                                           endpoints)
            else:
                self.drives[spec.name] = VirtualMitMotor(spec, self.sim.mit, t0, turns * TWO_PI)
        missing = [n for n in self.plant.motor_names if n not in self.drives]
        if missing:
            raise ConfigError(self.motors.source, "motors",
                              f"no drive for {', '.join(missing)}: the wrist's transmission "
                              f"needs drives named {list(self.plant.motor_names)}")
        self.sensors = SensorLayer(self.sim.sensors, [
            m.node_id for m in self.motors.motors if m.protocol == "odrive"])
        self._plant_specs: list[MotorSpec] = [self.drives[n].spec for n in self.plant.motor_names]
        self._drive_list: list[VirtualDrive] = list(self.drives.values())
        self._solved_t = -math.inf  # time of the last plant solve at a known time [s]
        # Joints of the plant's last solve (None until the wrist has seen one), and per
        # joint the largest |d rest length / d joint| of the (linear) actuation map: a
        # bound on how far the rest lengths have moved since, without numpy.
        self._solved_joint: list[float] | None = None
        # Per plant motor: its drive, whether it counts in turns (ODrive) or rad (MIT),
        # and the transmission of MotorSpec.joint_from_turns, looked up once.
        self._plant_axes = [(d, isinstance(d, VirtualODriveAxis), s.sign, s.zero_offset_turns,
                             s.turns_per_joint_unit)
                            for s, d in ((s, self.drives[s.name]) for s in self._plant_specs)]
        self._rest_gain = [float(g) for g in np.max(np.abs(self.plant.actuation.matrix), axis=0)]
        self._pose_result: object = None  # the plant result self._pose was taken from
        self._pose: tuple[np.ndarray, np.ndarray] | None = None
        self._deaf: set[str] = set()
        # Drives owning a plain data frame, per arbitration id (see _dispatch).
        self._owners: dict[int, tuple[tuple[str, VirtualDrive], ...]] = {}

        m = self.sim.mocap
        # Ten seconds of history is what readers use (sim --pose-csv polls it); more
        # would grow memory by ~30 MB over an hour-long run.
        self.mocap = MocapStream(m.rate_hz, m.latency_s, m.position_noise_std_m,
                                 m.orientation_noise_std_rad, m.seed, clock_now=self.clock.now,
                                 maxlen=math.ceil(10.0 * m.rate_hz))
        self._next_pose_t = self.mocap.next_capture_time(t0)
        self._held: list[tuple[float, int, str, can.Message]] = []  # delayed frames
        self._seq = itertools.count()
        # Wake-up times scheduled on the clock and not passed yet, as a heap: the
        # earliest is dropped first as time passes.
        self._wakeups: list[float] = []
        self._started = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        self._loads_set = False
        self._update_plant(force=True)
        self._valid_joint = self._plant_joint()

    # ----------------------------------------------------------------- public API
    @property
    def pose_source(self) -> MocapStream:
        """The palm-pose stream (a :class:`~wristctl.sim.pose.PoseSource`)."""
        return self.mocap

    def drive(self, name: str) -> VirtualDrive:
        """The virtual drive of motor ``name``."""
        try:
            return self.drives[name]
        except KeyError:
            raise KeyError(f"no drive {name!r}; configured: {list(self.drives)}") from None

    def joint_positions(self) -> dict[str, float]:
        """True joint positions of every motor [rad at the capstan, m of nut travel]."""
        with self._lock:
            return {n: self._joint_of(d) for n, d in self.drives.items()}

    def start(self) -> VirtualWrist:
        """Start serving the bus (idempotent); :meth:`__enter__` calls it."""
        with self._lock:
            if self._started:
                return self
            self._started = True
            if isinstance(self.clock, SimClock):
                self._served_from = self.clock.now()  # (see _tick)
                self.clock.add_pump(self._tick)
                self._schedule_wakeup()
            else:
                self._stop.clear()
                self._thread = threading.Thread(target=self._run, name="VirtualWrist",
                                                daemon=True)
                self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving the bus and join the thread (idempotent).

        Raises
        ------
        BaseException
            Whatever stopped the real-time thread, if something did.
        """
        with self._lock:
            if not self._started:
                return
            self._started = False
            if isinstance(self.clock, SimClock):
                self.clock.remove_pump(self._tick)
            thread, self._thread = self._thread, None
        if thread is not None:
            self._stop.set()
            thread.join(timeout=5.0)
            if thread.is_alive():
                raise RuntimeError("the virtual wrist thread did not stop within 5 s")
        self.check()

    def check(self) -> None:
        """Re-raise the exception that stopped the real-time thread, if any."""
        if self.error is not None:
            err, self.error = self.error, None
            raise err

    def __enter__(self) -> VirtualWrist:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc is None:
            self.stop()
            return
        try:
            self.stop()
        except Exception as stop_exc:  # keep the body's exception primary, chain ours
            raise exc from stop_exc

    # ----------------------------------------------------------------- drive faults
    def silence(self, name: str, *, deaf: bool = True) -> None:
        """Make drive ``name`` go silent: it sends nothing, and (``deaf``) hears nothing.

        A deaf drive is one cut off the bus (a broken transceiver or cable): its
        watchdog trips because no command reaches it.
        """
        with self._lock:
            self._advance(self.clock.now())
            self.drive(name).silent = True
            if deaf:
                self._deaf.add(name)

    def unsilence(self, name: str) -> None:
        """Reconnect drive ``name``."""
        with self._lock:
            self._advance(self.clock.now())
            self.drive(name).silent = False
            self._deaf.discard(name)

    def raise_error(self, name: str, bits: AxisError | int = AxisError.DRV_FAULT) -> None:
        """Drive ``name`` faults now with ODrive error ``bits`` (disarms, as a real one).

        For an MIT motor, ``bits`` is a DAMIAO status (default OVER_CURRENT).
        """
        with self._lock:
            t = self.clock.now()
            self._advance(t)
            d = self.drive(name)
            if isinstance(d, VirtualODriveAxis):
                d.raise_error(bits, t)
            else:
                status = DamiaoStatus.OVER_CURRENT if bits == AxisError.DRV_FAULT else bits
                d.raise_fault(DamiaoStatus(int(status)), t)
            self._schedule_wakeup()

    def reboot(self, name: str) -> None:
        """Reboot drive ``name`` now (ODrive only; see :meth:`VirtualODriveAxis.reboot`)."""
        with self._lock:
            t = self.clock.now()
            self._advance(t)
            d = self.drive(name)
            if not isinstance(d, VirtualODriveAxis):
                raise ValueError(f"{name} is an MIT motor; only ODrive axes model a reboot")
            d.reboot(t)
            self._schedule_wakeup()

    # ----------------------------------------------------------------- serving
    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                wait = min(self.poll_s, max(0.0, self._next_wakeup() - self.clock.now()))
                msg = self.bus.recv(timeout=wait)
                self._tick(self.clock.now(), msg)
        except BaseException as exc:  # re-raised by stop() in the owner's thread
            self.error = exc

    def _tick(self, t: float, first: can.Message | None = None) -> None:
        """Serve the bus at ``t``: take every waiting frame (``first`` and the rest),
        advance to ``t``, dispatch the frames due and send what falls due (the clock's
        pump, called with ``t`` alone).

        On a simulated clock the frames waiting at a pump were sent at the instant the
        wrist last served: the clock runs its pumps at every instant it stops at, and
        a host (or a callback) runs only after them.  They are dispatched there,
        before the drives move on, as a real drive applies a setpoint when it arrives
        (a bus's wire time is :class:`~wristctl.sim.medium.SimMedium`'s to model,
        which delivers at the frame's arrival).  A real clock's thread is woken by
        the arrival itself, at ``t``.  Frames that were waiting when the wrist
        started serving are dispatched at that instant.
        """
        with self._lock:
            msg = first if first is not None else self.bus.recv(timeout=0.0)
            if msg is None and t <= self._t and self._next_wakeup() > t:
                # Pumps run again at the same instant for every clock event (the timing
                # model schedules several per frame); nothing new, no work.
                return
            out: list[can.Message] = []
            if msg is None:
                now: list[can.Message] = []
            elif self._simulated:
                if self._t < self._served_from:  # the first pump after a late start
                    self._advance(self._served_from, out)
                sent = self._t
                arrived = self._receive(msg, sent)
                if arrived:
                    self._dispatch(arrived, sent, out)
                now = []
            else:
                now = self._receive(msg, t)
            self._advance(t, out)
            held = self._held
            while held and held[0][0] <= t:
                _rel, _seq, direction, frame = heapq.heappop(held)
                if direction == "rx":
                    self._dispatch((frame,), t, out)
                else:
                    self._send_now(frame, t)
            if now:
                self._dispatch(now, t, out)
            for frame in out:
                self._send(frame, t)
            if self._simulated:
                self._schedule_wakeup()

    def _receive(self, msg: can.Message, t: float) -> list[can.Message]:
        """Take ``msg`` and every frame waiting behind it: count and log each; return
        those to dispatch at ``t``, in order (a frame a fault rule delays goes to the
        held frames instead).

        Frames held from earlier all sort before the ones received now (their release
        time is at most ``t``, their sequence number smaller), so dispatching the due
        held frames first and then the returned ones is the order of one queue.
        """
        recv, counters, record = self.bus.recv, self.counters, self.record
        rules = self.faults.rules  # (the injector's list, changed in place)
        now: list[can.Message] = []
        while msg is not None:
            counters.rx += 1
            if self.first_command_t is None and self._is_host_command(msg):
                self.first_command_t = t
            if record:
                self.frame_log.append(LoggedFrame.of(t, "rx", msg))
            if not rules:
                now.append(msg)
            else:
                fate = self.faults.process(msg, t, "rx")
                if fate is not None:
                    heapq.heappush(self._held, (fate[0], next(self._seq), "rx", fate[1]))
            msg = recv(timeout=0.0)
        return now

    def _is_host_command(self, msg: can.Message) -> bool:
        """A data frame a host sends to one of the drives (not a request, not the echo of
        a drive's own frame, which some buses such as udp_multicast hand back)."""
        if msg.is_remote_frame or msg.is_error_frame or msg.is_extended_id:
            return False
        aid = msg.arbitration_id
        for m in self.motors.motors:
            if m.protocol == "odrive" and aid >> layout.CMD_ID_BITS == m.node_id:
                try:
                    return odrive.Command(aid & layout.CMD_ID_MASK) not in layout.DRIVE_TO_HOST
                except ValueError:
                    return False
            if m.protocol == "mit" and aid == m.node_id:
                return True
        return False

    def _dispatch(self, frames: Sequence[can.Message], t: float,
                  out: list[can.Message]) -> None:
        """Hand each of ``frames`` to every drive that owns it, in order; all drives are
        at ``t`` already.

        Who owns a plain data frame (standard id, not an ODrive Address frame or the
        DAMIAO register id, whose owners depend on the payload) depends on its id
        alone, so the owners are looked up once per id; any other frame may change a
        node id (an Address assignment), so it is routed by ``owns`` and forgets the
        look-ups.
        """
        owners_of, deaf, counters = self._owners, self._deaf, self.counters
        for msg in frames:
            aid = msg.arbitration_id
            owners = owners_of.get(aid)
            if owners is None or msg.is_extended_id or msg.is_error_frame \
                    or msg.is_remote_frame:
                # (a plain data frame's id is in the look-ups only once it was routed)
                if (msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame
                        or aid & layout.CMD_ID_MASK == _ADDRESS
                        or aid == mit.DAMIAO_REGISTER_ID):
                    self._route(msg, t, out)
                    continue
                owners = owners_of[aid] = tuple(
                    (name, d) for name, d in self.drives.items() if d.owns(msg))
            if not owners:
                counters.unowned += 1
                continue
            for name, d in owners:
                if name not in deaf:
                    answers = d.handle_owned(msg, t)
                    if answers:
                        out.extend(answers)

    def _route(self, msg: can.Message, t: float, out: list[can.Message]) -> None:
        """Hand ``msg``, a frame whose owners may depend on its payload, to every drive
        that owns it, and forget the owners looked up per id."""
        self._owners.clear()
        owned = False
        for name, d in self.drives.items():
            if not d.owns(msg):
                continue
            owned = True
            if name not in self._deaf:
                out.extend(d.handle_owned(msg, t))
        if not owned:
            self.counters.unowned += 1

    def _send(self, msg: can.Message, t: float) -> None:
        msg = self.sensors.apply(msg)
        if not self.faults.rules:
            self._send_now(msg, t)
            return
        fate = self.faults.process(msg, t, "tx")
        if fate is None:
            return
        release, frame = fate
        if release > t:
            heapq.heappush(self._held, (release, next(self._seq), "tx", frame))
        else:
            self._send_now(frame, t)

    def _send_now(self, msg: can.Message, t: float) -> None:
        msg.timestamp = t
        try:
            self.bus.send(msg, timeout=0.0)
        except can.CanError as exc:
            # A real drive's frame is lost when the bus refuses it; count it.
            self.counters.tx_failed += 1
            self.counters.last_tx_error = str(exc)
            return
        self.counters.tx += 1
        if self.record:
            self.frame_log.append(LoggedFrame.of(t, "tx", msg))

    # ----------------------------------------------------------------- simulation
    def _plant_fault(self, joint: np.ndarray, exc: Exception, t: float) -> None:
        """The plant cannot follow ``joint``: hard stop at the last solvable position,
        and disarm every drive that moved away from it."""
        self.counters.plant_faults += 1
        self.counters.last_plant_fault = f"t = {t:.4f} s: {exc}"
        blamed = self._culprits(joint)
        for j, spec in enumerate(self._plant_specs):
            if not blamed[j]:
                continue
            d = self.drives[spec.name]
            _hard_stop(d, spec, float(self._valid_joint[j]))
            if isinstance(d, VirtualODriveAxis):
                d.raise_error(AxisError.POSITION_LIMIT_VIOLATION, t)
            else:
                d.raise_fault(DamiaoStatus.OVER_CURRENT, t)

    def _culprits(self, joint: np.ndarray) -> list[bool]:
        """Per plant motor: did its own move take the mechanism out of range?

        A motor is blamed if moving it alone from the last solvable position makes a
        rest length non-positive; when no single motor does (the solver failed on a
        combination), every motor whose own move changed a rest length by more than
        the plant's re-solve threshold is (a holding servo's creep is not a move).
        """
        amap = self.plant.actuation
        base = amap.rest_lengths_from_motors(self._valid_joint)
        alone_rest = []
        for j in range(len(joint)):
            alone = self._valid_joint.copy()
            alone[j] = joint[j]
            alone_rest.append(amap.rest_lengths_from_motors(alone))
        blamed = [bool(np.any(r <= 0.0)) for r in alone_rest]
        if any(blamed):
            return blamed
        return [bool(np.max(np.abs(r - base)) > self.plant.threshold_m) for r in alone_rest]

    def _joint_of(self, d: VirtualDrive) -> float:
        if isinstance(d, VirtualODriveAxis):
            return float(d.spec.joint_from_turns(float(d.position_turns)))
        return float(d.spec.joint_from_turns(float(d.position_rad) / TWO_PI))

    def _next_wakeup(self) -> float:
        """The earliest event of a drive, the motion capture or a held frame [s]."""
        t = self._next_pose_t
        for d in self._drive_list:
            e = d.next_event()
            if e < t:
                t = e
        if self._held:
            t = min(t, self._held[0][0])
        return t

    def _schedule_wakeup(self) -> None:
        if not self._simulated or not self._started:
            return
        now = self.clock.now()
        wakeups = self._wakeups
        while wakeups and wakeups[0] <= now:
            heapq.heappop(wakeups)
        t = self._next_wakeup()
        if t not in wakeups and math.isfinite(t):
            heapq.heappush(wakeups, t)
            self.clock.call_at(now if now > t else t, _noop)  # = max(t, now)

    def _advance(self, t: float, out: list[can.Message] | None = None) -> None:
        """Advance drives, plant and motion capture to ``t``, in segments at events.

        Each segment ends at the earliest event of a drive or of the motion capture
        (or at ``t``).
        """
        sink: list[can.Message] = [] if out is None else out
        drives = self._drive_list
        plant = self.plant
        while True:
            # = max(self._t, min(t, earliest drive or pose event)), min's and max's choices
            e = self._next_pose_t
            for d in drives:
                ev = d.next_event()
                if ev < e:
                    e = ev
            t_next = e if e < t else t
            if not t_next > self._t:
                t_next = self._t
            for d in drives:
                frames = d.advance(t_next)  # (each drive keeps the event it was asked)
                if frames:
                    sink.extend(frames)
            self._t = t_next
            pose_due = t_next >= self._next_pose_t
            if (pose_due or not self._loads_set
                    or t_next - self._solved_t >= plant.min_interval_s):
                # (the first test of _plant_would_refuse, without two calls: within the
                # plant's minimum interval of the last solve only a pose sample asks)
                self._update_plant(force=pose_due, t=t_next)
            if pose_due:
                result = self.plant.result
                if self._pose is None or result is not self._pose_result:
                    self._pose = (self.plant.palm_position, self.plant.palm_quaternion)
                    self._pose_result = result
                self.mocap.capture(self._next_pose_t, *self._pose)
                self._next_pose_t = self.mocap.next_capture_time(
                    self._next_pose_t + 0.5 * self.mocap.period_s)
            if t_next >= t:
                return

    def _joints(self) -> list[float]:
        """Joint positions of the plant's motors, in its order: the arithmetic of
        :meth:`~wristctl.config.motors.MotorSpec.joint_from_turns` on floats."""
        return [sign * ((d.position_turns if odrv else d.position_rad / TWO_PI) - off) / tpj
                for d, odrv, sign, off, tpj in self._plant_axes]

    def _plant_joint(self) -> np.ndarray:
        return np.array(self._joints())

    def _update_plant(self, force: bool, t: float | None = None) -> None:
        """Re-solve the plant if it would, and hand the drives its load torques.

        The wrist does not ask when the plant would refuse anyway: within its
        ``min_solve_interval_s`` of the last solve with no pose sample due (it refuses
        before it looks at the joints), or when no rest length can have moved by more
        than the plant's threshold since its last solve (a bound from the actuation
        map's largest gains: a settling servo creeps by far less between solves).
        ``plant.joint`` then keeps the joints of the last question.
        """
        if self._loads_set and self._plant_would_refuse(force, t):
            return
        joints = self._joints()
        joint = np.array(joints)
        try:
            solved = self.plant.update(joint, force=force, t=t)
        except (ValueError, EquilibriumError) as exc:
            if not self._loads_set:
                raise  # the initial pose itself is impossible: a configuration error
            self._plant_fault(joint, exc, self._t if t is None else t)
            return
        if solved:
            self._solved_joint = joints  # (the floats joint was made of)
            if t is not None:
                self._solved_t = t
        if solved or not self._loads_set:
            self._valid_joint = joint  # the last position the plant has solved
        if not solved and self._loads_set:
            return
        self._loads_set = True
        for (d, *_), spec, effort in zip(self._plant_axes, self._plant_specs,
                                         self.plant.joint_efforts().tolist(), strict=True):
            d.load_torque_Nm = float(spec.torque_from_effort(effort))

    def _plant_would_refuse(self, force: bool, t: float | None) -> bool:
        """True if :meth:`WristPlant.update` would not solve now (see :meth:`_update_plant`)."""
        plant = self.plant
        if not force and t is not None and t - self._solved_t < plant.min_interval_s:
            return True
        if self._solved_joint is None:
            return False
        bound = 0.0
        # (each joint as _joints computes it, without building its list)
        for (d, odrv, sign, off, tpj), g, ref in zip(self._plant_axes, self._rest_gain,
                                                     self._solved_joint, strict=True):
            joint = sign * ((d.position_turns if odrv else d.position_rad / TWO_PI) - off) / tpj
            bound += g * abs(joint - ref)
        thr = plant.forced_threshold_m if force else plant.threshold_m
        # The margin covers the rounding of the plant's own rest-length arithmetic.
        return bound == 0.0 or bound < thr * (1.0 - 1e-6) - 1e-15


def _hard_stop(drive: VirtualDrive, spec: MotorSpec, joint: float) -> None:
    """Put ``drive``'s rotor back at joint position ``joint``, at rest."""
    turns = float(spec.turns_from_joint(float(joint)))
    if isinstance(drive, VirtualODriveAxis):
        drive.position_turns, drive.velocity_turns_s = turns, 0.0
    else:
        drive.position_rad, drive.velocity_rad_s = turns * TWO_PI, 0.0


def _noop() -> None:
    return None
