"""Hardware-in-the-loop across processes (the cases are in ``tests/hil_cases.py``).

``wristctl sim`` and ``wristctl run`` / ``calibrate`` run as separate processes on one
CAN bus in real time:

* **udp_multicast** (python-can's interface between processes): only inside a private
  network namespace that this test creates (``unshare -n`` as root, ``unshare -rn``
  otherwise; then ``ip link set lo up`` and ``ip route add 224.0.0.0/4 dev lo``), so
  no frame can leave the host; skipped, with the reason, where neither is permitted;
* **vcan0** (SocketCAN) where the kernel has it;
* **slcan**: the drives behind an emulated CAN–USB adapter (``wristctl sim --slcan``,
  a pseudo-terminal), python-can's ``slcan`` interface on the controller side; no
  network namespace needed (the ``test_slcan_*`` cases of ``hil_cases.py``).

Every case here is marked ``hil`` (``-m "not hil"`` leaves them out).

Each runs the cases in one child pytest (bounded by a timeout; the child kills every
process it started) and fails with the child's report.  Where ``chrt -f`` is permitted
(root outside a user namespace) the child runs both processes SCHED_FIFO.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from wristctl.sim.process import NETNS_SETUP, private_netns

CASES = Path(__file__).with_name("hil_cases.py")
HAS_VCAN = Path("/sys/class/net/vcan0").exists()


def _can_chrt(prefix: list[str]) -> bool:
    """SCHED_FIFO for the sim and the controller, only when asked for
    (``WRISTCTL_HIL_FIFO=1``) and permitted.

    Not by default: on a two-core machine the two real-time processes, the test's
    own clients (odrive-can, the pose stream) and pytest compete for both cores, and a
    FIFO process that keeps a core busy starves the others outright; once FIFO tasks
    use 95 % of a period (``sched_rt_runtime_us``) the kernel throttles them all for
    the rest of it.  Measured here: with FIFO, stale-feedback faults and odrive-can
    time-outs in some runs; with the normal scheduler, none.
    """
    if os.environ.get("WRISTCTL_HIL_FIFO") != "1" or shutil.which("chrt") is None:
        return False
    probe = subprocess.run([*prefix, "chrt", "-f", "1", "true"], capture_output=True,
                           timeout=30)
    return probe.returncode == 0


def _namespace() -> tuple[list[str] | None, str]:
    """The unshare prefix that works here, or None and why none does."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return None, "needs the unshare and ip commands (util-linux, iproute2)"
    try:
        import msgpack  # noqa: F401  (python-can's udp_multicast needs it)
    except ImportError:
        return None, ("python-can's udp_multicast needs msgpack: "
                      "pip install 'python-can[multicast]'")
    return private_netns()


def _run_cases(bus: str, marker: str, timeout_s: float) -> None:
    select = "slcan" if bus == "slcan" else "not slcan"
    if importlib.util.find_spec("motioncapture") is None:
        # The motion-capture case needs the optional wristctl[mocap] (libmotioncapture
        # has wheels for x86-64 Linux only); without it the case is left out, never
        # skipped inside the child, where a skip means a broken set-up.
        select += " and not mocap"
    pytest_cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                  "-m", marker, "-k", select, str(CASES)]
    env = dict(os.environ, WRISTCTL_HIL_BUS=bus)
    if bus == "udp_multicast":
        prefix, reason = _namespace()
        if prefix is None:
            pytest.skip(reason)
        inner = " ".join(f"'{a}'" for a in pytest_cmd)
        cmd = [*prefix, "sh", "-c", f"{NETNS_SETUP} && exec {inner}"]
        env["WRISTCTL_HIL_CHRT"] = "1" if _can_chrt(prefix) else "0"
    else:
        cmd = pytest_cmd
        env["WRISTCTL_HIL_CHRT"] = "1" if _can_chrt([]) else "0"
    if bus == "slcan":
        try:
            import serial  # noqa: F401  (python-can's slcan interface needs pyserial)
        except ImportError:
            pytest.skip("python-can's slcan interface needs pyserial: pip install pyserial")
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, env=env,
                              cwd=CASES.parent.parent)
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"the HIL cases on {bus} did not finish within {timeout_s} s:\n"
                    f"{(exc.stdout or b'')[-5000:]!r}")
    report = proc.stdout[-8000:] + proc.stderr[-3000:]
    assert proc.returncode == 0, report
    assert " passed" in proc.stdout and "skipped" not in proc.stdout.splitlines()[-1], report


BUSES = [
    pytest.param("udp_multicast", id="udp_multicast-netns"),
    pytest.param("slcan", id="slcan-pty"),
    pytest.param("vcan0", id="vcan0", marks=[
        pytest.mark.vcan,
        pytest.mark.skipif(not HAS_VCAN, reason="no SocketCAN vcan0 on this kernel"),
    ]),
]


@pytest.mark.hil
@pytest.mark.parametrize("bus", BUSES)
def test_hil_across_processes(bus: str) -> None:
    _run_cases(bus, "not slow", timeout_s=600.0)


@pytest.mark.hil
@pytest.mark.slow
@pytest.mark.parametrize("bus", BUSES)
def test_hil_across_processes_slow_cases(bus: str) -> None:
    _run_cases(bus, "slow", timeout_s=600.0)
