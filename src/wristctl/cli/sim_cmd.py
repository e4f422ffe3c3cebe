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
``calibrate fit --mocap``.  Once serving, the process prints one line starting
``wristctl sim: serving`` on stderr.
"""

from __future__ import annotations

import argparse
import csv
import signal
import sys
import threading
from types import FrameType
from typing import Any, TextIO

from wristctl.cli.bus_options import add_bus_options, add_sim_option, open_bus, virtual_plant
from wristctl.cli.commands import command_help
from wristctl.cli.common import positive_float
from wristctl.cli.config_cmd import announce
from wristctl.errors import UsageError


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
                        "1.5:silence:M3")
    p.add_argument("--duration", type=positive_float, metavar="S",
                   help="stop after this many seconds (default: run until interrupted)")
    p.set_defaults(handler=run)


FAULT_KINDS = ("silence", "error", "reboot")


MAX_FAULT_AFTER_S = 86400.0
"""The latest a --fault can be scheduled [s] (a day; infinity and NaN are refused)."""


def _fault(text: str) -> tuple[float, str, str]:
    parts = text.split(":")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(
            f"expected AFTER_S:KIND:MOTOR (e.g. 1.5:silence:M3), got {text!r}")
    after, kind, motor = parts
    try:
        after_s = float(after)
    except ValueError:
        raise argparse.ArgumentTypeError(f"AFTER_S must be a number of seconds, got {after!r}"
                                         ) from None
    if not 0.0 <= after_s <= MAX_FAULT_AFTER_S:
        raise argparse.ArgumentTypeError(
            f"AFTER_S must be a time in [0, {MAX_FAULT_AFTER_S:g}] s, got {after!r}")
    if kind not in FAULT_KINDS:
        raise argparse.ArgumentTypeError(f"fault kind must be one of {list(FAULT_KINDS)}, "
                                         f"got {kind!r}")
    return after_s, kind, motor


def _armed(wrist: Any) -> bool:
    """Is any drive of ``wrist`` in closed loop (ODrive) or motor mode (MIT)?"""
    from wristctl.canbus.odrive import AxisState

    return any(getattr(d, "state", None) is AxisState.CLOSED_LOOP_CONTROL
               or getattr(d, "enabled", False) for d in wrist.drives.values())


def _inject(wrist: Any, kind: str, motor: str) -> None:
    if kind == "silence":
        wrist.silence(motor)
    elif kind == "error":
        wrist.raise_error(motor)
    else:
        wrist.reboot(motor)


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
    from wristctl.pose import CSV_COLUMNS
    from wristctl.pose_stream import PoseStreamPublisher
    from wristctl.sim import VirtualWrist

    overlays, sim = virtual_plant(args, args.sim_config)
    plant = load_wrist_config(args.config, tuple(overlays))
    if args.scene is not None:
        from wristctl.control.session import with_scene
        from wristctl.scenes import load_scene

        plant = with_scene(plant, load_scene(args.scene))

    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    pose_file = _open_new(args.pose_csv, args.overwrite) if args.pose_csv else None
    in_main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, on_signal) if in_main else None
    publisher = None
    try:
        with open_bus(args) as bus:
            wrist = VirtualWrist(bus, plant=plant, clock=RealClock(),
                                 motors=args.motors, sim=sim)
            unknown = [m for _a, _k, m in args.fault if m not in wrist.drives]
            if unknown:

                raise UsageError(f"--fault names unknown motor(s) {unknown}; configured: "
                                 f"{list(wrist.drives)}")
            pending = sorted(args.fault)
            t_armed: float | None = None
            if args.pose_udp is not None:
                publisher = PoseStreamPublisher(*args.pose_udp)
            # Poll the pose stream four times per sample period (the publisher's delay).
            wait_s = 0.25 * wrist.mocap.period_s if publisher is not None else 0.05
            if pending:
                wait_s = min(wait_s, 0.002)
            writer = None
            if pose_file is not None:
                writer = csv.writer(pose_file)
                writer.writerow(CSV_COLUMNS)
            names = ", ".join(f"{s.name} ({s.protocol} id {s.node_id})"
                              for s in wrist.motors.motors)
            where = f"{bus.__class__.__name__} {getattr(args, 'channel', None) or bus.channel_info}"
            if publisher is not None:
                where += f", poses to udp {args.pose_udp[0]}:{args.pose_udp[1]}"
            t_start = wrist.clock.now()
            last = -float("inf")
            try:
                announce("sim")
                with wrist:
                    print(f"wristctl sim: serving {names} on {where}; Ctrl-C or SIGTERM stops",
                          file=sys.stderr, flush=True)
                    while not stop.is_set():
                        now = wrist.clock.now()
                        if args.duration is not None and now - t_start >= args.duration:
                            break
                        wrist.check()
                        if t_armed is None and _armed(wrist):
                            t_armed = now
                            print(f"wristctl sim: a drive entered closed loop at "
                                  f"{now - t_start:.3f} s", file=sys.stderr, flush=True)
                        while pending and t_armed is not None and now - t_armed >= pending[0][0]:
                            after, kind, motor = pending.pop(0)
                            _inject(wrist, kind, motor)
                            print(f"wristctl sim: injected {kind} on {motor} {after:g} s after "
                                  "closed loop", file=sys.stderr, flush=True)
                        new = wrist.pose_source.samples(last, now)
                        if new:
                            last = new[-1].t
                        if publisher is not None:
                            for sample in new:
                                publisher.publish(sample)
                        t_run = wrist.first_command_t  # the run's t_s = 0 (CSV time base)
                        if writer is not None and pose_file is not None and t_run is not None:
                            for sample in new:
                                if sample.t >= t_run:
                                    writer.writerow([repr(x) for x in
                                                     (sample.t - t_run, *sample.as_row()[1:])])
                            pose_file.flush()
                        stop.wait(wait_s)
            except KeyboardInterrupt:
                pass  # Ctrl-C is the normal way to stop; the with block shut down cleanly
            c = wrist.counters
            print(f"wristctl sim: stopped after {wrist.clock.now() - t_start:.1f} s: "
                  f"{c.rx} frames received, {c.tx} sent, {c.tx_failed} refused by the bus, "
                  f"{wrist.plant.solves} equilibria", file=sys.stderr)
    finally:
        if pose_file is not None:
            pose_file.close()
        if publisher is not None:
            publisher.close()
        if in_main:
            signal.signal(signal.SIGTERM, previous)
    return 0


def _open_new(path: str, overwrite: bool) -> TextIO:
    """Open ``path`` for writing, refusing an existing file unless ``overwrite``."""

    try:
        return open(path, "w" if overwrite else "x", newline="", encoding="utf-8")
    except FileExistsError:
        raise UsageError(f"--pose-csv {path} exists; pass --overwrite to replace it") from None
    except OSError as exc:
        raise UsageError(f"--pose-csv {path}: cannot write ({exc.strerror or exc})") from exc
