"""``wristctl pose``: show what a pose source delivers — the first command when wiring a rig.

Sources: ``--mocap SYSTEM[:HOST]`` (libmotioncapture, bodies and offsets from
``mocap.yaml``), ``--pose-udp HOST:PORT`` (pose datagrams, e.g. from ``wristctl sim
--pose-udp``) or ``--pose-csv FILE`` (a recorded file).  Live by default: a progress
line on stderr with the rate, the latency (UDP: receive time minus the capture time
the datagram carries; motion capture: time stamps are the host's receive time, so
the age of the newest sample) and the palm's tilt, until Ctrl-C or ``--duration``.
``--samples N --json`` prints ``{"samples": [{"t_s", "position_m",
"quaternion_wxyz"}, ...]}`` (SI, palm frame in the forearm frame, README
Conventions).  Its errors say what to check: no data on the port, a body missing by
name, a rate below ``mocap.min_rate_hz``.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from typing import TYPE_CHECKING, Any

from wristctl.cli.bus_options import add_pose_option, open_pose_source
from wristctl.cli.commands import command_help
from wristctl.cli.common import positive_float, positive_int, print_json
from wristctl.errors import CommunicationError, UsageError

if TYPE_CHECKING:
    from wristctl.pose import PoseSample


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``pose`` subcommand."""
    p = sub.add_parser(
        "pose",
        help=command_help("pose"),
        description=(
            "Read palm poses from one source and show them: the first command to run when "
            "wiring a rig. Live: a progress line with rate, latency and the palm's tilt; "
            "--samples N --json: the samples in SI (palm frame in the forearm frame)."
        ),
    )
    add_pose_option(p)
    p.add_argument("--pose-csv", metavar="FILE",
                   help="read poses from a CSV file (t,px,py,pz,qw,qx,qy,qz; SI)")
    p.add_argument("--samples", type=positive_int, metavar="N",
                   help="collect N samples, print them and stop")
    p.add_argument("--json", action="store_true",
                   help="print the samples as JSON (with --samples, or every row of a CSV)")
    p.add_argument("--timeout", type=positive_float, metavar="S", default=3.0,
                   help="longest wait for the first sample, and for N samples x the "
                        "expected period (default 3 s)")
    p.add_argument("--duration", type=positive_float, metavar="S",
                   help="live: stop after this many seconds (default: until Ctrl-C)")
    p.set_defaults(handler=run)



def tilt_deg(sample: PoseSample) -> tuple[float, float, float]:
    """``(rx, ry, twist)`` of the palm [deg] (swing–twist, README Conventions)."""
    from wristctl.statics.rotations import swing_twist_floats

    swing, twist = swing_twist_floats(*sample.quaternion_wxyz)
    w, x, y, _z = swing
    s = math.hypot(x, y)
    angle = 2.0 * math.atan2(s, w)
    rx, ry = (0.0, 0.0) if s < 1e-15 else (x / s * angle, y / s * angle)
    return math.degrees(rx), math.degrees(ry), math.degrees(twist)


def sample_json(sample: PoseSample) -> dict[str, Any]:
    """One sample as the JSON output writes it (SI)."""
    return {"t_s": sample.t, "position_m": list(sample.position_m),
            "quaternion_wxyz": list(sample.quaternion_wxyz)}


def describe(sample: PoseSample) -> str:
    """The palm pose in a few labelled numbers (mm, deg)."""
    rx, ry, tw = tilt_deg(sample)
    p = [v * 1e3 for v in sample.position_m]
    return (f"palm tilt rx {rx:+7.3f} ry {ry:+7.3f} deg, twist {tw:+6.3f} deg, "
            f"position {p[0]:+7.2f} {p[1]:+7.2f} {p[2]:+7.2f} mm")


def run(args: argparse.Namespace) -> int:
    """Handle ``wristctl pose``."""
    given = [n for n, v in (("--mocap", args.mocap), ("--pose-udp", args.pose_udp),
                            ("--pose-csv", args.pose_csv)) if v is not None]
    if len(given) != 1:
        raise UsageError("give one pose source: --mocap SYSTEM[:HOST], --pose-udp HOST:PORT "
                         f"or --pose-csv FILE (got {', '.join(given) or 'none'})")
    if args.json and args.samples is None and args.pose_csv is None:
        raise UsageError("--json prints collected samples: add --samples N (a live source "
                         "never ends by itself)")
    if args.pose_csv is not None:
        return _csv(args)
    from wristctl.mocap import load_mocap_config

    min_rate = load_mocap_config(args.mocap_config).min_rate_hz
    with open_pose_source(args) as source:
        what = (f"motion capture {args.mocap}" if args.mocap is not None
                else f"udp {args.pose_udp}")
        if args.samples is not None:
            samples = _collect(source, what, args.samples, args.timeout, args)
            if args.json:
                print_json({"samples": [sample_json(s) for s in samples]})
            else:
                for s in samples:
                    print(f"t {s.t:.4f} s  {describe(s)}")
            return _check_rate(samples, min_rate, what)
        return _live(source, what, args, min_rate)


def _clock_now() -> float:
    return time.perf_counter()  # the sources' time base (README Conventions)


