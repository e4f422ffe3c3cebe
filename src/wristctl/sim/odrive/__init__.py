"""The virtual ODrive: one axis on CANSimple (firmware 0.6), a pure state machine.

* :mod:`.axis` — :class:`VirtualODriveAxis`: frames in, frames out, the axis states,
  errors, watchdog, requests and cyclic messages (what is modelled: that module);
* :mod:`.cascade` — the firmware's control cascade per control and input mode, the
  rotor, power and heat;
* :mod:`.endpoints` — the SDO endpoints it serves;
* :mod:`.records` — its configuration, loop state, timers and counters.
"""

from wristctl.sim.odrive.axis import VirtualODriveAxis
from wristctl.sim.odrive.records import AxisCounters

__all__ = ["AxisCounters", "VirtualODriveAxis"]
