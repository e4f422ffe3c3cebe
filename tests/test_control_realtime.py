"""The real-time requests of the control loop: CPU lists, affinity, SCHED_FIFO, locked
memory and the collector paused during motion."""

from __future__ import annotations

import gc
import os
import subprocess
import sys
import weakref

import pytest

from wristctl.control.realtime import (
    CollectorPause,
    RealtimeError,
    parse_cpu_list,
    set_cpu_affinity,
    set_realtime_priority,
)


def test_cpu_lists_read_like_taskset() -> None:
    assert parse_cpu_list("0") == {0}
    assert parse_cpu_list("0,2-3") == {0, 2, 3}
    assert parse_cpu_list(" 1 , 4-4") == {1, 4}
    for bad in ("", "a", "1-", "-1", "3-1", "1,,2", "1.5"):
        with pytest.raises(ValueError, match="CPU"):
            parse_cpu_list(bad)


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="Linux only")
def test_affinity_outside_the_allowed_cpus_is_refused_and_changes_nothing() -> None:
    before = os.sched_getaffinity(0)
    with pytest.raises(RealtimeError, match="not available to this process; allowed"):
        set_cpu_affinity(frozenset({max(before) + 4096}))
    assert os.sched_getaffinity(0) == before
    set_cpu_affinity(frozenset(before))  # the allowed set itself is accepted
    assert os.sched_getaffinity(0) == before


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux only")
def test_realtime_priority_is_range_checked_and_applied_or_refused_clearly() -> None:
    with pytest.raises(RealtimeError, match="must be in"):
        set_realtime_priority(100000)
    # In a child: SCHED_FIFO either takes effect (a privileged user) or is refused with
    # the way to permit it; either way the test process keeps its own scheduling.
    child = subprocess.run(
        [sys.executable, "-c",
         "import os\n"
         "from wristctl.control.realtime import RealtimeError, set_realtime_priority\n"
         "try:\n"
         "    set_realtime_priority(1)\n"
         "except RealtimeError as exc:\n"
         "    print('refused', exc)\n"
         "else:\n"
         "    print('fifo', os.sched_getscheduler(0) == os.SCHED_FIFO)\n"],
        capture_output=True, text=True, timeout=60, check=True)
    out = child.stdout.strip()
    assert out == "fifo True" or (out.startswith("refused") and "CAP_SYS_NICE" in out), out


def test_the_collector_is_off_during_motion_and_collects_only_when_asked() -> None:
    class Node:
        pass

    was = gc.isenabled()
    with CollectorPause() as pause:
        assert not gc.isenabled() and pause.frozen_objects > 0
        a, b = Node(), Node()
        a.other, b.other = b, a  # a reference cycle only the collector frees
        alive = weakref.ref(a)
        del a, b
        for _ in range(2000):  # allocations that would trigger a collection
            [Node() for _ in range(10)]
        assert alive() is not None
        assert pause.collect() >= 0.0
        assert alive() is None
    assert gc.isenabled() == was and gc.get_freeze_count() == 0
    s = pause.summary()
    assert s["collections"] == 1 and s["collected_objects"] >= 2
    assert s["collection_longest_s"] == s["collection_total_s"] >= 0.0


def _wristctl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "wristctl", *args], capture_output=True,
                          text=True, timeout=120)


def test_realtime_options_are_refused_clearly_before_anything_runs(tmp_path) -> None:
    """--cpu outside the allowed set, a bad CPU list, a priority out of range and a
    real-time priority on the simulated clock: exit 2 naming the option, nothing
    recorded."""
    record = tmp_path / "rec"
    for args, says in ((["--cpu", "4096"], "--cpu: CPU 4096 is not available"),
                       (["--cpu", "1-0"], "argument --cpu: CPU range '1-0' runs backwards"),
                       (["--rt-priority", "5"], "--rt-priority is for a loop on the real clock")):
        got = _wristctl("run", "square", "--record", str(record), *args)
        assert got.returncode == 2 and says in got.stderr, (args, got.stderr)
        assert not record.exists() or not any(record.iterdir())
    got = _wristctl("calibrate", "zero", "--rt-priority", "5")
    assert got.returncode == 2 and "(a real bus)" in got.stderr, got.stderr


def test_a_run_pauses_the_collector_during_motion_and_restores_it(monkeypatch) -> None:
    """The controller collects only between segments: at each segment after the first
    and at each dwell's start; afterwards the collector is as it was."""
    from pathlib import Path

    from wristctl.paths import CONFIG_DIR_ENV
    from wristctl.session import prepare, run_scene

    data = Path(__file__).parent / "data" / "sim_golden"
    monkeypatch.setenv(CONFIG_DIR_ENV, str(data / "config"))  # the short scene's mechanism
    scene = data / "short_tilt.yaml"
    prepared = prepare(scene, table_progress=False)
    was = gc.isenabled()
    summary = run_scene(scene, prepared=prepared, handle_signals=False)
    assert gc.isenabled() == was and gc.get_freeze_count() == 0
    moves = sum(1 for seg in prepared.segments if seg.kind == "move")
    expected = (len(prepared.segments) - 1) + moves
    pause = summary["garbage_collector"]
    assert pause["collector"] == "paused from the enable to the end of the run"
    assert pause["collections"] == expected and pause["frozen_objects"] > 0
