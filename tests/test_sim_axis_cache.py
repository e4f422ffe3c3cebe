"""What the virtual ODrive keeps between calls follows every change that reaches it.

The axis keeps its next event and the constants its cascade derives from the
configuration from one call to the next; these tests change each input of them the
ways a host (frames, SDO) or a test (attributes) can, and check the axis answers for
the new values, not the kept ones.
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from wristctl.canbus.odrive import AxisState, InputMode, SdoOpcode, commands, sdo
from wristctl.canbus.odrive.endpoints import virtual_endpoints
from wristctl.config.motors import load_motors_config
from wristctl.sim.config import load_sim_config
from wristctl.sim.odrive import VirtualODriveAxis

SIM = load_sim_config()
M1 = load_motors_config().motor("M1")
N = M1.node_id
# No cyclic messages: the watchdog (or a procedure, or the boot) is the only event.
QUIET = dataclasses.replace(M1, cyclic_rates_hz={})


def quiet_axis(**model_changes: object) -> VirtualODriveAxis:
    return VirtualODriveAxis(QUIET, dataclasses.replace(SIM.odrive, **model_changes), t0=0.0)


def enable(ax: VirtualODriveAxis, t: float) -> None:
    ax.handle(commands.encode_set_axis_state(N, AxisState.CLOSED_LOOP_CONTROL), t)
    assert ax.state is AxisState.CLOSED_LOOP_CONTROL


def write(ax: VirtualODriveAxis, path: str, value: float | bool, kind: str, t: float) -> None:
    ep = virtual_endpoints()[path]
    ax.handle(sdo.encode_rx_sdo(N, SdoOpcode.WRITE, ep.id, sdo.pack_sdo_value(value, kind)), t)


def test_next_event_follows_the_feed_the_state_and_the_watchdog_settings() -> None:
    ax = quiet_axis(enable_watchdog=True, watchdog_timeout_s=0.1)
    assert ax.next_event() == math.inf  # idle: the watchdog does not run
    enable(ax, 0.0)
    assert ax.next_event() == pytest.approx(0.1)
    ax.handle(commands.encode_set_input_pos(N, 0.0, 0.0, 0.0), 0.05)  # a feed
    assert ax.next_event() == pytest.approx(0.15)
    ax.handle(commands.encode_set_input_pos(N, 0.0, 0.0, 0.0), 0.06)
    assert ax.next_event() == pytest.approx(0.16)
    write(ax, "axis0.config.watchdog_timeout", 0.3, "float", 0.07)  # SDO, also a feed
    assert ax.next_event() == pytest.approx(0.37)
    write(ax, "axis0.config.enable_watchdog", False, "bool", 0.08)
    assert ax.next_event() == math.inf
    write(ax, "axis0.config.enable_watchdog", True, "bool", 0.09)
    assert ax.next_event() == pytest.approx(0.39)
    ax.handle(commands.encode_set_axis_state(N, AxisState.IDLE), 0.1)
    assert ax.next_event() == math.inf
    enable(ax, 0.2)
    assert ax.next_event() == pytest.approx(0.5)
    ax.state = AxisState.IDLE  # written directly, as a test may
    assert ax.next_event() == math.inf


def test_next_event_follows_a_trip_a_reboot_and_a_procedure() -> None:
    ax = quiet_axis(enable_watchdog=True, watchdog_timeout_s=0.1)
    enable(ax, 0.0)
    assert ax.next_event() == pytest.approx(0.1)
    ax.advance(0.2)  # the watchdog trips at 0.1 s
    assert ax.state is AxisState.IDLE and ax.counters.watchdog_trips == 1
    assert ax.next_event() == math.inf
    ax.reboot(0.3)
    assert ax.next_event() == pytest.approx(0.3 + SIM.odrive.boot_time_s)
    ax.advance(1.0)
    assert not ax.booting and ax.next_event() == math.inf
    ax.handle(commands.encode_set_axis_state(N, AxisState.MOTOR_CALIBRATION), 1.0)
    assert ax.next_event() == pytest.approx(1.0 + SIM.odrive.calibration_time_s)
    ax.advance(3.0)
    assert ax.state is AxisState.IDLE and ax.next_event() == math.inf


def test_next_event_follows_the_cyclic_timers() -> None:
    ax = VirtualODriveAxis(M1, SIM.odrive, t0=0.0)
    period = 1.0 / M1.cyclic_rates_hz["encoder_estimates"]  # the fastest message
    assert ax.next_event() == pytest.approx(0.0)
    ax.advance(0.0)
    assert ax.next_event() == pytest.approx(period)
    ax.advance(2.5 * period)
    assert ax.next_event() == pytest.approx(3 * period)


@pytest.mark.parametrize("how", ["frame", "attribute"])
def test_a_new_velocity_limit_applies_to_the_next_step(how: str) -> None:
    ax = quiet_axis()
    slow = 0.25 * ax.config.velocity_limit
    ax.config.velocity_limit = slow
    enable(ax, 0.0)
    ax.handle(commands.encode_set_input_pos(N, 50.0, 0.0, 0.0), 0.0)  # far away
    ax.advance(0.2)
    assert ax.velocity_turns_s == pytest.approx(slow, rel=0.02)
    if how == "frame":
        ax.handle(commands.encode_set_limits(N, 2.0 * slow, ax.config.current_limit), 0.2)
    else:
        ax.config.velocity_limit = 2.0 * slow
    ax.advance(0.4)
    # The velocity loop reaches the new limit within a few of its time constants.
    assert ax.state is AxisState.CLOSED_LOOP_CONTROL
    assert ax.velocity_turns_s == pytest.approx(2.0 * slow, rel=0.02)


def test_a_mode_change_leaves_the_passthrough_integration() -> None:
    ax = quiet_axis()
    enable(ax, 0.0)
    ax.advance(0.01)  # in passthrough
    ax.config.input_mode = InputMode.POS_FILTER  # written directly: the filter now shapes the step
    ax.handle(commands.encode_set_input_pos(N, 1.0, 0.0, 0.0), 0.01)
    ax.advance(0.02)
    assert ax.loop.pos_setpoint < 0.5  # passthrough would have it at 1.0 at once
