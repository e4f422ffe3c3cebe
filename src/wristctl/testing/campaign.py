"""The fault campaign: inject each fault into a run on the virtual wrist and measure
what the controller does, how fast it reaches a safe state, and whether the recording
is complete.  ``tools/fault_campaign.py`` prints the table; the test suite runs the
same cases and checks each reaction.

Two kinds of case: :data:`CASES` inject a fault into a run in this process (simulated
clock); :data:`PROCESS_CASES` are what only a whole process meets (a stop signal from
outside, a full disk), run as ``python -m wristctl`` children.  Every case ends with
the closing rule checked on its CAN log (:func:`wristctl.testing.canlog.check_disarmed`):
nothing armed, or IDLE sent and confirmed.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import re
import resource
import signal
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can

import wristctl
from wristctl.canbus.odrive import Command
from wristctl.canbus.odrive.layout import arbitration_id
from wristctl.clock import SimClock
from wristctl.rig import start_virtual_wrist
from wristctl.session import Prepared, open_scene, plant_for_scene
from wristctl.sim import FaultyBus
from wristctl.testing.canlog import check_disarmed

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
    names = {m.node_id: m.name for m in p.motors.motors}
    disarm = check_disarmed(directory)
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
        "can_log": disarm.describe(),
        "can_log_ok": disarm.ok,
        "can_log_unconfirmed": sorted(names[n] for n in disarm.unconfirmed),
        "summary": summary,
    }


@dataclass(frozen=True)
class ProcessCase:
    """A case only a whole process meets, run as a ``python -m wristctl`` child.

    Attributes
    ----------
    name : str
    description : str
    argv : tuple of str
        The command line after ``wristctl``; ``{record}`` stands for the recording
        folder.
    signum : int or None
        Sent once the child reports the run under way (a ``RUNNING`` progress line).
    file_size_limit : int or None
        ``RLIMIT_FSIZE`` of the child [bytes]: every file it writes stops there, as on
        a full disk.
    exit_code : int
        The exit status the case must end with.
    final_state : str
        The run's final state in ``summary.json``.
    """

    name: str
    description: str
    argv: tuple[str, ...]
    signum: int | None
    file_size_limit: int | None
    exit_code: int
    final_state: str


PROCESS_CASES: tuple[ProcessCase, ...] = (
    ProcessCase("SIGHUP", "the terminal closes (or the ssh session drops) during "
                "`run --realtime`", ("run", "stiffen", "--realtime", "--record", "{record}"),
                signal.SIGHUP, None, 128 + signal.SIGHUP, "READY"),
    ProcessCase("SIGQUIT", "SIGQUIT (Ctrl-\\) during `run --realtime`",
                ("run", "stiffen", "--realtime", "--record", "{record}"),
                signal.SIGQUIT, None, 128 + signal.SIGQUIT, "READY"),
    ProcessCase("full disk", "every file of the recording stops at 300 kB during `run`",
                ("run", "square", "--record", "{record}"), None, 300_000, 1, "FAULT"),
)


def _child_env() -> dict[str, str]:
    """This process's environment, with the wristctl it imported first on the path (the
    child runs the same code) and no configuration folder of the caller's."""
    env = {k: v for k, v in os.environ.items() if k != "WRISTCTL_CONFIG_DIR"}
    src = str(Path(wristctl.__file__).resolve().parent.parent)
    env["PYTHONPATH"] = os.pathsep.join([src, *filter(None, [env.get("PYTHONPATH")])])
    return env


def _limit_files(size: int) -> Callable[[], None]:
    def limit() -> None:  # in the child, before exec
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))

    return limit


