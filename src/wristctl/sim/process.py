"""``wristctl sim`` as a child process, for tests and benchmarks across processes.

:class:`SimProcess` starts ``python -m wristctl sim`` with the given arguments, waits
(bounded) for its ``wristctl sim: serving`` line, and stops it with SIGTERM, a bounded
wait and SIGKILL if needed.  Use it as a context manager so the process never
outlives its user.  :data:`NETNS_SETUP` is the shell command that makes a fresh
network namespace carry multicast on loopback (``udp_multicast`` between processes
without anything leaving the host).
"""

from __future__ import annotations

import os
import selectors
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from types import TracebackType

NETNS_SETUP = "ip link set lo up && ip route add 224.0.0.0/4 dev lo"
"""Inside a new network namespace: loopback up, multicast routed on it."""


def unshare_commands() -> list[list[str]]:
    """``unshare`` prefixes for a private network namespace, best first: ``unshare -n``
    as root (keeps the capabilities ``chrt`` needs), then ``unshare -rn`` (a user
    namespace, for everyone where the kernel permits it)."""
    rootless = ["unshare", "-rn"]
    return [["unshare", "-n"], rootless] if os.geteuid() == 0 else [rootless]


def private_netns() -> tuple[list[str] | None, str]:
    """The first prefix of :func:`unshare_commands` that can make a namespace with
    multicast on loopback, or None and the reason none can."""
    reasons = []
    for prefix in unshare_commands():
        try:
            probe = subprocess.run([*prefix, "sh", "-c", NETNS_SETUP], capture_output=True,
                                   text=True, timeout=30)
        except (OSError, subprocess.TimeoutExpired) as exc:
            reasons.append(f"{' '.join(prefix)}: {exc}")
            continue
        if probe.returncode == 0:
            return prefix, ""
        reasons.append(f"{' '.join(prefix)}: {probe.stderr.strip() or probe.returncode}")
    return None, "cannot create a private network namespace (" + "; ".join(reasons) + ")"


class SimProcess:
    """``wristctl sim ARGS`` in a child process.

    Parameters
    ----------
    args : sequence of str
        Arguments after ``wristctl sim`` (bus options, ``--pose-udp`` …).
    prefix : sequence of str
        Put before the interpreter, e.g. ``["chrt", "-f", "20"]``.
    ready_timeout_s : float
        Longest wait for the ``serving`` line [s].

    Raises
    ------
    RuntimeError
        The process did not report serving in time (its stderr is in the message);
        it is killed first.
    """

    def __init__(self, args: Sequence[str], prefix: Sequence[str] = (),
                 ready_timeout_s: float = 30.0) -> None:
        self.cmd = [*prefix, sys.executable, "-m", "wristctl", "sim", *args]
        self.proc = subprocess.Popen(self.cmd, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self._partial = ""  # stderr read but not yet split into lines
        self._sel = selectors.DefaultSelector()
        assert self.proc.stderr is not None
        self._sel.register(self.proc.stderr, selectors.EVENT_READ)
        try:
            self.wait_for("wristctl sim: serving", ready_timeout_s)
        except RuntimeError:
            self.kill()
            raise

    def wait_for(self, text: str, timeout_s: float = 30.0) -> str:
        """Read stderr lines until one contains ``text`` (bounded by ``timeout_s``).

        Reads the pipe's file descriptor directly: a buffered ``readline`` could take
        two lines at once and leave the second in its buffer, where ``select`` cannot
        see it.
        """
        deadline = time.monotonic() + timeout_s
        assert self.proc.stderr is not None
        fd = self.proc.stderr.fileno()
        while True:
            while "\n" in self._partial:
                line, self._partial = self._partial.split("\n", 1)
                self.lines.append(line + "\n")
                if text in line:
                    return line + "\n"
            remaining = deadline - time.monotonic()
            if remaining <= 0.0 or not self._sel.select(timeout=remaining):
                break
            chunk = os.read(fd, 65536)
            if not chunk:
                break  # stderr closed: the process ended
            self._partial += chunk.decode("utf-8", errors="replace")
        raise RuntimeError(f"wristctl sim did not print {text!r} within {timeout_s:g} s "
                           f"(exit code {self.proc.poll()}); stderr: "
                           f"{''.join(self.lines)}{self._partial}")

    def stop(self, timeout_s: float = 15.0) -> str:
        """SIGTERM, wait at most ``timeout_s``, SIGKILL if still running; return stderr
        (ending in a line that says so when the process had to be killed)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        killed = ""
        try:
            _out, err = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _out, err = self.proc.communicate(timeout=timeout_s)
            killed = (f"[SimProcess: killed; wristctl sim did not exit within {timeout_s:g} s "
                      "of SIGTERM]\n")
        self._sel.close()
        return "".join(self.lines) + self._partial + (err or "") + killed

    def kill(self) -> None:
        """SIGKILL now (a lost bus) and reap the process."""
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.communicate(timeout=15.0)
        self._sel.close()

    def __enter__(self) -> SimProcess:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self.proc.poll() is None:
            self.stop()
