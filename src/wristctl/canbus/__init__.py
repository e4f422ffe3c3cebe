"""CAN layer: pure protocol codecs, bus-load arithmetic and the motor driver.

* :mod:`wristctl.canbus.odrive` — ODrive CANSimple (firmware 0.6) frames, SDO access and
  the endpoint table;
* :mod:`wristctl.canbus.mit` — MIT mini-cheetah frames (CubeMars AK, DAMIAO DM-J);
* :mod:`wristctl.canbus.busload` — frame bit counts and bus load;
* :mod:`wristctl.canbus.axes` — one adapter per protocol, and :class:`MotorState`;
* :mod:`wristctl.canbus.driver` — :class:`MotorDriver` over any ``can.BusABC`` (its
  setpoint stream in :mod:`~wristctl.canbus.stream`, its preflight, enable and shutdown
  in :mod:`~wristctl.canbus.lifecycle`);
* :mod:`wristctl.canbus.dbc` — the DBC text of the ODrive frames used.

The name ``can`` belongs to python-can; this package is ``canbus``.  It needs nothing
from :mod:`wristctl.config` at import time (the configuration's types are only
annotations here), so :mod:`wristctl.config.motors` can use the codecs' types.
"""

from __future__ import annotations

from wristctl.canbus.busload import FrameSpec, bus_load, frame_bits, max_rate_for_load
from wristctl.canbus.driver import BusLoadError, DriverCounters, MotorDriver, MotorState

__all__ = [
    "BusLoadError",
    "DriverCounters",
    "FrameSpec",
    "MotorDriver",
    "MotorState",
    "bus_load",
    "frame_bits",
    "max_rate_for_load",
]
