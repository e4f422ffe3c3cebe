"""ODrive CANSimple, firmware 0.6 (pure codecs, no I/O; ``docs/canbus.md``).

* :mod:`.layout` — arbitration ids, command numbers, payload lengths, field checks;
* :mod:`.enums` — axis states, modes, procedure results, error bits and their text;
* :mod:`.commands` — host → drive messages (setpoints, modes, limits, requests);
* :mod:`.feedback` — drive → host messages (heartbeat, estimates, Iq, versions, ...);
* :mod:`.sdo` — endpoint reads and writes (RxSdo / TxSdo) and their values;
* :mod:`.endpoints` — the firmware's endpoint table (``flat_endpoints.json``).

The named numbers a user types (the command ids, states, modes and error bits) are
importable from this package; the codecs from their modules.
"""

from __future__ import annotations

from wristctl.canbus.odrive.enums import (
    AxisError,
    AxisState,
    ControlMode,
    InputMode,
    ProcedureResult,
    RebootAction,
    describe_errors,
)
from wristctl.canbus.odrive.layout import Command
from wristctl.canbus.odrive.sdo import SdoOpcode, SdoStatus

__all__ = ["AxisError", "AxisState", "Command", "ControlMode", "InputMode", "ProcedureResult",
           "RebootAction", "SdoOpcode", "SdoStatus", "describe_errors"]
