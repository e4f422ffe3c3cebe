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
