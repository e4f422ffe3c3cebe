"""``wristctl export RECORDING --mcap OUT.mcap``: a recording as one MCAP file.

Foxglove and PlotJuggler open it: the wrist in 3D (the statics at the measured and
at the commanded motor positions), palm poses and frames, every telemetry row, every
CAN frame decoded, transitions and faults as logs (``docs/mcap.md``).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from wristctl.cli.commands import command_help
from wristctl.cli.common import positive_float, print_json
from wristctl.errors import UsageError
from wristctl.export import DEFAULT_SCENE_RATE_HZ
from wristctl.progress import ProgressLine

if TYPE_CHECKING:
    from wristctl.export.writer import ExportResult


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``export`` subcommand."""
    p = sub.add_parser(
        "export", help=command_help("export"),
        description="Write a recording folder (wristctl run --record) as one MCAP file: "
                    "the wrist in 3D from the statics, palm poses and frames, telemetry, "
                    "decoded CAN frames, transitions and faults. See docs/mcap.md.")
    p.add_argument("recording", metavar="RECORDING",
                   help="a folder written by 'wristctl run --record'")
    p.add_argument("--mcap", metavar="OUT.mcap", required=True,
                   help="the MCAP file to write (refused if it exists, unless --overwrite)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing OUT.mcap")
    add_scene_rate_option(p)
    p.add_argument("--json", action="store_true",
                   help="print what was written (counts per topic) as JSON")
    p.set_defaults(handler=run)


def add_scene_rate_option(p: argparse.ArgumentParser) -> None:
    """``--scene-rate HZ`` (shared with ``run --mcap``)."""
    p.add_argument("--scene-rate", type=positive_float, metavar="HZ",
                   help="rate of the 3D scene in the MCAP file, in Hz (default "
                        f"{DEFAULT_SCENE_RATE_HZ:g}: each drawn sample is a statics solve; "
                        "telemetry, poses and CAN frames are all kept)")


def require_mcap() -> None:
    """Refuse ``--mcap`` up front when the ``mcap`` library is missing (before any work).

    Raises
    ------
    UsageError
        Saying how to install the extra.
    """
    try:
        import mcap  # noqa: F401
    except ImportError:
        raise UsageError("--mcap needs the mcap library: pip install 'wristctl[mcap]' (or "
                         "'.[mcap]' in a clone)") from None


def check_mcap_output(path: str, *, overwrite: bool, inputs: tuple[str, ...] = ()) -> Path:
    """Check the ``--mcap`` file before any work (exit 2 when it cannot be written)."""
    from wristctl.outputs import check_output_file

    require_mcap()
    return check_output_file(path, overwrite=overwrite, inputs=inputs, suffixes=(".mcap",),
                             what="--mcap")


def write_mcap(recording: str | Path, out: str | Path, scene_rate_hz: float | None,
               *, quiet_stdout: bool = False) -> dict:
    """Export ``recording`` to ``out`` with a progress line on stderr; returns what was
    written (:func:`result_json`) after printing one line about it (stderr when
    ``quiet_stdout``, e.g. under ``--json``).  ``scene_rate_hz`` None is the default
    rate.

    The recording is read and checked before the progress line starts, so bad input
    is one line on stderr.
    """
    from wristctl.export.recording import read_recording
    from wristctl.export.writer import MODEL_OFFSET_WARN_M, export_mcap

    if scene_rate_hz is None:
        scene_rate_hz = DEFAULT_SCENE_RATE_HZ
    rec = read_recording(recording)
    with ProgressLine() as line:
        result = export_mcap(rec, out, scene_rate_hz=scene_rate_hz,
                             progress=lambda text: line.update(f"  export: {text}"))
    doc = result_json(result)
    stream = sys.stderr if quiet_stdout else sys.stdout
    print(f"wrote {result.path}: {result.rows} telemetry rows, {result.frames} CAN frames, "
          f"3D scene at {result.scene_rate_hz:g} Hz ({result.scene_samples} samples of "
          f"{result.rows} rows; --scene-rate to change)", file=stream)
    if result.undecoded_frames:
        print(f"  {result.undecoded_frames} CAN frames no codec decoded (their "
              "decode_error says why)", file=stream)
    if result.unsolved_samples:
        print(f"  {result.unsolved_samples} scene samples without an equilibrium (not drawn)",
              file=stream)
    if result.model_offset_m > MODEL_OFFSET_WARN_M:
        print(f"wristctl: warning: at the commanded motors this model puts the palm "
              f"{result.model_offset_m * 1e3:.2f} mm from where the run's controller "
              "predicted it (telemetry cmd_p*): the recording was made with another "
              "wrist.yaml; export with the run's --config-dir to draw its model",
              file=sys.stderr)
    return doc


def result_json(result: ExportResult) -> dict:
    """The JSON form of an :class:`~wristctl.export.writer.ExportResult`."""
    return {"path": str(result.path), "messages": result.counts,
            "scene_rate_hz": result.scene_rate_hz, "scene_samples": result.scene_samples,
            "telemetry_rows": result.rows, "can_frames": result.frames,
            "undecoded_frames": result.undecoded_frames,
            "unsolved_samples": result.unsolved_samples,
            "model_offset_m": None if math.isnan(result.model_offset_m)
            else result.model_offset_m}


def run(args: argparse.Namespace) -> int:
    """Handle ``wristctl export``."""
    folder = Path(args.recording)
    inputs = tuple(str(folder / n) for n in ("telemetry.csv", "can.asc", "summary.json"))
    check_mcap_output(args.mcap, overwrite=args.overwrite, inputs=inputs)
    if not folder.is_dir():
        raise UsageError(f"{folder}: no such folder (name a folder written by "
                         "'wristctl run --record')")
    doc = write_mcap(folder, args.mcap, args.scene_rate, quiet_stdout=args.json)
    if args.json:
        print_json(doc)
    return 0
