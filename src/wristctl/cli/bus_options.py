"""The one set of CAN bus options every ``wristctl`` command shares.

``--interface``, ``--channel`` and ``--bitrate`` override python-can's own
configuration; whatever is not given comes, in python-can's order, from ``can.rc``,
the ``CAN_INTERFACE`` / ``CAN_CHANNEL`` / ``CAN_BITRATE`` / ``CAN_CONFIG`` environment
variables and the configuration files (``~/.canrc``, ``~/can.ini``, ``./can.ini``,
``$XDG_CONFIG_HOME/can.ini`` …).  When no source names an interface, :func:`open_bus`
calls the command's ``default`` (later: the built-in virtual wrist) or, without one,
raises a :class:`~wristctl.cli.UsageError` saying how to name a bus.

Use the result as a context manager so that the bus is always shut down::

    with open_bus(args) as bus:
        ...
"""

from __future__ import annotations

import argparse
import contextlib
import re
import sys
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

from wristctl.cli.common import positive_int
from wristctl.errors import CommunicationError, UsageError

if TYPE_CHECKING:
    import can

BUS_OPTIONS = ("interface", "channel", "bitrate")

# How Python words a constructor call that lacks arguments (python-can passes the
# configuration as keywords, so a backend needing more says so this way).
_MISSING_ARGUMENTS = re.compile(r"missing \d+ required (?:positional|keyword-only) "
                                r"arguments?: (.+)$")



def add_bus_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--interface``, ``--channel`` and ``--bitrate`` to ``parser``."""
    group = parser.add_argument_group(
        "CAN bus",
        "Options not given fall back to python-can's configuration files and the "
        "CAN_INTERFACE, CAN_CHANNEL, CAN_BITRATE environment variables.",
    )
    group.add_argument(
        "--interface", metavar="NAME",
        help="python-can interface, e.g. socketcan, pcan, slcan, gs_usb, virtual",
    )
    group.add_argument("--channel", metavar="CHANNEL", help="channel, e.g. can0 or vcan0")
    group.add_argument("--bitrate", metavar="BIT_S", type=positive_int,
                       help="nominal bit rate [bit/s], e.g. 1000000")


def _given(args: argparse.Namespace) -> dict[str, Any]:
    return {k: v for k in BUS_OPTIONS if (v := getattr(args, k, None)) is not None}


def _configured_interface(given: dict[str, Any]) -> Any:
    """The interface python-can would use, without failing when there is none."""
    import can.util  # python-can loads when a command opens a bus

    if given.get("interface"):
        return given["interface"]
    sources = (can.rc, can.util.load_environment_config(), can.util.load_file_config())
    for src in sources:
        value = src.get("interface") or src.get("bustype")
        if value:
            return value
    return None


def bus_source(args: argparse.Namespace) -> str:
    """Where the bus's interface came from, for the line that names the bus."""
    import can.util  # python-can loads when a command opens a bus

    if _given(args).get("interface"):
        return "--interface"
    if can.rc.get("interface") or can.rc.get("bustype"):
        return "python-can's can.rc"
    env = can.util.load_environment_config()
    if env.get("interface") or env.get("bustype"):
        return "the CAN_INTERFACE environment variable"
    return "python-can's configuration file (can.ini, ~/.canrc or CAN_CONFIG)"


#: Said wherever a ``virtual`` bus is used: it does not reach another process.
VIRTUAL_HINT = ("python-can's 'virtual' interface is a bus inside one process: a `wristctl "
                "sim` (or a drive) in another process cannot answer on it; use socketcan "
                "(vcan0) or udp_multicast between processes, or leave out the bus options to "
                "run on the built-in virtual wrist")


