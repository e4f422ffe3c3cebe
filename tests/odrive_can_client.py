"""A client nobody here wrote: PyPI ``odrive-can`` (asyncio, ships ODrive's official
CANSimple DBC) driving one virtual ODrive through its public API.

:func:`exercise` is shared by the in-process test (python-can ``virtual`` bus, the
wrist served by its real-time thread) and the cross-process HIL case (``wristctl
sim`` in its own process on ``udp_multicast``).  It paces itself like a client
streaming setpoints at 100 Hz; every wait for the drive is bounded.

odrive-can has no SDO access, so the watchdog is enabled the way ``odrivetool`` would
do it, with RxSdo writes from a second bus handle (wristctl's codec and the drive's
endpoint table).
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable

import can

from wristctl.canbus import odrive
from wristctl.canbus.odrive import sdo
from wristctl.canbus.odrive.endpoints import load_endpoints

NODE = 1  # M1 (a capstan): 0.05 motor turns stay well inside its range
STEP_S = 0.01


async def _until(what: str, cond: Callable[[], bool], timeout_s: float,
                 feed: Callable[[], None] | None = None) -> None:
    """Poll ``cond`` every 10 ms (optionally feeding the drive) for at most ``timeout_s``."""
    for _ in range(round(timeout_s / STEP_S)):
        if cond():
            return
        if feed is not None:
            feed()
        await asyncio.sleep(STEP_S)
    raise AssertionError(f"odrive-can client: {what} not seen within {timeout_s} s")


def enable_watchdog(sdo_bus: can.BusABC, node: int, timeout_s: float) -> None:
    """RxSdo writes of axis0.config.watchdog_timeout and enable_watchdog."""
    eps = load_endpoints()
    for path, value in (("axis0.config.watchdog_timeout", timeout_s),
                        ("axis0.config.enable_watchdog", True)):
        ep = eps[path]
        sdo_bus.send(sdo.encode_rx_sdo(node, odrive.SdoOpcode.WRITE, ep.id,
                                          sdo.pack_sdo_value(value, ep.type)))


async def exercise(bus: can.BusABC, sdo_bus: can.BusABC) -> dict:
    """Run the whole client session on ``bus``; return what it observed."""
    from odrive_can import ODriveCAN
    from odrive_can.odrive import DriveError

    seen: dict = {}
    drv = ODriveCAN(axis_id=NODE, can_bus=bus)
    positions: list[float] = []
    drv.feedback_callback = lambda msg, _d: positions.append(msg.data["Pos_Estimate"])
    await asyncio.wait_for(drv.start(), timeout=10.0)  # waits for a heartbeat
    try:
        drv.check_alive()
        drv.check_errors()
        seen["state_at_start"] = drv.axis_state
        seen["bus"] = await drv.get_bus_voltage_current()
        seen["iq"] = await drv.get_iq()
        # Last of the requests: the drive also sends this frame cyclically on the same
        # id, and odrive-can can queue a second copy as the answer to its next request
        # (its race, on a real ODrive too, whose encoder estimates are cyclic by default).
        seen["encoder"] = await drv.get_encoder_estimates()

        # Closed loop, position setpoints in passthrough.
        drv.clear_errors()
        drv.set_controller_mode("POSITION_CONTROL", "PASSTHROUGH")
        await drv.set_axis_state("CLOSED_LOOP_CONTROL")
        await _until("the position setpoint reached",
                     lambda: bool(positions) and abs(positions[-1] - 0.05) < 1e-3, 5.0,
                     feed=lambda: drv.set_input_pos(0.05))
        seen["after_setpoint"] = positions[-1]

        # Trajectory mode: the drive plans the move back with the limits sent.
        drv.set_controller_mode("POSITION_CONTROL", "TRAP_TRAJ")
        drv.set_traj_vel_limit(0.5)
        drv.set_traj_accel_limits(2.0, 2.0)
        n_before = len(positions)
        drv.set_input_pos(0.0)
        await _until("the trajectory back to 0", lambda: abs(positions[-1]) < 1e-3, 5.0)
        # The planned move is slow (0.5 rev/s, 2 rev/s²): it took several feedback frames.
        seen["trajectory_frames"] = len(positions) - n_before
        seen["after_trajectory"] = positions[-1]

        # Watchdog: enabled over SDO, then the client goes quiet.
        enable_watchdog(sdo_bus, NODE, 0.2)

        def tripped() -> bool:
            try:
                drv.check_errors()
            except DriveError as exc:
                seen["watchdog_error"] = str(exc)
                return True
            return False

        await _until("the watchdog tripping", tripped, 3.0)
        seen["state_after_watchdog"] = drv.axis_state

        # Clear errors, closed loop again, then idle.
        drv.clear_errors()
        await _until("errors cleared", lambda: not tripped(), 2.0)
        drv.set_controller_mode("POSITION_CONTROL", "PASSTHROUGH")
        await drv.set_axis_state("CLOSED_LOOP_CONTROL")
        seen["state_rearmed"] = drv.axis_state
        await drv.set_axis_state("IDLE")
        seen["state_at_end"] = drv.axis_state
    finally:
        drv.stop()  # sends IDLE and joins its reader thread
    return seen


def check(seen: dict) -> None:
    """What the session must have observed, by the ODrive documentation."""
    assert seen["state_at_start"] == "IDLE"
    assert seen["bus"]["Bus_Voltage"] == 24.0 and seen["bus"]["Bus_Current"] >= 0.0
    assert set(seen["encoder"]) == {"Pos_Estimate", "Vel_Estimate"}
    assert set(seen["iq"]) == {"Iq_Setpoint", "Iq_Measured"}
    assert abs(seen["after_setpoint"] - 0.05) < 1e-3
    assert abs(seen["after_trajectory"]) < 1e-3
    # 0.05 rev at 0.5 rev/s with 2 rev/s² ramps: >= 0.2 s, i.e. >= 40 frames at 200 Hz.
    assert seen["trajectory_frames"] >= 30
    assert "WATCHDOG_TIMER_EXPIRED" in seen["watchdog_error"]
    assert seen["state_after_watchdog"] == "IDLE"
    assert seen["state_rearmed"] == "CLOSED_LOOP_CONTROL"
    assert seen["state_at_end"] == "IDLE"
