"""``wristctl sim``: run the virtual wrist as its own process on a CAN bus.

The drives of ``motors.yaml`` answer on the bus named by the shared bus options
(``--interface socketcan --channel vcan0``, ``--interface udp_multicast --channel
239.74.163.2`` or any other python-can interface) in real time, backed by the statics
plant (``--plant`` overlays make it differ from the controller's model; ``--scene``
mounts and loads it as a scene says), until Ctrl-C, SIGTERM or ``--duration``.
``--pose-udp HOST:PORT`` publishes the motion-capture stream as datagrams
(:mod:`wristctl.pose_stream`) that ``wristctl run --pose-udp`` reads; ``--pose-csv``
writes it to a new CSV file (``t,px,py,pz,qw,qx,qy,qz``, SI) on the run's time base:
``t = 0`` at the first command the drives receive (the controller's first enable
frame, sent at its ``t_s = 0``), so that the file pairs with the run's telemetry as
``calibrate fit --mocap``.  ``--slcan PATH`` puts the drives behind an emulated
CAN–USB adapter instead (:mod:`wristctl.sim.slcan`): a pseudo-terminal speaking the
LAWICEL/slcan protocol, PATH a link to it, the wire at ``--bitrate`` (1 Mbit/s by
default); the controller opens it with python-can's ``slcan`` interface.
``--occlude AFTER_S:FOR_S`` hides the palm from the motion capture for a while (the
samples go out flagged not tracked).  Once
serving, the process prints one line starting ``wristctl sim: serving`` on stderr.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Callable, Iterator
from typing import Any, TextIO

from wristctl.cli.bus_options import add_bus_options, add_sim_option, open_bus, virtual_plant
from wristctl.cli.commands import command_help
from wristctl.cli.common import positive_float
from wristctl.cli.config_cmd import announce
from wristctl.errors import UsageError
from wristctl.interrupts import StopFlag, signals_request_stop


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``sim`` subcommand."""
    p = sub.add_parser(
        "sim",
        help=command_help("sim"),
        description=(
            "Emulate the drives of motors.yaml on a CAN bus in real time, backed by the "
            "statics model of the wrist, so that a controller in another process runs "
            "against it exactly as against the hardware: on any python-can interface, e.g. "
            "SocketCAN vcan0, or udp_multicast inside a private network namespace (never "
            "outside one: multicast leaves the host). Runs until Ctrl-C, SIGTERM or "
            "--duration."
        ),
    )
    add_bus_options(p)
    p.add_argument("--slcan", metavar="PATH",
                   help="serve the drives behind an emulated slcan (LAWICEL) CAN-USB adapter: "
                        "a pseudo-terminal linked at PATH, the bus at --bitrate (default "
                        "1000000); the controller uses --interface slcan --channel PATH")
    p.add_argument("--plant", metavar="PATH|NAME", action="append", default=[],
                   help="overlay on the wrist config that defines the simulated (true) "
                        "wrist, or a preset in config/plants/ such as prototype (repeatable)")
    add_sim_option(p)
    p.add_argument("--config", metavar="PATH", help="wrist configuration (default: built-in)")
    p.add_argument("--motors", metavar="PATH", help="drive configuration (default: built-in)")
    p.add_argument("--sim-config", metavar="PATH",
                   help="drive-model and motion-capture parameters (default: built-in sim.yaml)")
    p.add_argument("--pose-csv", metavar="PATH",
                   help="write motion-capture samples to this new CSV file "
                        "(t,px,py,pz,qw,qx,qy,qz; t = 0 at the first command received, the "
                        "run's t_s = 0)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing --pose-csv file")
    p.add_argument("--pose-udp", metavar="HOST:PORT", type=_address,
                   help="publish motion-capture samples as UDP datagrams (wristctl.pose_stream) "
                        "to HOST:PORT, e.g. 127.0.0.1:5005")
    p.add_argument("--scene", metavar="SCENE",
                   help="mount and load the simulated wrist as this scene does (its gravity and "
                        "hung load), e.g. loaded-wave")
    p.add_argument("--fault", metavar="AFTER_S:KIND:MOTOR", type=_fault, action="append",
                   default=[],
                   help="inject a drive fault AFTER_S seconds after the first drive enters "
                        "closed loop; KIND is silence (cut off the bus), error (the drive "
                        "reports DRV_FAULT and disarms) or reboot; repeatable, e.g. "
                        "1.5:silence:M3; with --slcan also AFTER_S:unplug (the adapter's "
                        "terminal closes and the sim stops)")
    p.add_argument("--occlude", metavar="AFTER_S:FOR_S", type=_occlusion,
                   help="hide the palm from the motion capture for FOR_S seconds, AFTER_S "
                        "after the first drive enters closed loop: those samples are "
                        "published flagged not tracked (--pose-udp) and left out of "
                        "--pose-csv, e.g. 0.5:0.3")
    p.add_argument("--duration", type=positive_float, metavar="S",
                   help="stop after this many seconds (default: run until interrupted)")
    p.set_defaults(handler=run)