def _why_nothing(source: Any, what: str, args: argparse.Namespace, waited_s: float) -> str:
    """What to check when no sample came."""
    if args.mocap is not None:
        st = source.stats()
        if st["frames"] == 0:
            return (f"no frame from {what} within {waited_s:g} s: check that the capture "
                    "software streams (and to this host), the address, and the network")
        return (f"{st['frames']} frames from {what} but no usable palm pose: "
                f"{st['last_problem']}; check the body names and bounds in mocap.yaml "
                f"({source.config.source}: mocap.forearm.body = "
                f"{source.config.forearm.name!r}, mocap.palm.body = "
                f"{source.config.palm.name!r})")
    st = source.stats()
    if st["rejected"] or st["invalid"]:
        return (f"datagrams arrived on {what} within {waited_s:g} s but none is a tracked "
                f"pose: {st['rejected']} refused (last: {st['last_rejection']}), "
                f"{st['invalid']} flagged not tracked (the system lost the palm)")
    return (f"no pose datagram on {what} within {waited_s:g} s: check that the sender "
            f"sends to this address and port (e.g. `wristctl sim --pose-udp {args.pose_udp}`"
            "), that HOST is an address of this machine, and the firewall")


def _collect(source: Any, what: str, n: int, timeout_s: float,
             args: argparse.Namespace) -> list[PoseSample]:
    """N new samples, waiting at most ``timeout_s`` for the first and for each next."""
    wake = threading.Event()
    out: list[PoseSample] = []
    since = _clock_now()  # only what arrives from now on
    waited_from = since
    while len(out) < n:
        new = source.samples(out[-1].t if out else since, _clock_now())
        if new:
            out.extend(new[: n - len(out)])
            waited_from = _clock_now()
            continue
        if _clock_now() - waited_from > timeout_s:
            if not out:
                raise CommunicationError(_why_nothing(source, what, args, timeout_s))
            raise CommunicationError(f"{what}: {len(out)} of {n} samples, then none for "
                                     f"{timeout_s:g} s (the stream stopped)")
        wake.wait(0.005)  # the source's own thread receives; poll its buffer
    return out


def _rate(samples: list[PoseSample]) -> float | None:
    if len(samples) < 2 or not samples[-1].t > samples[0].t:
        return None
    return (len(samples) - 1) / (samples[-1].t - samples[0].t)


def _check_rate(samples: list[PoseSample], min_rate: float, what: str) -> int:
    rate = _rate(samples)
    if rate is not None and rate < min_rate:
        print(f"wristctl pose: {what} delivers {rate:.1f} samples/s, below mocap.min_rate_hz "
              f"= {min_rate:g}: the controller and the calibration will lack poses; check "
              "the capture software's frame rate and that the bodies are tracked in every "
              "frame", file=sys.stderr)
        return 1
    return 0


def _live(source: Any, what: str, args: argparse.Namespace, min_rate: float) -> int:
    from wristctl.progress import ProgressLine

    line = ProgressLine(interval_s=1.0)
    wake = threading.Event()
    t_start = _clock_now()
    window: list[PoseSample] = []
    last_t = t_start
    first_by = t_start + args.timeout
    try:
        while args.duration is None or _clock_now() - t_start < args.duration:
            now = _clock_now()
            new = source.samples(last_t, now)
            if new:
                last_t = new[-1].t
                window = [s for s in [*window, *new] if s.t > now - 1.0]
            elif not window and now > first_by:
                raise CommunicationError(_why_nothing(source, what, args, args.timeout))
            if window:
                rate = _rate(window)
                age_ms = (now - window[-1].t) * 1e3
                # receive-time stamps (motion capture) give the sample's age, not latency
                age = "age" if args.mocap is not None else "latency"
                full = now - t_start >= 1.0  # a whole window: the rate means something
                low = f"  LOW RATE (< {min_rate:g} Hz)" if full and (rate or 0.0) < min_rate \
                    else ""
                line.update(f"{what}: {'  -  ' if rate is None else f'{rate:5.1f}'} Hz, "
                            f"{age} {age_ms:6.1f} ms, {describe(window[-1])}{low}"
                            f"{_dropped(source)}")
            wake.wait(0.02)
    except KeyboardInterrupt:
        pass
    finally:
        line.close()
    return 0


def _dropped(source: Any) -> str:
    """The source's nonzero counts of samples not used, e.g. ``  [lost_body 3]``."""
    stats = source.stats()
    keys = ("lost_body", "out_of_bounds", "frozen", "invalid", "lost", "reordered", "rejected")
    counts = [f"{k} {stats[k]}" for k in keys if stats.get(k)]
    return f"  [{', '.join(counts)}]" if counts else ""


def _csv(args: argparse.Namespace) -> int:
    from wristctl.pose import CsvPoseSource

    if args.mocap_option:
        raise UsageError("--mocap-option configures --mocap SYSTEM: drop it with --pose-csv")
    samples = list(CsvPoseSource(args.pose_csv))
    if not samples:
        raise UsageError(f"--pose-csv {args.pose_csv}: no samples (only the header)")
    if args.samples is not None:
        samples = samples[: args.samples]
    if args.json:
        print_json({"samples": [sample_json(s) for s in samples]})
        return 0
    rate = _rate(samples)
    tilts = [tilt_deg(s) for s in samples]
    print(f"{args.pose_csv}: {len(samples)} samples over "
          f"{samples[-1].t - samples[0].t:.3f} s"
          f"{'' if rate is None else f' ({rate:.1f} samples/s)'}")
    for name, k in (("rx", 0), ("ry", 1), ("twist", 2)):
        values = [t[k] for t in tilts]
        print(f"  {name:5s} {min(values):+8.3f} .. {max(values):+8.3f} deg")
    print(f"  last: {describe(samples[-1])}")
    return 0