def run_process_case(case: ProcessCase, directory: Path, timeout_s: float = 300.0,
                     ) -> dict[str, Any]:
    """Run ``case`` as a child process recording into ``directory / "rec"``.

    The signal, if any, is sent when the child's progress line reads ``RUNNING`` (the
    child's own report, not a time).

    Returns
    -------
    dict
        ``case``, ``exit_code``, ``expected_exit_code``, ``traceback`` (whether the
        output shows one), ``output`` (stdout and stderr), ``summary`` (None when there
        is no ``summary.json``), ``final_state``, ``recording_complete`` and its detail
        (every tick a telemetry row; with a failed write, every row written a whole
        row), ``can_frames`` (in the CAN log), ``disabled_confirmed`` (the summary's),
        ``can_log`` (the closing rule read from the CAN log, in words), ``can_log_ok``
        (None when there is no log, or a failed write cut its end) and
        ``can_log_unconfirmed``.
    """
    record = directory / "rec"
    argv = [a.replace("{record}", str(record)) for a in case.argv]
    proc = subprocess.Popen(
        [sys.executable, "-m", "wristctl", *argv], stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, env=_child_env(),
        preexec_fn=None if case.file_size_limit is None else _limit_files(case.file_size_limit))
    seen = []
    try:
        if case.signum is not None:
            while True:
                line = proc.stderr.readline()
                if not line:
                    break  # ended before it ran: the exit code tells
                seen.append(line)
                if re.search(r"RUNNING", line):
                    proc.send_signal(case.signum)
                    break
        out, err = proc.communicate(timeout=timeout_s)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    output = out + "".join(seen) + err
    summary_path = record / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else None
    result: dict[str, Any] = {
        "case": case.name,
        "description": case.description,
        "exit_code": proc.returncode,
        "expected_exit_code": case.exit_code,
        "traceback": "Traceback" in output,
        "output": output,
        "summary": summary,
        "final_state": None if summary is None else summary["final_state"],
    }
    result["recording_complete"], result["recording_detail"] = _process_recording(
        record, summary)
    has_log = (record / "can.asc").is_file()
    result["can_frames"] = sum(1 for _ in can.LogReader(str(record / "can.asc"))) if has_log else 0
    errors = [] if summary is None else (summary.get("recording") or {}).get("errors", [])
    cut = [e for e in errors if "can.asc" in e]
    confirmed = {} if summary is None else summary.get("disabled_confirmed") or {}
    result["disabled_confirmed"] = confirmed
    if not has_log:
        result.update(can_log="no CAN log", can_log_ok=None, can_log_unconfirmed=[])
    elif cut:
        # A full disk stops the CAN log too: its end (the stop, IDLE and the drives'
        # answers) is not on disk, so the rule cannot be read from it; the summary's
        # confirmation (the heartbeats the host received) is what is left.
        ok = [n for n, c in confirmed.items() if c]
        result.update(can_log=f"cut after {result['can_frames']} frames by the failed write, "
                              "the rule cannot be read from it; summary.json: IDLE confirmed by "
                              f"{' '.join(ok) or 'none'}",
                      can_log_ok=None, can_log_unconfirmed=[])
    else:
        names = _node_names()
        disarm = check_disarmed(record)
        result.update(can_log=disarm.describe(), can_log_ok=disarm.ok,
                      can_log_unconfirmed=sorted(names[n] for n in disarm.unconfirmed))
    return result


def _node_names() -> dict[int, str]:
    from wristctl.config.motors import load_motors_config

    return {m.node_id: m.name for m in load_motors_config().motors}


def _process_recording(record: Path, summary: dict | None) -> tuple[bool, str]:
    """Whole rows only, and as many as the run says it wrote (every tick's, unless a
    write failed: then the rows it wrote before)."""
    if summary is None:
        return False, "no summary.json"
    with (record / "telemetry.csv").open(newline="") as f:
        rows = list(csv.reader(f))
    if len({len(r) for r in rows}) != 1:
        return False, "a telemetry row was cut"
    failed = bool((summary.get("recording") or {}).get("errors"))
    want = summary["recording"]["rows_written"] if failed else summary["ticks"]
    if len(rows) - 1 != want:
        return False, f"{len(rows) - 1} telemetry rows for {want}"
    frames = sum(1 for _ in can.LogReader(str(record / "can.asc")))
    return True, f"{len(rows) - 1} rows, {frames} frames" + (" (a write failed)" if failed else "")