MAX_FAULT_AFTER_S = 86400.0
"""The latest a --fault can be scheduled [s] (a day; infinity and NaN are refused)."""


def _fault(text: str) -> tuple[float, str, str]:
    from wristctl.sim.serve import DRIVE_FAULTS, UNPLUG

    parts = text.split(":")
    if len(parts) == 2 and parts[1] == UNPLUG:
        parts.append("")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(
            f"expected AFTER_S:KIND:MOTOR (e.g. 1.5:silence:M3) or AFTER_S:unplug, got {text!r}")
    after, kind, motor = parts
    if kind == UNPLUG and motor:
        raise argparse.ArgumentTypeError(f"unplug takes no motor: AFTER_S:unplug, got {text!r}")
    try:
        after_s = float(after)
    except ValueError:
        raise argparse.ArgumentTypeError(f"AFTER_S must be a number of seconds, got {after!r}"
                                         ) from None
    if not 0.0 <= after_s <= MAX_FAULT_AFTER_S:
        raise argparse.ArgumentTypeError(
            f"AFTER_S must be a time in [0, {MAX_FAULT_AFTER_S:g}] s, got {after!r}")
    if kind not in (*DRIVE_FAULTS, UNPLUG):
        raise argparse.ArgumentTypeError(f"fault kind must be one of "
                                         f"{[*DRIVE_FAULTS, UNPLUG]}, got {kind!r}")
    return after_s, kind, motor


def _occlusion(text: str) -> tuple[float, float]:
    after, sep, length = text.partition(":")
    try:
        a, d = float(after), float(length)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected AFTER_S:FOR_S in seconds (e.g. 0.5:0.3), "
                                         f"got {text!r}") from None
    if not sep or not (a >= 0.0 and d > 0.0):
        raise argparse.ArgumentTypeError(f"expected AFTER_S >= 0 and FOR_S > 0 seconds, got "
                                         f"{text!r}")
    return a, d


