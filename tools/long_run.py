#!/usr/bin/env python3
"""One hour (by default) of the conical motion at 1 kHz on the simulated clock.

Reports drift (final neutral pose error, target ≤ 0.01°), NaN, and resident memory
growth after a one-minute warm-up (target ≤ 10 MB); writes JSON.

Usage: ``python tools/long_run.py [--hours H] [--rate HZ] [--out FILE]``
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from wristctl.testing.longrun import long_cone


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0, help="simulated hours (default 1)")
    ap.add_argument("--rate", type=float, default=1000.0, help="loop rate [Hz] (default 1000)")
    ap.add_argument("--out", default="bench-results/long_run.json", help="JSON output file")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    r = long_cone(args.hours * 3600.0, rate_hz=args.rate)
    r["wall_s"] = time.perf_counter() - t0
    print(f"simulated {r['simulated_s']:.0f} s at {r['rate_hz']:g} Hz in {r['wall_s']:.0f} s "
          f"({r['ticks']} ticks); faults {len(r['faults'])}; final state {r['final_state']}")
    print(f"final neutral pose error {r['final_pose_error_deg']:.2e} deg (target <= 0.01); "
          f"finite: {r['finite']}")
    print(f"RSS {r['rss_mb'].get('warm', float('nan')):.1f} MB after warm-up, "
          f"{r['rss_mb']['end']:.1f} MB at the end: growth {r['rss_growth_mb']:.2f} MB "
          "(target <= 10)")
    tc = r["tick_compute_s"]
    print(f"tick compute p50 {tc['p50'] * 1e6:.0f} us, p99 {tc['p99'] * 1e6:.0f} us; "
          f"plant solves {r['plant_solves']}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(r, indent=2))
    print(f"wrote {out}")
    ok = (not r["faults"] and r["finite"] and r["final_pose_error_deg"] <= 0.01
          and r["rss_growth_mb"] <= 10.0)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