def bus_config(args: argparse.Namespace) -> dict[str, Any] | None:
    """The python-can configuration the options select, or None if no bus is named.

    Raises
    ------
    UsageError
        The interface named (by an option, environment variable or file) is unknown.
    """
    import can.util  # python-can loads when a command opens a bus

    given = _given(args)
    if _configured_interface(given) is None:
        if given:
            raise UsageError(
                f"--channel/--bitrate given ({', '.join(sorted(given))}) but no interface: "
                "add --interface or set CAN_INTERFACE"
            )
        return None
    try:
        return dict(can.util.load_config(config=given))
    except can.CanInterfaceNotImplementedError as exc:
        valid = ", ".join(sorted(can.interfaces.VALID_INTERFACES))
        raise UsageError(f"{exc}; python-can knows: {valid}") from exc


def open_bus(
    args: argparse.Namespace,
    default: Callable[[], can.BusABC] | None = None,
) -> can.BusABC:
    """Open the bus the options (or python-can's configuration) select.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments of a parser given :func:`add_bus_options`.
    default : callable, optional
        Called to make the bus when no interface is configured anywhere.

    Returns
    -------
    can.BusABC
        An open bus; use it in a ``with`` block.

    Raises
    ------
    UsageError
        No bus is configured and there is no ``default``, the interface is unknown,
        or it needs an argument that was not given (named).
    CommunicationError
        The interface could not open the channel.
    """
    import can.util  # python-can loads when a command opens a bus

    config = bus_config(args)
    if config is None:
        if default is None:
            raise UsageError(
                "no CAN bus given: pass --interface and --channel (e.g. --interface "
                "socketcan --channel can0), or configure python-can (CAN_INTERFACE, "
                "CAN_CHANNEL, ~/.canrc)"
            )
        return default()
    where = f"{config.get('interface')}:{config.get('channel')}"
    source = bus_source(args)
    if source != "--interface":  # a bus the command line did not name: say where from
        print(f"wristctl: CAN bus {where} (interface from {source})", file=sys.stderr)
    try:
        bus = can.Bus(**config)
        if config.get("interface") == "slcan":
            from wristctl.canbus.slcan_host import SlcanHostBus

            return SlcanHostBus(bus, str(config.get("channel")))
        return bus
    except TypeError as exc:
        missing = _MISSING_ARGUMENTS.search(str(exc))
        if missing is None:
            raise CommunicationError(f"cannot open CAN bus {where}: {exc}") from exc
        names = re.findall(r"'(\w+)'", missing.group(1))
        flags = [f"--{n}" for n in names if n in BUS_OPTIONS]
        others = [n for n in names if n not in BUS_OPTIONS]
        how = [f"give {', '.join(flags)}"] if flags else []
        if others:
            how.append(f"set {', '.join(others)} in python-can's configuration (can.ini, "
                       "~/.canrc or the CAN_CONFIG environment variable)")
        raise UsageError(f"interface {config.get('interface')!r} needs {', '.join(names)}: "
                         f"{' and '.join(how)}") from exc
    except Exception as exc:
        # python-can's backends fail to open in their vendor library's own ways
        # (CanError, OSError, ImportError, NameError when a DLL is missing, …): at this
        # boundary every one of them means "this bus cannot be opened here".
        raise CommunicationError(
            f"cannot open CAN bus {where}: {type(exc).__name__}: {exc}") from exc


def add_plant_options(parser: argparse.ArgumentParser,
                      calibration_help: str = "calibration overlay for the model "
                                              "(repeatable)") -> None:
    """``--plant`` (the built-in virtual wrist's true mechanism) and ``--calibration``."""
    parser.add_argument("--plant", metavar="PATH|NAME", action="append", default=[],
                        help="overlay making the built-in virtual wrist differ from the model, "
                             "or a preset in config/plants/ (e.g. prototype: the virtual "
                             "prototype's frame compliance, friction, scatter and noise)")
    add_sim_option(parser)
    parser.add_argument("--calibration", metavar="PATH", action="append", default=[],
                        help=calibration_help)


