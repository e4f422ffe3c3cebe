"""``wristctl calibrate zero|sweep|fit``: measure the rig and write what the model needs."""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from pathlib import Path

from wristctl.cli.bus_options import (
    add_bus_options,
    add_endpoint_options,
    add_plant_options,
    add_pose_option,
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
    finite_float,
    positive_float,
    print_json,
)
from wristctl.cli.config_cmd import announce


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``calibrate`` subcommand and its three steps."""
    p = sub.add_parser(
        "calibrate",
        help=command_help("calibrate"),
        description=(
            "Calibration in three steps: `zero` finds each motor's neutral without free "
            "spinning, `sweep` records a grid of tilts x stiffness levels, `fit` identifies "
            "the model's parameters from recordings and writes a --calibration overlay. "
            "Without bus options zero and sweep run on the built-in virtual wrist."
        ),
    )
    steps = p.add_subparsers(dest="step", metavar="STEP", required=True,
                             parser_class=type(p))

    z = steps.add_parser("zero", help="find each motor's zero offset (M3 by tension take-up, "
                         "M1/M2 by load balance or zero tilt)")
    add_bus_options(z)
    add_endpoint_options(z)
    _common(z)
    add_realtime_options(z)
    z.add_argument("--no-pose", action="store_true",
                   help="centre M1/M2 by Iq balance even when a pose source exists")
    z.add_argument("--out", metavar="CAL.yaml",
                   help="write the offsets (with any --calibration given) as an overlay; "
                        "a new file (or --overwrite), never one of the inputs")
    z.add_argument("--record", metavar="DIR", help="write can.asc and zero.json into DIR")
    _overwrite(z)
    add_pose_option(z)
    z.set_defaults(handler=zero)

    s = steps.add_parser("sweep", help="run the excitation grid and record it like `run`")
    add_bus_options(s)
    add_endpoint_options(s)
    _common(s)
    add_realtime_options(s)
    s.add_argument("--record", metavar="DIR", required=True,
                   help="write telemetry.csv, can.asc, summary.json and scene.yaml into DIR")
    s.add_argument("--load-kg", type=positive_float, metavar="KG",
                   help="a known mass hung on the palm during this sweep (with an unloaded "
                        "sweep it makes the palm mass identifiable)")
    s.add_argument("--load-point-mm", type=finite_float, nargs=3, metavar=("X", "Y", "Z"),
                   default=[0.0, 0.0, 15.0],
                   help="where the mass hangs, palm frame, mm (default 0 0 15)")
    s.add_argument("--gravity", type=finite_float, nargs=3, metavar=("GX", "GY", "GZ"),
                   help="the mount during this sweep, m/s^2 in the forearm frame (e.g. "
                        "0 -9.81 0 horizontal: makes the palm's centre of mass visible)")
    _overwrite(s)
    add_pose_option(s)
    s.set_defaults(handler=sweep)

    f = steps.add_parser("fit", help="identify the parameters that explain recordings")
    f.add_argument("recordings", nargs="+", metavar="DIR",
                   help="recording directories (from `calibrate sweep` or `run --record`)")
    f.add_argument("--mocap", metavar="CSV", action="append", default=[],
                   help="motion capture (t, px, py, pz, qw, qx, qy, qz) per recording, in "
                        "the same order; default: the telemetry's palm_* columns")
    f.add_argument("--out", metavar="CAL.yaml", required=True,
                   help="where to write the calibration overlay (a new file, or "
                        "--overwrite; never one of the inputs)")
    f.add_argument("--allow-partial", action="store_true",
                   help="also fit recordings that were interrupted or ended by a fault")
    _overwrite(f)
    f.add_argument("--calibration", metavar="PATH", action="append", default=[],
                   help="start from this calibration (e.g. the one `zero` wrote); repeatable")
    f.add_argument("--params", metavar="NAMES",
                   help="comma-separated parameters to fit (default: all; see the report)")
    f.add_argument("--node-offsets", action="store_true",
                   help="also fit x-y offsets of the palm's tendon nodes N5..N8")
    f.add_argument("--settings", metavar="PATH",
                   help="a calibration.yaml overlay: only the keys it names change, e.g. "
                        "zero.tilt_tolerance_rad (default: none)")
    f.add_argument("--json", action="store_true", help="print the report as JSON")
    f.set_defaults(handler=fit)


def _common(p: argparse.ArgumentParser) -> None:
    add_plant_options(p)
    p.add_argument("--settings", metavar="PATH",
                   help="a calibration.yaml overlay: only the keys it names change, e.g. "
                        "zero.tilt_tolerance_rad (default: none)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")


def _overwrite(p: argparse.ArgumentParser) -> None:
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing output file or recording")


def _check_out(args: argparse.Namespace, inputs: list[str]) -> None:
    """Check --out before any work: a YAML file that is new (or --overwrite)."""
    from wristctl.outputs import check_output_file

    if args.out:
        check_output_file(args.out, overwrite=args.overwrite, inputs=inputs,
                          suffixes=(".yaml", ".yml"))


def _write_overlay_or_report(path: str, overlay: dict, header: list[str]) -> None:
    """Write the overlay; the result was printed already if this fails."""
    from wristctl.calibration.overlay import write_overlay
    from wristctl.outputs import writing

    with writing(path):
        write_overlay(path, overlay, header)


def _say(text: str) -> None:
    """A progress line on stderr (also with --json: stdout keeps only the JSON)."""
    print(f"  {text}", file=sys.stderr, flush=True)


def zero(args: argparse.Namespace) -> int:
    """Handle ``wristctl calibrate zero``."""
    from wristctl.calibration.overlay import combine, read_overlays
    from wristctl.calibration.settings import load_calibration_settings
    from wristctl.calibration.zero import zero_session
    from wristctl.interrupts import StopFlag, signals_request_stop
    from wristctl.outputs import check_record_dir, claim_record_dir

    real = uses_real_bus(args)
    if not real:
        refuse_mocap_on_virtual_wrist(args)
    endpoints, drive_watchdog = endpoint_choice(args, real, "calibrate zero")
    _check_out(args, [*args.calibration, *args.plant, *([args.settings] if args.settings else [])])
    if args.record:
        check_record_dir(args.record, overwrite=args.overwrite)
    apply_realtime_options(args, "calibrate zero",
                           real_time=real or bool(getattr(args, "realtime", False)))
    settings = load_calibration_settings(overlays=[args.settings] if args.settings else []).zero
    plant, sim = ((), None) if real else virtual_plant(args)
    announce("calibrate zero")  # every configuration file read: what the motion reads
    stop = StopFlag()
    kwargs = dict(plant=plant, sim=sim, calibration=args.calibration, use_pose=not args.no_pose,
                  settings=settings, record_dir=args.record, progress=_say, stop=stop,
                  endpoints=endpoints, drive_watchdog=drive_watchdog)
    with (claim_record_dir(args.record, overwrite=args.overwrite) if args.record
          else contextlib.nullcontext()), signals_request_stop(stop):
        if real:
            with open_bus(args) as bus, open_pose_source(args) as poses:
                result = zero_session(bus=bus, pose_source=poses, **kwargs)
        else:
            result = zero_session(**kwargs)
    if args.json:
        print_json(result.to_json())
    else:
        for name, value in result.offsets.items():
            unit, k = ("mm", 1e3) if result.kinds[name] == "screw" else ("deg", 180 / math.pi)
            print(f"{name} zero offset {value * k:10.4f} {unit}")
    if args.out:
        overlay = combine(read_overlays(args.calibration), result.overlay())
        _write_overlay_or_report(args.out, overlay, [
            "wristctl calibration overlay: zero offsets from `wristctl calibrate zero`.",
            "Valid while the drives keep their encoder zero (incremental encoders: until "
            "they reboot).",
        ])
        print(f"wrote {args.out}", file=sys.stderr if args.json else sys.stdout)
    return 0


def sweep(args: argparse.Namespace) -> int:
    """Handle ``wristctl calibrate sweep``."""
    from wristctl.calibration.settings import load_calibration_settings
    from wristctl.calibration.sweep import plan_sweep, run_sweep
    from wristctl.cli.run_cmd import print_summary, summary_exit_code
    from wristctl.errors import ConfigError, UnreachableTarget
    from wristctl.outputs import check_record_dir, claim_record_dir, partial_reason
    from wristctl.progress import SceneProgress

    real = uses_real_bus(args)
    if not real:
        refuse_mocap_on_virtual_wrist(args)
    endpoints, drive_watchdog = endpoint_choice(args, real, "calibrate sweep")
    check_record_dir(args.record, overwrite=args.overwrite)
    apply_realtime_options(args, "calibrate sweep",
                           real_time=real or bool(getattr(args, "realtime", False)))
    calibration_settings = load_calibration_settings(
        overlays=[args.settings] if args.settings else [])
    settings = calibration_settings.sweep
    plant, sim = ((), None) if real else virtual_plant(args)
    load = None
    if args.load_kg is not None:
        load = (args.load_kg, [v * 1e-3 for v in args.load_point_mm])
    # The whole plan is checked before the configuration line, the claim of the
    # folder and the first frame: a refused sweep prints one line and writes nothing.
    _say("planning the sweep grid and checking it offline")
    try:
        planned = plan_sweep(settings=settings, calibration=args.calibration, load=load,
                             gravity_m_s2=args.gravity)
    except UnreachableTarget as exc:
        raise ConfigError(
            calibration_settings.source, "sweep.capstan_amplitude_rad",
            f"the sweep grid leaves the {exc.constraint}: "
            f"{str(exc).removeprefix(f'unreachable target ({exc.constraint}): ')}; lower "
            "sweep.capstan_amplitude_rad (or sweep.m3_levels_m), or widen motors.yaml's "
            "position range") from None
    announce("calibrate sweep")
    progress = SceneProgress()
    kwargs = dict(settings=settings, plant=plant, sim=sim, calibration=args.calibration,
                  progress=progress, load=load, gravity_m_s2=args.gravity,
                  endpoints=endpoints, drive_watchdog=drive_watchdog, planned=planned)
    with claim_record_dir(args.record, overwrite=args.overwrite):
        if real:
            with open_bus(args) as bus, open_pose_source(args) as poses:
                summary = run_sweep(args.record, bus=bus, pose_source=poses, **kwargs)
        else:
            summary = run_sweep(args.record, **kwargs)
    progress.close()
    if args.json:
        print_json(summary)
    else:
        print_summary(summary)
        why = partial_reason(summary)
        if why is None:
            print(f"recorded into {args.record}")
        else:
            print(f"PARTIAL recording in {args.record} ({why}): `calibrate fit` refuses it "
                  "unless --allow-partial")
    return summary_exit_code(summary)


def fit(args: argparse.Namespace) -> int:
    """Handle ``wristctl calibrate fit``."""
    from wristctl.calibration.fit import fit_recordings
    from wristctl.calibration.parameters import catalogue, select
    from wristctl.calibration.settings import load_calibration_settings
    from wristctl.cli import UsageError
    from wristctl.config.wrist import load_wrist_config
    from wristctl.outputs import partial_reason, read_summary

    if args.mocap and len(args.mocap) != len(args.recordings):
        raise UsageError(f"give one --mocap per recording: {len(args.recordings)} recording(s), "
                         f"{len(args.mocap)} --mocap file(s)")
    for r in args.recordings:
        if not (Path(r) / "telemetry.csv").is_file():
            raise UsageError(f"{r}: not a recording directory (no telemetry.csv)")
        summary = read_summary(r)
        why = ("no summary.json: cannot tell whether it is complete (a run killed before "
               "its end writes none)") if summary is None else partial_reason(summary)
        if why is not None and not args.allow_partial:
            raise UsageError(f"{r}: a partial recording ({why}); record it again, or add "
                             "--allow-partial to fit the dwells it has")
    inputs = [*args.calibration, *args.mocap, *([args.settings] if args.settings else []),
              *(str(Path(r) / name) for r in args.recordings
                for name in ("telemetry.csv", "summary.json", "scene.yaml"))]
    _check_out(args, inputs)
    settings = load_calibration_settings(overlays=[args.settings] if args.settings else [])
    names = None
    if args.params is not None:  # checked before the dwells are read
        names = [n.strip() for n in args.params.split(",") if n.strip()]
        try:
            select(catalogue(load_wrist_config(None, tuple(args.calibration)),
                             node_offsets=args.node_offsets), names)
        except ValueError as exc:
            raise UsageError(f"--params: {exc}") from exc
    result = fit_recordings(args.recordings, mocap=args.mocap, calibration=args.calibration,
                            settings=settings, names=names, node_offsets=args.node_offsets,
                            progress=_say)
    if args.json:
        print_json(result.to_json())
    else:
        print(result.table())
    a = result.after
    _write_overlay_or_report(args.out, result.overlay, [
        "wristctl calibration overlay from `wristctl calibrate fit` "
        f"({result.dwells} dwells of {', '.join(result.recordings)}).",
        f"Residual after the fit: orientation rms {a.orientation_rms_deg:.4g} deg, "
        f"position rms {a.position_rms_mm:.4g} mm.",
        "Held (not identifiable from these data): "
        + (", ".join(p.name for p in result.unidentifiable) or "none") + ".",
        "Load with --calibration on run, ik, statics.",
    ])
    print(f"wrote {args.out}", file=sys.stderr if args.json else sys.stdout)
    return 0
