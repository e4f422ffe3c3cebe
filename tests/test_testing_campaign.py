"""The fault campaign on the virtual wrist: every fault gets the reaction it needs,
a bounded time to a safe state, and a complete recording; every run ends with the
closing rule read from its CAN log: nothing armed, or IDLE sent and confirmed."""

from __future__ import annotations

import signal

import pytest

from wristctl.session import prepare
from wristctl.testing.campaign import CASES, PROCESS_CASES, run_case, run_process_case

# Who cannot confirm the end: the drive cut off, every drive when no frame crosses the
# bus.  (When only the host's sends fail, the drives' own watchdogs disarm them and
# their IDLE heartbeats still arrive.)
UNCONFIRMED = {"drive silent": {"M3"}, "bus-off": {"M1", "M2", "M3"}}
# Where no IDLE request can leave the host: its sends fail.
SENDS_FAIL = {"send raises", "bus-off"}


@pytest.fixture(scope="module")
def diagonal():
    return prepare("diagonal")


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_fault_reaction_and_recording(case, diagonal, tmp_path) -> None:
    r = run_case(case, diagonal, tmp_path)
    assert r["recording_complete"], r["recording_detail"]
    # The closing rule on the CAN log, whatever the controller believes it did.
    assert set(r["can_log_unconfirmed"]) == UNCONFIRMED.get(case.name, set()), r["can_log"]
    unconfirmed = {n for n, ok in r["summary"]["disabled_confirmed"].items() if not ok}
    assert set(r["can_log_unconfirmed"]) == unconfirmed  # the log and the summary agree
    if case.name not in SENDS_FAIL | set(UNCONFIRMED):
        assert r["can_log_ok"], r["can_log"]
    if not case.expect_fault:
        assert not r["faulted"], r["detected_as"]
        assert r["final_state"] == "READY"
        assert r["summary"]["tracking_error_deg"]["max_at_dwell"] <= 0.1
        return
    assert r["faulted"]
    assert r["final_state"] == "FAULT"
    # Detected within the feedback timeout plus one heartbeat period, safe within a
    # controlled stop (deceleration and the 0.2 s hold) after that.  Corrupted
    # commands have no timeout: they are caught when a flipped bit moves a drive past
    # the following-error threshold, and when the (seeded) flips first do that depends
    # on where the scene is; on the diagonal to the identified model's limits that was
    # 0.386 s (0.35 s held for the fixed +-14 deg diagonal before issue 12).
    bound = 0.5 if case.name == "corrupt commands" else 0.35
    assert r["detection_s"] <= bound
    # The end is each drive's own IDLE confirmation; a drive that cannot give it (cut off
    # the bus) is asked again and e-stopped, each after one more bounded wait.
    shutdown = r["summary"]["shutdown"]
    escalated = len(shutdown["estopped"]) > 0
    assert r["safe_s"] <= 1.0 + (2 * shutdown["wait_s"] if escalated else 0.0)
    unconfirmed = {n for n, ok in r["summary"]["disabled_confirmed"].items() if not ok}
    assert unconfirmed == UNCONFIRMED.get(case.name, set()), case.name
    communication = r["summary"]["faults"][0]["kind"] == "communication"
    if communication:
        assert r["reaction"].startswith("emergency stop")
    else:
        assert r["reaction"].startswith("stopped and disabled")
        rows = r["summary"]["ticks"]
        assert rows > 0


@pytest.mark.parametrize("case", PROCESS_CASES, ids=[c.name for c in PROCESS_CASES])
def test_a_stop_signal_or_a_full_disk_ends_safe_and_recorded(case, tmp_path) -> None:
    """A closed terminal or SIGQUIT during `run --realtime` stops like Ctrl-C; a full
    disk (every file stops at 300 kB) stops the run cleanly, keeps whole rows and names
    the file.  Neither leaves a drive armed."""
    r = run_process_case(case, tmp_path)
    out, summary = r["output"], r["summary"]
    assert r["exit_code"] == case.exit_code, out[-3000:]
    assert not r["traceback"], out[-3000:]
    assert r["final_state"] == case.final_state
    assert r["recording_complete"], r["recording_detail"]
    assert r["disabled_confirmed"] == {"M1": True, "M2": True, "M3": True}
    assert summary["transitions"][-1]["reason"].startswith("stopped and disabled")
    if case.signum is not None:
        name = signal.Signals(case.signum).name
        assert f"INTERRUPTED by {name}" in out
        assert summary["interrupted"]["signal"] == name and summary["ticks"] > 0
        assert r["can_log_ok"], r["can_log"]
        return
    record = tmp_path / "rec"
    assert f"RECORDING FAILED: could not write {record / 'telemetry.csv'}" in out
    assert summary["complete"] is False and summary["faults"][0]["kind"] == "recording"
    assert summary["recording"]["rows_written"] > 0
    assert r["can_frames"] >= summary["recording"]["frames_written"] > 0
    # Whether the CAN log met the limit too depends on how far the writer was behind
    # the (simulated) run; when it did, the rule cannot be read from its end.
    cut = any("can.asc" in e for e in summary["recording"]["errors"])
    if cut:
        assert r["can_log_ok"] is None and "cut after" in r["can_log"], r["can_log"]
    else:
        assert r["can_log_ok"], r["can_log"]