def add_sim_option(parser: argparse.ArgumentParser) -> None:
    """``--sim FILE``: an overlay on ``sim.yaml`` for the built-in virtual wrist."""
    parser.add_argument("--sim", metavar="PATH", action="append", default=[],
                        help="overlay on sim.yaml for the built-in virtual wrist (drive models, "
                             "motion capture, the rig physics of the virtual prototype; "
                             "repeatable)")


def virtual_plant(args: argparse.Namespace, sim_path: str | None = None
                  ) -> tuple[tuple[Any, ...], Any]:
    """``--plant`` and ``--sim`` as (wrist overlays, SimConfig) for the virtual wrist.

    Raises
    ------
    ConfigError
        A ``--plant`` value that is neither a file nor a preset, or a bad overlay.
    """
    from wristctl.sim.presets import split_plant, virtual_sim_config

    wrist, sim = split_plant(args.plant)
    return wrist, virtual_sim_config([*sim, *getattr(args, "sim", [])], sim_path)


def uses_real_bus(args: argparse.Namespace) -> bool:
    """True when the options select a real bus, which ``--plant`` cannot change.

    Raises
    ------
    UsageError
        ``--plant`` given together with a real bus.
    """
    real = bus_config(args) is not None
    if real and (args.plant or getattr(args, "sim", None)):
        raise UsageError("--plant and --sim change the built-in virtual wrist; they have no "
                         "meaning on a real bus (drop the bus options or --plant/--sim)")
    return real


def _pose_address(text: str) -> str:
    """argparse type of ``--pose-udp``: checked when read, kept as written."""
    from wristctl.pose_stream import parse_address

    try:
        parse_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def add_pose_option(parser: argparse.ArgumentParser) -> None:
    """``--pose-udp HOST:PORT`` or ``--mocap SYSTEM[:HOST]`` (with ``--mocap-option``
    and ``--mocap-config``): the palm pose on a real bus."""
    parser.add_argument("--pose-udp", metavar="HOST:PORT", type=_pose_address,
                        help="read the palm pose (motion capture) from pose datagrams on this "
                             "UDP address (wristctl.pose_stream; `wristctl sim --pose-udp` "
                             "publishes them), e.g. 127.0.0.1:5005")
    parser.add_argument("--mocap", metavar="SYSTEM[:HOST]",
                        help="read the palm pose from a motion-capture system through "
                             "libmotioncapture (wristctl[mocap]): optitrack, vicon, qualisys, "
                             "vrpn or mock, e.g. vicon:192.168.1.10; bodies and offsets from "
                             "the mocap: section of mocap.yaml")
    parser.add_argument("--mocap-option", metavar="KEY=VALUE", action="append", default=[],
                        help="a libmotioncapture option (repeatable), e.g. "
                             "rigid_bodies='forearm(0,0,0,1,0,0,0);palm(0,0,0.03,1,0,0,0)' "
                             "for the mock system")
    parser.add_argument("--mocap-config", metavar="PATH",
                        help="motion-capture configuration (default: the built-in mocap.yaml)")


@contextlib.contextmanager
def open_pose_source(args: argparse.Namespace) -> Iterator[Any]:
    """The pose source the options name (closed on exit): a
    :class:`~wristctl.pose_stream.UdpPoseSource` for ``--pose-udp``, a
    :class:`~wristctl.mocap.MocapPoseSource` for ``--mocap``, or None without either.

    Raises
    ------
    UsageError
        Both given, a malformed address or option, an address that cannot be bound,
        or libmotioncapture missing or not knowing the system.
    ConfigError
        A bad ``mocap.yaml``.
    CommunicationError
        The motion-capture system cannot be reached.
    """
    text = getattr(args, "pose_udp", None)
    system = getattr(args, "mocap", None)
    if text is not None and system is not None:
        raise UsageError("--pose-udp and --mocap are two pose sources: give one")
    if system is not None:
        from wristctl.mocap import MocapPoseSource, load_mocap_config, parse_mocap_options

        name, cfg = parse_mocap_options(system, args.mocap_option)
        config = load_mocap_config(args.mocap_config)
        with MocapPoseSource.connect(name, cfg, config) as mocap:
            yield mocap
        return
    if getattr(args, "mocap_option", None):
        raise UsageError("--mocap-option configures --mocap SYSTEM: add --mocap")
    if text is None:
        yield None
        return
    from wristctl.pose_stream import UdpPoseSource, parse_address

    try:
        host, port = parse_address(text)
        source = UdpPoseSource(host, port)
    except (ValueError, OSError) as exc:
        raise UsageError(f"--pose-udp {text}: {exc}") from exc
    with source:
        yield source


