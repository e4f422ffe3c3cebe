"""One rig assembly: the drives' bus (a given one, or the built-in virtual wrist on an
in-process channel), an optional recording of its frames, and the motor driver.

``wristctl run`` (:func:`wristctl.session.run_scene`) and the homing
(:func:`wristctl.calibration.zero.run_homing`) both open their rig here.
"""

from __future__ import annotations

import contextlib
import uuid
from dataclasses import dataclass
from typing import Any

import can

from wristctl.canbus.driver import MotorDriver
from wristctl.canbus.echo import without_self_echo
from wristctl.canbus.odrive.endpoints import EndpointTable, virtual_endpoints
from wristctl.clock import Clock, RealClock, SimClock
from wristctl.config.motors import MotorsConfig
from wristctl.config.wrist import WristConfig
from wristctl.control.recorder import RecordingBus, log_channel
from wristctl.pose import PoseSource


@dataclass
class Rig:
    """What :func:`open_rig` opened.

    Attributes
    ----------
    driver : MotorDriver
        Over the (recording) bus.
    clock : Clock
    bus : can.BusABC
        The bus the driver talks over (the recording wrapper when recording).
    wrist : VirtualWrist or None
        The built-in virtual wrist, when no bus was given.
    pose_source : PoseSource or None
        The virtual wrist's motion capture, or the one passed in.
    """

    driver: MotorDriver
    clock: Clock
    bus: can.BusABC
    wrist: Any | None
    pose_source: PoseSource | None


def open_rig(stack: contextlib.ExitStack, motors: MotorsConfig, *,
             bus: can.BusABC | None = None, clock: Clock | None = None,
             realtime: bool = False, spin_s: float | None = None,
             plant: WristConfig | None = None, sim: Any | None = None,
             logger: can.Listener | None = None, driver_motors: MotorsConfig | None = None,
             pose_source: PoseSource | None = None, name: str = "wristctl",
             endpoints: EndpointTable | None = None, drive_watchdog: bool = True) -> Rig:
    """Open a rig whose every resource ``stack`` closes.

    Parameters
    ----------
    stack : contextlib.ExitStack
        Owns the channel, the virtual wrist and the recording wrapper.
    motors : MotorsConfig
        The drives (the virtual wrist's, and the driver's unless ``driver_motors``).
    bus : can.BusABC, optional
        The drives' bus; None starts the built-in virtual wrist on an in-process
        channel.
    clock : Clock, optional
        Default: a :class:`SimClock` for the virtual wrist (a :class:`RealClock` when
        ``realtime``), otherwise a :class:`RealClock`.
    realtime : bool
        Run the virtual wrist in real time.
    spin_s : float, optional
        The default RealClock's spin before a deadline [s] (its own default when None).
    plant : WristConfig, optional
        The virtual wrist's true mechanism (built-in ``wrist.yaml`` when None).
    sim : SimConfig, optional
        The virtual wrist's drive and motion-capture models (built-in when None).
    logger : can.Listener, optional
        Receives every frame sent and received, stamped by the clock.
    driver_motors : MotorsConfig, optional
        The driver's view of the drives when it differs (homing limits).
    pose_source : PoseSource, optional
        Motion capture on a real bus (the virtual wrist brings its own).
    name : str
        Prefix of the in-process channel's name.
    endpoints : EndpointTable, optional
        The drives' SDO endpoint table; None: the built-in virtual ODrive's on the
        built-in virtual wrist, ``odrive_endpoints.json`` in use on a given bus.
    drive_watchdog : bool
        Check the firmware and arm the drives' watchdogs before closed loop
        (:class:`~wristctl.canbus.driver.MotorDriver`).

    Notes
    -----
    A given bus that echoes the host's own frames (``udp_multicast``) is wrapped so
    that they reach neither the driver nor the recording
    (:func:`~wristctl.canbus.echo.without_self_echo`); the recording logs every frame
    on one channel (:func:`~wristctl.control.recorder.log_channel`).
    """
    wrist = None
    bus_channel = 0
    if bus is None:
        if clock is None:
            clock = _real_clock(spin_s) if realtime else SimClock()
        bus, wrist = start_virtual_wrist(stack, motors, clock, plant=plant, sim=sim, name=name)
        pose_source = wrist.pose_source
        if endpoints is None:
            endpoints = virtual_endpoints()
    else:
        if clock is None:
            clock = _real_clock(spin_s)
        filtered = without_self_echo(bus)
        if filtered is not bus:
            stack.callback(filtered.shutdown)
        bus_channel = log_channel(bus)
        bus = filtered
    if logger is not None:
        bus = RecordingBus(bus, logger, clock.now, bus_channel)
        stack.callback(bus.shutdown)
    driver = MotorDriver(bus, driver_motors or motors, clock=clock, endpoints=endpoints,
                         drive_watchdog=drive_watchdog)
    return Rig(driver, clock, bus, wrist, pose_source)


def start_virtual_wrist(stack: contextlib.ExitStack, motors: MotorsConfig, clock: Clock, *,
                        plant: WristConfig | None = None, sim: Any | None = None,
                        name: str = "wristctl") -> tuple[can.BusABC, Any]:
    """The built-in virtual wrist on a fresh in-process channel.

    Parameters
    ----------
    stack : contextlib.ExitStack
        Closes the channel's two ends and the wrist.
    motors : MotorsConfig
    clock : Clock
        Serves the wrist (a SimClock: deterministic, as a pump).
    plant, sim
        As for :func:`open_rig`.
    name : str
        Prefix of the channel's name.

    Returns
    -------
    host_bus : can.BusABC
        The host's end of the channel (wrap it, e.g. in a fault-injecting bus, and
        pass it to :func:`open_rig` as ``bus``).
    wrist : VirtualWrist
    """
    from wristctl.sim import VirtualWrist
    from wristctl.sim.loopback import LoopbackChannel

    channel = LoopbackChannel(f"{name}-{uuid.uuid4().hex[:8]}")
    host_bus = stack.enter_context(channel.connect())
    dev_bus = stack.enter_context(channel.connect())
    wrist = stack.enter_context(VirtualWrist(dev_bus, plant=plant, clock=clock, motors=motors,
                                             sim=sim))
    return host_bus, wrist


def _real_clock(spin_s: float | None) -> RealClock:
    return RealClock() if spin_s is None else RealClock(spin_s)
