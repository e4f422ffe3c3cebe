"""Exports of a recording for robotics viewers.

:func:`~wristctl.export.writer.export_mcap` writes one MCAP file (Foxglove,
PlotJuggler) with the wrist in 3D drawn from the statics, the palm poses and frames,
every telemetry row, every CAN frame decoded, and the run's transitions and faults
(``docs/mcap.md``).  Needs the ``mcap`` library: ``pip install 'wristctl[mcap]'``.
"""

DEFAULT_SCENE_RATE_HZ = 30.0
"""Default rate of the 3D scene [Hz]: one statics solve per drawn sample and entity."""