def _address(text: str) -> tuple[str, int]:
    from wristctl.pose_stream import parse_address

    try:
        return parse_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    """Handle ``wristctl sim``."""
    from wristctl.clock import RealClock
    from wristctl.config.wrist import load_wrist_config
    from wristctl.pose_stream import PoseStreamPublisher
    from wristctl.sim import VirtualWrist
    from wristctl.sim.serve import UNPLUG, Injection, PoseOutputs, Server

    unplugs = [f for f in args.fault if f[1] == UNPLUG]
    if args.slcan is None and unplugs:
        raise UsageError("--fault AFTER_S:unplug unplugs the emulated adapter: add --slcan PATH")
    if args.slcan is not None and (args.interface or args.channel):
        raise UsageError("--slcan PATH is the bus (an emulated CAN-USB adapter): drop "
                         "--interface/--channel, or drop --slcan")
    overlays, sim = virtual_plant(args, args.sim_config)
    plant = load_wrist_config(args.config, tuple(overlays))
    if args.scene is not None:
        from wristctl.scenes import load_scene
        from wristctl.session import with_scene

        plant = with_scene(plant, load_scene(args.scene))

    # A stop signal only sets a flag, which the serving loop polls (a lock taken in a
    # signal handler, as Event.set takes one, can deadlock the process).
    stop = StopFlag()

    def log(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    outputs = PoseOutputs(csv_file=_open_new(args.pose_csv, args.overwrite)
                          if args.pose_csv else None)
    try:
        with _open_slcan(args) if args.slcan is not None else open_bus(args) as bus:
            wrist = VirtualWrist(bus, plant=plant, clock=RealClock(),
                                 motors=args.motors, sim=sim)
            if args.pose_udp is not None:
                outputs.publisher = PoseStreamPublisher(*args.pose_udp)
            try:
                server = Server(wrist, [Injection(*f) for f in args.fault], outputs,
                                duration_s=args.duration, occlusion=args.occlude,
                                unplug=bus.unplug if args.slcan is not None else None,
                                log=log)
            except ValueError as exc:  # a --fault naming a motor the drives do not have
                raise UsageError(str(exc)) from None
            names = ", ".join(f"{s.name} ({s.protocol} id {s.node_id})"
                              for s in wrist.motors.motors)
            if args.slcan is not None:
                where = (f"an slcan adapter at {args.slcan} "
                         f"({bus.adapter.wire_bitrate} bit/s bus)")
            else:
                where = (f"{bus.__class__.__name__} "
                         f"{getattr(args, 'channel', None) or bus.channel_info}")
            if args.pose_udp is not None:
                where += f", poses to udp {args.pose_udp[0]}:{args.pose_udp[1]}"
            announce("sim")
            with signals_request_stop(stop), \
                    _unplug_expected(lambda: server.report.unplugged), wrist:
                log(f"wristctl sim: serving {names} on {where}; Ctrl-C or SIGTERM stops")
                server.run(stop)
            _print_report(args, wrist, server.report, bus)
    finally:
        if outputs.csv_file is not None:
            outputs.csv_file.close()
        if outputs.publisher is not None:
            outputs.publisher.close()
    return 0


def _print_report(args: argparse.Namespace, wrist: Any, report: Any, bus: Any) -> None:
    """What the sim did, on stderr (the HIL tests read these lines)."""
    c = wrist.counters
    print(f"wristctl sim: stopped after {report.elapsed_s:.1f} s: "
          f"{c.rx} frames received, {c.tx} sent, {c.tx_failed} refused by the bus, "
          f"{wrist.plant.solves} equilibria", file=sys.stderr)
    if args.occlude is not None:
        print(f"wristctl sim: {report.occluded} motion-capture samples occluded (sent without "
              "a pose, flagged not tracked)", file=sys.stderr)
    if args.slcan is not None:
        a = bus.adapter.counters
        print(f"wristctl sim: slcan adapter: {a.commands} commands, {a.errors} "
              f"answered BELL{f' (last: {a.last_error})' if a.errors else ''}, "
              f"{a.tx_frames} host frames accepted, {a.tx_refused_full} refused "
              f"(transmit buffer full), {a.rx_frames} frames to the host, "
              f"{a.rx_overrun} lost (host not reading)", file=sys.stderr)


def _open_slcan(args: argparse.Namespace) -> Any:
    """The emulated adapter's wire side, linked at ``--slcan``."""
    from wristctl.sim.slcan import BITRATES, SlcanAdapter, SlcanPtyBus

    rate = args.bitrate or 1_000_000
    if rate not in BITRATES.values():
        raise UsageError(f"--bitrate {rate}: an slcan adapter runs at one of "
                         f"{sorted(BITRATES.values())} bit/s (S0..S8)")
    try:
        return SlcanPtyBus(args.slcan, SlcanAdapter(wire_bitrate=rate))
    except FileExistsError:
        raise UsageError(f"--slcan {args.slcan} exists; choose a new path for the adapter's "
                         "link") from None
    except OSError as exc:
        raise UsageError(f"--slcan {args.slcan}: cannot create the adapter's terminal "
                         f"({exc.strerror or exc})") from exc


@contextlib.contextmanager
def _unplug_expected(unplugged: Callable[[], bool]) -> Iterator[None]:
    """Let the serving thread's ``AdapterUnplugged`` through only when not injected."""
    from wristctl.sim.slcan import AdapterUnplugged

    try:
        yield
    except AdapterUnplugged:
        if not unplugged():
            raise


def _open_new(path: str, overwrite: bool) -> TextIO:
    """Open ``path`` for writing, refusing an existing file unless ``overwrite``."""

    try:
        return open(path, "w" if overwrite else "x", newline="", encoding="utf-8")
    except FileExistsError:
        raise UsageError(f"--pose-csv {path} exists; pass --overwrite to replace it") from None
    except OSError as exc:
        raise UsageError(f"--pose-csv {path}: cannot write ({exc.strerror or exc})") from exc
