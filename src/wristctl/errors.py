"""The exception hierarchy of wristctl.

Everything wristctl raises on purpose derives from :class:`WristError`, except bad
arguments to pure functions, which raise :class:`ValueError` stating the shape or
range received.  No exception is ever swallowed into ``None``.
"""

from __future__ import annotations


class WristError(Exception):
    """Root of every wristctl error."""


class ConfigError(WristError, ValueError):
    """A configuration file is invalid.

    Parameters
    ----------
    source : str
        The file (or ``"<overlay>"``) the value came from.
    key : str
        Dotted path of the offending key, e.g. ``"elements[3].stiffness_N_per_m"``.
    problem : str
        What is wrong and what is allowed.
    """

    def __init__(self, source: str, key: str, problem: str) -> None:
        self.source = source
        self.key = key
        self.problem = problem
        super().__init__(f"{source}: {key}: {problem}")


class EquilibriumError(WristError):
    """The statics solver did not reach an equilibrium within tolerance."""


class UnreachableTarget(WristError):
    """An inverse-kinematics target violates a constraint.

    Parameters
    ----------
    constraint : str
        The violated constraint (e.g. ``"remaining tendon length"``).
    message : str
        Human-readable detail including the nearest reachable value.
    nearest : object, optional
        The nearest reachable value, when one is known.
    """

    def __init__(self, constraint: str, message: str, nearest: object = None) -> None:
        self.constraint = constraint
        self.nearest = nearest
        super().__init__(f"unreachable target ({constraint}): {message}")


class CommunicationError(WristError):
    """The CAN bus could not carry a frame or feedback stopped arriving."""


class DriveFault(WristError):
    """A drive reported an error (the message carries the decoded error text)."""


class CalibrationError(WristError):
    """Calibration failed: a limit during homing, or data that cannot be fitted."""


class InputError(WristError, ValueError):
    """Bad input from the user: an argument, a path, or the content of a file.

    The message says what was wrong and what is allowed; the command line exits 2.
    """


class UsageError(InputError):
    """A command-line argument is invalid; the message says what is allowed."""


class OutputError(WristError):
    """A result was computed but could not be written (the message names the path)."""


class Interrupted(WristError):
    """A stop request (SIGINT, SIGTERM) ended work early, after a controlled stop.

    Parameters
    ----------
    signum : int
        The signal that asked for the stop.
    message : str
        What was stopped and in which state it was left.

    Attributes
    ----------
    exit_code : int
        ``128 + signum``, the shell's convention (130 for SIGINT, 143 for SIGTERM).
    """

    def __init__(self, signum: int, message: str) -> None:
        self.signum = int(signum)
        self.exit_code = 128 + self.signum
        super().__init__(message)


class CalibrationDataError(CalibrationError, InputError):
    """A calibration input (recording, motion-capture file) is malformed or insufficient.

    It is bad input: the command line exits 2, and nothing is written.
    """
