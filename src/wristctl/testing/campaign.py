"""The fault campaign: inject each fault into a run on the virtual wrist and measure
what the controller does, how fast it reaches a safe state, and whether the recording
is complete.  ``tools/fault_campaign.py`` prints the table; the test suite runs the
same cases and checks each reaction.
"""

from __future__ import annotations

import contextlib
import csv
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can

from wristctl.canbus.odrive import Command
from wristctl.canbus.odrive.layout import arbitration_id
from wristctl.clock import SimClock
from wristctl.control.rig import start_virtual_wrist
from wristctl.control.session import Prepared, open_scene, plant_for_scene
from wristctl.sim import FaultyBus

INJECT_AT_S = 2.0  # into the run: the first move of `diagonal` is under way


@dataclass(frozen=True)
class FaultCase:
    """One injected fault.

    Attributes
    ----------
    name : str
    description : str
    inject : callable
        ``inject(controller, wrist, bus_holder)`` at the injection time.
    expect_fault : bool
        Whether a safe stop must follow (False: the loop must ride it out).
    """

    name: str
    description: str
    inject: Callable[[Any, Any, dict], None]
    expect_fault: bool


def _encoder_ids() -> list[int]:
    return [arbitration_id(n, Command.GET_ENCODER_ESTIMATES) for n in (1, 2, 3)]


def _fail_sends(_c: Any, _w: Any, holder: dict) -> None:
    holder["bus"].fail_sends(None)


def _bus_off(c: Any, w: Any, holder: dict) -> None:
    holder["bus"].fail_sends(None)
    w.faults.drop(direction="both", start_s=c.clock.now())


def _nan_setpoints(c: Any, _w: Any, _h: dict) -> None:
    """The inverse kinematics starts returning NaN (a corrupted table, a bad model)."""
    inner = c.to_motors

    def poisoned(x: Any) -> Any:
        out = inner(x)
        out = out.copy()
        out[0] = float("nan")
        return out

    c.to_motors = poisoned


CASES: tuple[FaultCase, ...] = (
    FaultCase("feedback drop 1 %", "1 % of encoder frames lost",
              lambda c, w, h: w.faults.drop(ids=_encoder_ids(), rate=0.01, direction="tx",
                                            start_s=c.clock.now()), False),
    FaultCase("feedback drop 10 %", "10 % of encoder frames lost",
              lambda c, w, h: w.faults.drop(ids=_encoder_ids(), rate=0.10, direction="tx",
                                            start_s=c.clock.now()), False),
    FaultCase("feedback drop 100 %", "every encoder frame lost",
              lambda c, w, h: w.faults.drop(ids=_encoder_ids(), rate=1.0, direction="tx",
                                            start_s=c.clock.now()), True),
    FaultCase("feedback delay 30 ms", "every drive frame 30 ms late",
              lambda c, w, h: w.faults.delay(0.03, direction="tx", start_s=c.clock.now()),
              False),
    FaultCase("feedback delay 300 ms", "every drive frame 300 ms late",
              lambda c, w, h: w.faults.delay(0.3, direction="tx", start_s=c.clock.now()),
              True),
    FaultCase("corrupt feedback", "one flipped bit in 20 % of encoder frames",
              lambda c, w, h: w.faults.corrupt(ids=_encoder_ids(), rate=0.2, direction="tx",
                                               start_s=c.clock.now()), True),
    FaultCase("corrupt commands", "one flipped bit in 20 % of setpoint frames",
              lambda c, w, h: w.faults.corrupt(
                  ids=[arbitration_id(n, Command.SET_INPUT_POS) for n in (1, 2, 3)],
                  rate=0.2, direction="rx", start_s=c.clock.now()), True),
    FaultCase("drive error", "M1 reports DRV_FAULT and disarms",
              lambda c, w, h: w.raise_error("M1"), True),
    FaultCase("drive reboot", "M2 reboots mid-run (silent 0.5 s, encoder re-zeroed)",
              lambda c, w, h: w.reboot("M2"), True),
    FaultCase("drive silent", "M3 cut off the bus", lambda c, w, h: w.silence("M3"), True),
    FaultCase("send raises", "every host send raises CanOperationError", _fail_sends, True),
    FaultCase("bus-off", "host sends raise and no frame crosses the bus", _bus_off, True),
    FaultCase("NaN setpoint", "the inverse kinematics returns NaN for M1", _nan_setpoints, True),
)


def recording_complete(directory: Path, summary: dict) -> tuple[bool, str]:
    """Check that nothing recorded was lost: every tick a telemetry row, the CAN log
    readable to its end, the summary on disk and equal to the returned one."""
    with (directory / "telemetry.csv").open(newline="") as f:
        rows = sum(1 for _ in csv.reader(f)) - 1
    if rows != summary["ticks"]:
        return False, f"{rows} telemetry rows for {summary['ticks']} ticks"
    on_disk = json.loads((directory / "summary.json").read_text())
    if on_disk["ticks"] != summary["ticks"] or len(on_disk["faults"]) != len(summary["faults"]):
        return False, "summary.json differs from the run's summary"
    frames = sum(1 for _ in can.LogReader(str(directory / "can.asc")))
    if frames < summary["ticks"]:
        return False, f"only {frames} CAN frames logged for {summary['ticks']} ticks"
    return True, f"{rows} rows, {frames} frames"


def run_case(case: FaultCase, prepared: Prepared, directory: Path) -> dict[str, Any]:
    """Run ``prepared``'s scene with ``case`` injected at :data:`INJECT_AT_S`.

    Returns
    -------
    dict
        ``case``, ``faulted``, ``detection_s`` (injection to the first fault record),
        ``safe_s`` (injection to the final FAULT/READY transition), ``reaction``
        (the final transition's reason), ``final_state``, ``recording_complete`` and
        its detail, ``summary``.
    """
    holder: dict = {}
    t_inject: dict = {}
    p = prepared
    with contextlib.ExitStack() as stack:
        # The built-in virtual wrist, with a fault-injecting bus on the host's end.
        clock = SimClock()
        host, wrist = start_virtual_wrist(stack, p.motors, clock,
                                          plant=plant_for_scene(p.scene))
        holder["bus"] = stack.enter_context(FaultyBus(host))
        with open_scene(p.scene, prepared=p, record_dir=directory, bus=holder["bus"],
                        clock=clock, pose_source=wrist.pose_source) as run:
            controller = run.controller

            def fire() -> None:
                t_inject["t"] = controller._now()
                case.inject(controller, wrist, holder)

            clock.call_at(clock.now() + INJECT_AT_S, fire)
            summary = run.run(handle_signals=False)
    t0 = t_inject.get("t")
    faults = [f for f in summary["faults"] if t0 is not None and f["t_s"] >= t0]
    final = summary["transitions"][-1]
    ok, detail = recording_complete(directory, summary)
    return {
        "case": case.name,
        "description": case.description,
        "expect_fault": case.expect_fault,
        "faulted": bool(faults),
        "detection_s": (faults[0]["t_s"] - t0) if faults else None,
        "detected_as": faults[0]["detail"] if faults else None,
        "safe_s": (final["t_s"] - t0) if faults else None,
        "reaction": final["reason"],
        "final_state": summary["final_state"],
        "recording_complete": ok,
        "recording_detail": detail,
        "summary": summary,
    }