def refuse_mocap_on_virtual_wrist(args: argparse.Namespace) -> None:
    """``--mocap`` reads a real rig's motion capture: refused on the built-in virtual
    wrist, which brings its own (UsageError)."""
    if getattr(args, "mocap", None) is not None:
        raise UsageError("--mocap reads the real rig's motion capture: add the bus options of "
                         "the real drives (the built-in virtual wrist has its own)")


def add_endpoint_options(parser: argparse.ArgumentParser) -> None:
    """``--endpoints FILE`` (the drives' ``flat_endpoints.json``) and
    ``--no-drive-watchdog``."""
    group = parser.add_argument_group(
        "ODrive firmware",
        "The drive watchdog is armed over SDO with the endpoint ids of the drives' "
        "firmware; at enable every ODrive's Get_Version must match the table.")
    group.add_argument(
        "--endpoints", metavar="FILE",
        help="the flat_endpoints.json of the drives' firmware (ODrive publishes one per "
             "release); default on a real bus: odrive_endpoints.json in --config-dir, else "
             "the built-in table of the virtual ODrive, which is refused there; on the "
             "built-in virtual wrist: the virtual ODrive's")
    group.add_argument(
        "--no-drive-watchdog", action="store_true",
        help="run without arming or checking the drives' watchdogs (a drive then keeps "
             "its last setpoint if this host dies); printed and recorded in summary.json")


def endpoint_choice(args: argparse.Namespace, real_bus: bool, command: str) -> tuple[Any, bool]:
    """The endpoint table and whether to arm the drive watchdog, from the options.

    Returns
    -------
    table : EndpointTable or None
        None with ``--no-drive-watchdog``.
    drive_watchdog : bool

    Raises
    ------
    UsageError
        ``--endpoints`` with ``--no-drive-watchdog``; or, on any bus but the built-in
        virtual wrist, the virtual ODrive's table without ``--no-drive-watchdog``.
    ConfigError
        The table is not valid JSON, lacks an endpoint, or has wrong types.
    """
    import sys

    from wristctl.canbus.odrive.endpoints import load_endpoints, virtual_endpoints

    path = getattr(args, "endpoints", None)
    if getattr(args, "no_drive_watchdog", False):
        if path is not None:
            raise UsageError("--endpoints and --no-drive-watchdog contradict each other: the "
                             "table is only used to arm the drive watchdog; drop one")
        print(f"wristctl {command}: --no-drive-watchdog: the drives' watchdogs are NOT armed "
              "or checked; a drive keeps its last setpoint if this host stops",
              file=sys.stderr, flush=True)
        return None, False
    if path is not None:
        table = load_endpoints(path)
    elif real_bus:
        table = load_endpoints()
    else:
        table = virtual_endpoints()
    if real_bus and table.virtual_drive:
        raise UsageError(
            f"{table.source} is the endpoint table of wristctl's virtual ODrive: on a real "
            "bus its ids address nothing and the drive watchdog would never be armed. Pass "
            "the flat_endpoints.json of the drives' firmware with --endpoints FILE (from "
            "https://docs.odriverobotics.com/releases/firmware), or --no-drive-watchdog to "
            "run without the drive watchdog")
    return table, True
