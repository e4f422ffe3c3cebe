"""The virtual wrist: emulated drives on a CAN bus, backed by the statics model.

See ``docs/sim.md``.  Main entry points:

* :class:`VirtualWrist` — the drives plus the plant on any ``can.BusABC``;
* :class:`SimMedium` — a bus timing model (bit times, arbitration, load, queueing);
* :class:`FaultInjector`, :class:`FaultyBus` — fault injection;
* :class:`PoseSource`, :class:`MocapStream`, :class:`CsvPoseSource` — palm-pose streams.
"""

from wristctl.sim.config import SimConfig, load_sim_config
from wristctl.sim.faults import FaultInjector, FaultyBus, FrameRule
from wristctl.sim.medium import MediumBus, MediumStats, SimMedium
from wristctl.sim.mit_motor import VirtualMitMotor
from wristctl.sim.odrive import VirtualODriveAxis
from wristctl.sim.plant import WristPlant
from wristctl.sim.pose import CsvPoseSource, MocapStream, PoseSample, PoseSource, write_pose_csv
from wristctl.sim.wrist import LoggedFrame, VirtualWrist

__all__ = [
    "CsvPoseSource",
    "FaultInjector",
    "FaultyBus",
    "FrameRule",
    "LoggedFrame",
    "MediumBus",
    "MediumStats",
    "MocapStream",
    "PoseSample",
    "PoseSource",
    "SimConfig",
    "SimMedium",
    "VirtualMitMotor",
    "VirtualODriveAxis",
    "VirtualWrist",
    "WristPlant",
    "load_sim_config",
    "write_pose_csv",
]
