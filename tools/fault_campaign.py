#!/usr/bin/env python3
"""The fault campaign on the virtual wrist: fault → detection time → reaction → data lost.

Runs the scene (default ``diagonal``) once per fault of
:data:`wristctl.testing.campaign.CASES`, injected 2 s into the run on the simulated
clock, then each case of :data:`~wristctl.testing.campaign.PROCESS_CASES` (a stop signal
or a full disk, met by a ``python -m wristctl`` child), prints the table
docs/performance.md carries, with the closing rule read from each case's CAN log, and
writes JSON.

Usage: ``python tools/fault_campaign.py [--scene NAME] [--out FILE] [--in-process-only]``
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from wristctl.session import prepare
from wristctl.testing.campaign import CASES, PROCESS_CASES, run_case, run_process_case

# The cases whose CAN log cannot show IDLE sent and confirmed by every drive: the host's
# sends fail (the drives' watchdogs disarm them), a drive cut off the bus cannot answer.
EXPECTED_UNSAFE_LOG = {"send raises", "bus-off", "drive silent"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="diagonal", help="scene to run (default diagonal)")
    ap.add_argument("--out", default="bench-results/fault_campaign.json", help="JSON file")
    ap.add_argument("--in-process-only", action="store_true",
                    help="leave out the process cases (signals, a full disk: ~30 s)")
    names = [c.name for c in CASES]
    ap.add_argument("--case", action="append", choices=names, metavar="NAME",
                    help="run only this in-process case (repeatable; default every one: "
                         + ", ".join(names) + ")")
    args = ap.parse_args(argv)
    cases = [c for c in CASES if args.case is None or c.name in args.case]
    prepared = prepare(args.scene, table_progress=False)
    results = []
    print("| fault | detection | reaction | safe state after | data lost | CAN log at the end |\n"
          "|---|---|---|---|---|---|")
    for case in cases:
        with tempfile.TemporaryDirectory() as d:
            r = run_case(case, prepared, Path(d))
        r.pop("summary")
        results.append(r)
        det = "none needed (run completed)" if r["detection_s"] is None else (
            f"{r['detection_s'] * 1e3:.0f} ms: {r['detected_as'].split(' (')[0][:60]}")
        safe = "–" if r["safe_s"] is None else f"{r['safe_s'] * 1e3:.0f} ms ({r['final_state']})"
        lost = "none" if r["recording_complete"] else f"LOST: {r['recording_detail']}"
        reaction = r["reaction"].split(" (")[0]
        print(f"| {case.name}: {case.description} | {det} | {reaction} | {safe} | {lost} | "
              f"{r['can_log']} |")
    print("\n| process case | exit status | final state | recording | CAN log at the end |\n"
          "|---|---|---|---|---|")
    for pcase in () if args.in_process_only else PROCESS_CASES:
        with tempfile.TemporaryDirectory() as d:
            r = run_process_case(pcase, Path(d))
        r.pop("summary")
        r.pop("output")
        results.append(r)
        status = f"{r['exit_code']}" + ("" if r["exit_code"] == r["expected_exit_code"]
                                        else f" (expected {r['expected_exit_code']})")
        kept = r["recording_detail"]
        if not r["recording_complete"]:
            kept = f"LOST: {kept}"
        print(f"| {pcase.name}: {pcase.description} | {status}"
              f"{', TRACEBACK' if r['traceback'] else ''} | {r['final_state']} | {kept} | "
              f"{r['can_log']} |")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"scene": args.scene, "results": results}, indent=2))
    print(f"\nwrote {out}")
    bad = [r["case"] for r in results
           if (r["faulted"] != r["expect_fault"] if "faulted" in r
               else r["exit_code"] != r["expected_exit_code"] or r["traceback"])
           or not r["recording_complete"]
           or (r["can_log_ok"] is False and r["case"] not in EXPECTED_UNSAFE_LOG)]
    if bad:
        print(f"UNEXPECTED: {bad}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
