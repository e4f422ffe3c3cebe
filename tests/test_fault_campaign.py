"""The fault campaign on the virtual wrist: every fault gets the reaction it needs,
a bounded time to a safe state, and a complete recording."""

from __future__ import annotations

import pytest

from wristctl.control.session import prepare
from wristctl.testing.campaign import CASES, run_case

# Who cannot confirm the end: the drive cut off, every drive when no frame crosses the
# bus.  (When only the host's sends fail, the drives' own watchdogs disarm them and
# their IDLE heartbeats still arrive.)
UNCONFIRMED = {"drive silent": {"M3"}, "bus-off": {"M1", "M2", "M3"}}


@pytest.fixture(scope="module")
def diagonal():
    return prepare("diagonal")


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_fault_reaction_and_recording(case, diagonal, tmp_path) -> None:
    r = run_case(case, diagonal, tmp_path)
    assert r["recording_complete"], r["recording_detail"]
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
