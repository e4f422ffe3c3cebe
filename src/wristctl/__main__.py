"""``python -m wristctl`` is the same as the ``wristctl`` console script (:func:`run`)."""

import os
import signal
import sys

# The stop signals (wristctl.interrupts.STOP_SIGNALS, which is not imported yet).
_STOP = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")
              if hasattr(signal, n))


def _stop_outside_the_command(signum: int, _frame: object) -> None:
    """A stop signal before the command line has installed its own handlers (while
    the modules load) or after it has removed them (on the way out): end as the
    shell's ``128 + signal``, with one line and no traceback.

    ``os.write`` (unbuffered) is safe in a handler that may interrupt a ``print``.
    """
    name = signal.Signals(signum).name
    os.write(2, f"wristctl: interrupted by {name}\n".encode())
    raise SystemExit(128 + signum)


def run() -> None:
    """The program: handlers for the stop signals first, then the command line.

    Without them a Ctrl-C while the modules load (a few hundred ms) would print
    Python's ``KeyboardInterrupt`` traceback, and one after the command returned would
    kill the process without a word.
    """
    for sig in _STOP:
        signal.signal(sig, _stop_outside_the_command)
    from wristctl.cli import main

    sys.exit(main())


if __name__ == "__main__":
    run()
