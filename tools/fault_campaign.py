#!/usr/bin/env python3
"""The fault campaign on the virtual wrist: fault → detection time → reaction → data lost.

Runs the scene (default ``diagonal``) once per fault of
:data:`wristctl.testing.campaign.CASES`, injected 2 s into the run on the simulated
clock, prints the table docs/performance.md carries and writes JSON.

Usage: ``python tools/fault_campaign.py [--scene NAME] [--out FILE]``
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from wristctl.control.session import prepare
from wristctl.testing.campaign import CASES, run_case


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="diagonal", help="scene to run (default diagonal)")
    ap.add_argument("--out", default="bench-results/fault_campaign.json", help="JSON file")
    args = ap.parse_args(argv)
    prepared = prepare(args.scene, table_progress=False)
    results = []
    print("| fault | detection | reaction | safe state after | data lost |\n|---|---|---|---|---|")
    for case in CASES:
        with tempfile.TemporaryDirectory() as d:
            r = run_case(case, prepared, Path(d))
        r.pop("summary")
        results.append(r)
        det = "none needed (run completed)" if r["detection_s"] is None else (
            f"{r['detection_s'] * 1e3:.0f} ms: {r['detected_as'].split(' (')[0][:60]}")
        safe = "–" if r["safe_s"] is None else f"{r['safe_s'] * 1e3:.0f} ms ({r['final_state']})"
        lost = "none" if r["recording_complete"] else f"LOST: {r['recording_detail']}"
        reaction = r["reaction"].split(" (")[0]
        print(f"| {case.name}: {case.description} | {det} | {reaction} | {safe} | {lost} |")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"scene": args.scene, "results": results}, indent=2))
    print(f"\nwrote {out}")
    bad = [r["case"] for r in results
           if r["faulted"] != r["expect_fault"] or not r["recording_complete"]]
    if bad:
        print(f"UNEXPECTED: {bad}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
