"""``wristctl run SCENE``: the main job — run a motion script on the wrist."""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import signal
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from wristctl.canbus.driver import EnableTimeout
from wristctl.cli.bus_options import (
    VIRTUAL_HINT,
    add_bus_options,
    add_endpoint_options,
    add_plant_options,
    add_pose_option,
    bus_config,
    endpoint_choice,
    open_bus,
    open_pose_source,
    refuse_mocap_on_virtual_wrist,
    uses_real_bus,
    virtual_plant,
)
from wristctl.cli.commands import command_help
from wristctl.cli.common import (
    add_realtime_options,
    apply_realtime_options,
    positive_float,
    print_json,
    require_plotting,
)
from wristctl.cli.export_cmd import add_scene_rate_option, check_mcap_output, write_mcap
from wristctl.errors import UsageError
from wristctl.interrupts import exit_code
from wristctl.progress import SceneProgress

if TYPE_CHECKING:
    from wristctl.scenes import Scene


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``run`` subcommand."""
    p = sub.add_parser(
        "run",
        help=command_help("run"),
        description=(
            "Run a scene on the drives. With no bus options it runs on the built-in virtual "
            "wrist on a simulated clock (--realtime for wall-clock time); with e.g. "
            "--interface socketcan --channel can0 it drives the real prototype."
        ),
    )
    p.add_argument("scene", help="built-in scene name or path of a scene YAML file")
    add_bus_options(p)
    add_endpoint_options(p)
    p.add_argument("--rate", type=positive_float, metavar="HZ",
                   help="control loop rate in Hz (default from config/controller.yaml)")
    p.add_argument("--record", metavar="DIR",
                   help="write telemetry.csv, can.asc and summary.json into DIR (refused if "
                        "DIR already holds a recording, unless --overwrite)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the recording already in --record DIR (its files are "
                        "removed first) and an existing --mcap file")
    p.add_argument("--plot", action="store_true",
                   help="draw Figure 13/14-style PNGs into the record folder (needs --record)")
    p.add_argument("--mcap", metavar="OUT.mcap",
                   help="also write the run as one MCAP file for Foxglove / PlotJuggler, "
                        "from the finished recording at the end of the run (as `wristctl "
                        "export`; without --record the recording is kept in a temporary "
                        "folder only)")
    add_scene_rate_option(p)
    p.add_argument("--dry-run", action="store_true",
                   help="plan offline and check every limit, without a bus")
    add_plant_options(p, "calibration overlay for the controller's model (repeatable)")
    p.add_argument("--realtime", action="store_true",
                   help="run the built-in virtual wrist in real time instead of simulated time")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_pose_option(p)
    add_realtime_options(p)
    p.set_defaults(handler=run)


@contextlib.contextmanager
def _kernel_compile_default(scene: Scene) -> Iterator[None]:
    """While the scene's models are built: on a cold numba cache, solve on the numpy
    reference while a background process compiles the statics kernel
    (``WRISTCTL_KERNEL_COMPILE=background``, docs/statics.md), unless the user chose a
    mode or the scene's inverse kinematics builds a table (hundreds of thousands of
    solves: far longer on numpy than the compile).  Restored after (tests call the
    command in-process)."""
    name = "WRISTCTL_KERNEL_COMPILE"
    if name in os.environ or scene.ik_method == "table":
        yield
        return
    os.environ[name] = "background"
    try:
        yield
    finally:
        os.environ.pop(name, None)


def run(args: argparse.Namespace) -> int:
    """Handle ``wristctl run``."""
    from wristctl.cli.config_cmd import announce
    from wristctl.outputs import check_record_dir, claim_record_dir
    from wristctl.scenes import load_scene
    from wristctl.session import plan_summary, prepare, run_scene

    if args.plot and not args.record:
        raise UsageError("--plot draws into the record folder: add --record DIR")
    if args.dry_run and (args.record or args.plot or args.mcap):
        raise UsageError("--dry-run plans offline and records nothing: drop "
                         "--record/--plot/--mcap, or drop --dry-run to run the scene")
    if args.scene_rate is not None and not args.mcap:
        raise UsageError("--scene-rate sets the 3D scene of the MCAP file: add --mcap OUT.mcap")
    if args.overwrite and not (args.record or args.mcap):
        raise UsageError("--overwrite replaces a recording or an MCAP file: add --record DIR "
                         "or --mcap OUT.mcap")
    real_bus = uses_real_bus(args)
    if not real_bus:
        refuse_mocap_on_virtual_wrist(args)
    if args.pose_udp is not None and not real_bus:
        raise UsageError("--pose-udp reads the palm pose on a real bus; the built-in virtual "
                         "wrist brings its own motion capture (add the bus options, or drop "
                         "--pose-udp)")
    if real_bus and args.realtime:
        raise UsageError("--realtime applies to the built-in virtual wrist; a real bus is "
                         "always real time")
    if args.plot:
        require_plotting()
    endpoints, drive_watchdog = endpoint_choice(args, real_bus, "run")
    if args.record:
        check_record_dir(args.record, overwrite=args.overwrite)
    if args.mcap:
        check_mcap_output(args.mcap, overwrite=args.overwrite)
    apply_realtime_options(args, "run", real_time=real_bus or args.realtime)
    # Every configuration file is read (and refused) before the line naming them.
    plant, sim = virtual_plant(args) if not (real_bus or args.dry_run) else ((), None)
    scene = load_scene(args.scene)
    with _kernel_compile_default(scene):
        prepared = prepare(scene, calibration=args.calibration, rate_hz=args.rate)
    rate = prepared.rate_hz
    if args.dry_run:
        summary = plan_summary(prepared)
        if args.json:
            print_json(summary)
        else:
            _print_plan(summary)
        return 0
    announce("run")  # the checks passed: what the motion is about to read
    progress = SceneProgress()  # stderr: JSON on stdout stays clean
    record, scratch = args.record, None
    if args.mcap and not record:  # the MCAP file is written from a recording
        scratch = tempfile.TemporaryDirectory(prefix="wristctl-run-")  # removed when dropped
        record = scratch.name
    with (claim_record_dir(record, overwrite=args.overwrite) if record
          else contextlib.nullcontext()):
        if real_bus:
            with open_bus(args) as bus, open_pose_source(args) as poses:
                try:
                    summary = run_scene(prepared.scene, bus=bus, rate_hz=rate,
                                        record_dir=record, progress=progress,
                                        prepared=prepared,
                                        pose_source=poses, endpoints=endpoints,
                                        drive_watchdog=drive_watchdog)
                except EnableTimeout as exc:
                    if (bus_config(args) or {}).get("interface") != "virtual":
                        raise
                    raise EnableTimeout(exc.missing, exc.timeout_s,
                                        hint=VIRTUAL_HINT) from exc
        else:
            summary = run_scene(prepared.scene, rate_hz=rate, record_dir=record,
                                plant=plant, sim=sim, realtime=args.realtime,
                                progress=progress, prepared=prepared,
                                endpoints=endpoints, drive_watchdog=drive_watchdog)
    progress.close()
    if args.json:
        print_json(summary)
    else:
        print_summary(summary)
    if args.plot:
        from wristctl.figures.run import plot_recording

        for path in plot_recording(Path(args.record)):
            print(f"wrote {path}", file=sys.stderr if args.json else sys.stdout)
    if args.mcap:
        # From the finished recording, after the loop: the tick itself never writes.
        write_mcap(record, args.mcap, args.scene_rate, quiet_stdout=args.json)
    if scratch is not None:
        scratch.cleanup()
    return summary_exit_code(summary)


def summary_exit_code(summary: dict) -> int:
    """0 for a complete run, 1 when a fault ended it or a recording file could not be
    written, 128 + signal when interrupted; 1 whenever a drive did not confirm it is
    disarmed (an interrupted run included)."""
    if not all((summary.get("disabled_confirmed") or {}).values()):
        return 1
    interrupted = summary.get("interrupted")
    if interrupted:
        return exit_code(signal.Signals[interrupted["signal"]])
    failed = (summary.get("recording") or {}).get("errors")
    return 0 if not summary["faults"] and not failed else 1


def _print_plan(s: dict) -> None:
    print(f"scene {s['scene']} ({s['space']} space, moves {', '.join(s['moves'])}): "
          f"{s['duration_s']:.2f} s planned, every limit holds at {s['checked_samples']} samples")
    lo, hi = s["tension_range_N"]
    print(f"  tendon tension {lo:.2f} .. {hi:.2f} N; shortest tendon "
          f"{s['min_tendon_length_m'] * 1e3:.2f} mm")
    for name, used in s["motor_range_used"].items():
        a = next(v for k, v in used.items() if k.startswith("min_"))
        b = next(v for k, v in used.items() if k.startswith("max_"))
        unit, scale = ("mm", 1e3) if "min_m" in used else ("deg", 180 / math.pi)
        print(f"  {name}: {a * scale:8.3f} .. {b * scale:8.3f} {unit}")


def print_summary(s: dict) -> None:
    """Print a run summary in a few lines (also used by `calibrate sweep`)."""
    print(f"scene {s['scene']}: {s['duration_s']:.2f} s, final state {s['final_state']}, "
          f"{s['ticks']} ticks at {s['rate_hz']:g} Hz")
    tr = s.get("tracking_error_deg")
    if tr:
        dwell = tr["max_at_dwell"]
        print(f"  tracking error: rms {tr['rms']:.4f} deg, max {tr['max']:.4f} deg, "
              "max at dwell " + ("none (no dwell completed)" if dwell is None
                                 else f"{dwell:.4f} deg"))
    fe = ", ".join(f"{n} {value:.3g} {key.removeprefix('max_')}"
                   for n, v in s["following_error"].items()
                   for key, value in v.items() if key.startswith("max_"))
    print(f"  following error max: {fe}")
    tc, la = s["tick_compute_s"], s["lateness_s"]
    parts = []
    if tc is not None:  # None when the run stopped before its first tick
        parts.append(f"tick compute p50 {tc['p50'] * 1e6:.0f} us, p99 {tc['p99'] * 1e6:.0f} us")
    if la is not None:
        parts.append(f"lateness p99 {la['p99'] * 1e6:.0f} us")
    parts.append(f"overruns {s['overruns']}")
    if s["bus_load"] is not None:
        parts.append(f"bus load {s['bus_load'] * 100:.1f} %")
    print("  " + "; ".join(parts))
    if not s.get("drive_watchdog", {}).get("checked", True):
        print("  drive watchdog NOT armed (--no-drive-watchdog)")
    if s.get("interrupted"):
        print(f"  INTERRUPTED by {s['interrupted']['signal']}: stopped and disabled; "
              "the recording is partial")
    if s["faults"]:
        for f in s["faults"]:
            print(f"  FAULT at {f['t_s']:.3f} s ({f['kind']}): {f['detail']}")
    elif not s.get("interrupted"):
        print("  no faults")
    rec = s.get("recording") or {}
    for error in rec.get("errors", ()):
        print(f"  RECORDING FAILED: {error}")
    if rec.get("errors"):
        print(f"  kept {rec['rows_written']} telemetry rows and {rec['frames_written']} CAN "
              "frames (the files end at the last whole line)")
    if not rec.get("errors") and (rec.get("rows_lost") or rec.get("frames_lost")):
        print(f"  WARNING: the recording's writer fell behind: {rec['rows_lost']} telemetry "
              f"rows and {rec['frames_lost']} CAN frames were not recorded")
