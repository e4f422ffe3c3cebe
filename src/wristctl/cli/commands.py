"""The subcommands of ``wristctl``: name, module and one-line help.

Kept apart from the modules themselves so that ``wristctl --help`` (and a mistyped
command) imports none of them: ``main`` imports only the module of the command given
(python-can, numpy, numba, ruckig and matplotlib load when a command needs them).
"""

from __future__ import annotations

#: name -> (module exposing ``register(subparsers)``, one-line help), in the order
#: ``wristctl --help`` lists them.
COMMANDS: dict[str, tuple[str, str]] = {
    "run": ("wristctl.cli.run_cmd",
            "run a motion script (square, diagonal, wave, stiffen, cone, loaded-wave, or a file)"),
    "plot": ("wristctl.cli.plot_cmd", "draw displacement, rotation and x-y track PNGs of a run"),
    "export": ("wristctl.cli.export_cmd",
               "write a recording as one MCAP file (Foxglove, PlotJuggler)"),
    "statics": ("wristctl.cli.statics_cmd",
                "forward statics: palm pose, tensions and stiffness for given tendons or motors"),
    "ik": ("wristctl.cli.ik_cmd",
           "inverse kinematics: orientation + stiffness to M1/M2 angles and M3 travel"),
    "workspace": ("wristctl.cli.workspace_cmd",
                  "reachable tilt at a stiffness / stiffness range at a tilt (ROM vs stiffness)"),
    "paper": ("wristctl.cli.paper_cmd",
              "reproduce the paper's simulation results (section 4, sag of 5.2) on the model"),
    "bus-check": ("wristctl.cli.bus_check_cmd",
                  "list which configured motors answer, their state, errors, firmware and "
                  "watchdog, and feedback rates"),
    "sim": ("wristctl.cli.sim_cmd",
            "run the virtual wrist (emulated drives + statics plant) on a CAN bus"),
    "calibrate": ("wristctl.cli.calibrate_cmd",
                  "home the motors, record an excitation sweep, fit the model to recordings"),
    "config": ("wristctl.cli.config_cmd",
               "show which configuration files are in use; copy the defaults to edit them"),
    "schema": ("wristctl.cli.schema_cmd",
               "print the JSON Schema of summary.json or of a telemetry.csv row"),
}


def command_help(name: str) -> str:
    """The one-line help of subcommand ``name`` (its module's ``register`` uses it)."""
    return COMMANDS[name][1]
