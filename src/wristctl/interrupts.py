"""Stop requests from signals.

Ctrl-C (SIGINT), SIGTERM, a closed terminal or dropped ssh session (SIGHUP) and
SIGQUIT all mean "stop": while motion runs they become a request that the waiting
loops honour (:func:`signals_request_stop`), so motion always ends in a controlled
stop; anywhere else (:func:`signals_interrupt`, installed by the command line) they
raise :class:`SignalInterrupt` where Python code runs next, never inside a call of
the compiled statics kernel (:func:`deferring`): an exception raised there would
surface as numba's ``SystemError`` instead of an interrupt.

A command that was interrupted exits ``128 + signal`` (130 for SIGINT, 143 for
SIGTERM, 129 for SIGHUP, 131 for SIGQUIT; README *Exit status*), never 0, and says
"interrupted" in its output.
"""

from __future__ import annotations

import contextlib
import functools
import signal
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")
                     if hasattr(signal, name))
"""The signals that ask wristctl to stop (SIGHUP and SIGQUIT where the OS has them)."""

F = TypeVar("F", bound=Callable[..., Any])


def signal_name(signum: int) -> str:
    """``"SIGINT"`` for 2, and so on."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def exit_code(signum: int) -> int:
    """The exit status of a command stopped by ``signum`` (the shell's 128 + n)."""
    return 128 + int(signum)


class SignalInterrupt(KeyboardInterrupt):
    """A stop signal outside motion: unwinds the work like Ctrl-C does.

    Attributes
    ----------
    signum : int
    exit_code : int
        ``128 + signum``.
    """

    def __init__(self, signum: int) -> None:
        self.signum = int(signum)
        self.exit_code = exit_code(signum)
        super().__init__(signal_name(signum))


class _Deferral:
    """Process-wide state of :func:`deferring`: how deep in compiled calls the main
    thread is, and the signal that arrived meanwhile."""

    depth = 0
    pending: int | None = None


def deferring(fn: F) -> F:
    """Wrap a compiled (numba) function so that a stop signal arriving during a call
    takes effect when the call has returned.

    Under :func:`signals_interrupt` the handler only notes the signal while such a
    call runs; the wrapper raises :class:`SignalInterrupt` once the outermost one
    has returned.  Elsewhere the wrapper only counts (two integer updates a call).
    """

    @functools.wraps(fn)
    def call(*args: Any, **kwargs: Any) -> Any:
        _Deferral.depth += 1
        try:
            return fn(*args, **kwargs)
        finally:
            _Deferral.depth -= 1
            if _Deferral.pending is not None and _Deferral.depth == 0:
                signum, _Deferral.pending = _Deferral.pending, None
                raise SignalInterrupt(signum)

    return call  # type: ignore[return-value]


@contextlib.contextmanager
def signals_interrupt() -> Iterator[None]:
    """Within the block every stop signal raises :class:`SignalInterrupt` (SIGINT as
    Ctrl-C would), deferred to the end of a :func:`deferring` call in progress.

    Outside the main thread (where Python cannot install handlers) the block runs
    unchanged.  :func:`signals_request_stop` inside it takes over while motion runs.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, _frame: object) -> None:
        if _Deferral.depth:
            if _Deferral.pending is None:
                _Deferral.pending = int(signum)
            return
        raise SignalInterrupt(signum)

    with _handlers(handler):
        yield
    _Deferral.pending = None


@contextlib.contextmanager
def _handlers(handler: Callable[[int, Any], None]) -> Iterator[None]:
    previous = {}
    for sig in STOP_SIGNALS:
        previous[sig] = signal.signal(sig, handler)
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


@contextlib.contextmanager
def signals_request_stop(request: Callable[[int], None]) -> Iterator[None]:
    """Within the block every stop signal calls ``request(signum)`` instead of killing.

    ``request`` runs in the signal handler: it must only set a flag.  Outside the
    main thread (where Python cannot install handlers) the block runs unchanged.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, _frame: object) -> None:
        request(signum)

    with _handlers(handler):
        yield


class StopFlag:
    """A stop request set from a signal handler and polled by waiting loops.

    Attributes
    ----------
    signum : int or None
        The first signal received (later ones do not overwrite it).
    """

    def __init__(self) -> None:
        self.signum: int | None = None

    def __call__(self, signum: int) -> None:
        if self.signum is None:
            self.signum = int(signum)

    def __bool__(self) -> bool:
        return self.signum is not None

    def is_set(self) -> bool:
        """Whether a stop was requested (as :meth:`threading.Event.is_set`)."""
        return self.signum is not None

    def wait(self, timeout: float) -> bool:
        """Sleep ``timeout`` [s] unless a stop was requested; whether one was.

        The pacing wait of a polling loop, where a :class:`threading.Event` would be
        set from the handler: ``Event.set`` takes a lock, and a signal that arrives
        while the main thread holds that lock inside ``Event.wait`` deadlocks the
        process.  A signal cuts the sleep short only by the handler's return (PEP 475),
        so the loop sees the request within ``timeout``.
        """
        if self.signum is None:
            time.sleep(timeout)
        return self.signum is not None
