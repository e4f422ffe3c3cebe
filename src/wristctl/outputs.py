"""Output paths, checked before the work starts.

Every command that writes checks its outputs first, so that a mistake in a path is
a one-line error (exit 2) before any motion or minutes of computing, never a
traceback after them:

* a **recording folder** (``--record``) must be creatable and writable; one that
  already holds a recording is refused unless the user says ``--overwrite``, which
  removes the old recording's files when the new recording starts, so that nothing
  of the old run (PNGs included) stands beside the new one; a recording claims its
  folder with a lock while it runs, so a second run into the same folder is refused;
* an **output file** (``--out``, ``--plot FILE``, ``--pose-csv``) must have an
  existing, writable folder, must not be a folder, must not exist unless
  ``--overwrite`` is given, must not be one of the command's own inputs, and must
  have a suffix the writer knows.

What still fails at the end (a disk that fills up) raises :class:`OutputError`
naming the path; the commands print their result before reporting it.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from wristctl.errors import InputError, OutputError

PathLike = str | Path

#: The files a wristctl recording consists of (``run --record``, ``calibrate sweep``,
#: ``calibrate zero --record``, and the PNGs ``plot`` draws into it).
RECORDING_FILES = ("telemetry.csv", "can.asc", "summary.json", "scene.yaml", "zero.json",
                   "displacement.png", "rotation.png", "track_xy.png")
#: Image file types matplotlib writes (``--plot FILE``).
IMAGE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff",
                  ".webp")
#: Files whose presence means the folder holds a recording.
_RECORDING_MARKERS = ("telemetry.csv", "summary.json", "can.asc", "zero.json")


def _probe_writable(folder: Path, what: str, path: Path) -> None:
    """Create and remove a file in ``folder``: the only test every file system honours."""
    try:
        fd, name = tempfile.mkstemp(prefix=".wristctl-probe-", dir=folder)
        os.close(fd)
        os.unlink(name)
    except OSError as exc:
        where = "there" if folder == path else f"in {folder}"
        raise InputError(f"{what} {path}: cannot write {where} ({exc.strerror or exc})") from None


def holds_recording(folder: PathLike) -> bool:
    """True when ``folder`` contains a wristctl recording."""
    d = Path(folder)
    return d.is_dir() and any((d / name).exists() for name in _RECORDING_MARKERS)


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_record_dir(path: PathLike, *, overwrite: bool = False,
                     what: str = "--record") -> Path:
    """Check, before any work, that ``path`` can receive a recording; nothing is changed.

    Parameters
    ----------
    path : str or Path
        The recording folder; it (and its parents) may not exist yet.
    overwrite : bool
        Allow replacing a recording already in the folder (see :func:`claim_record_dir`).
    what : str
        The option's name, for the message.

    Returns
    -------
    Path

    Raises
    ------
    InputError
        ``path`` is a file, lies under a file, cannot be written, or holds a
        recording and ``overwrite`` is False.
    """
    d = Path(path)
    if d.exists() and not d.is_dir():
        raise InputError(f"{what} {d}: is a file, not a folder; name a folder for the recording")
    if holds_recording(d) and not overwrite:
        raise InputError(
            f"{what} {d}: already holds a recording; choose another folder, or add "
            "--overwrite to replace it")
    anchor = _nearest_existing(d)
    if not anchor.is_dir():
        raise InputError(f"{what} {d}: {anchor} is a file, so the folder cannot be created")
    _probe_writable(anchor, what, d)
    return d


LOCK_FILE = ".wristctl-recording.lock"
"""The file in a recording folder whose lock a recording holds while it runs."""


@contextlib.contextmanager
def claim_record_dir(path: PathLike, *, overwrite: bool = False,
                     what: str = "--record") -> Iterator[Path]:
    """Claim the recording folder for this process while the block runs.

    The folder is created, then claimed with an exclusive lock on its
    :data:`LOCK_FILE` (released when the block ends or the process dies), so two
    runs started together into one folder cannot both record there: the second is
    refused.  With the lock held the folder is checked again (a run that finished
    meanwhile left a recording), then an old recording's files are removed
    (``overwrite``), so that nothing of the old run (its PNGs included) stands beside
    the new one.  Call after :func:`check_record_dir` accepted it, and after every
    other check, just before the recording starts.

    A block that raises before anything of a recording was written (a bus that does
    not open, a check that could only run here) leaves nothing behind: the lock file
    and the folders the claim created are removed, so a refused command writes
    nothing.  (A claimant holding the lock on a lock file that has been removed
    meanwhile sees that and claims the new one, so the removal is safe.)

    Raises
    ------
    InputError
        The folder cannot be created, another process records into it, or it holds
        a recording and ``overwrite`` is False.
    """
    d = Path(path)
    created = _missing_folders(d)
    lock = d / LOCK_FILE
    had_lock = lock.exists()
    fd = _lock_folder(d, lock, what)
    recorded = True  # until the block is known to have raised before writing
    try:
        if holds_recording(d) and not overwrite:
            recorded = False
            raise InputError(
                f"{what} {d}: already holds a recording; choose another folder, or add "
                "--overwrite to replace it")
        for name in RECORDING_FILES:
            with contextlib.suppress(FileNotFoundError):
                (d / name).unlink()
        try:
            yield d
        except BaseException:
            recorded = any((d / name).exists() for name in RECORDING_FILES)
            raise
    finally:
        if not recorded:  # refused: leave the folder as it was found
            with contextlib.suppress(OSError):
                if not had_lock:
                    lock.unlink()
                for folder in created:  # deepest first; only while empty
                    folder.rmdir()
        os.close(fd)  # releases the lock


def _missing_folders(d: Path) -> list[Path]:
    """``d`` and those of its parents that do not exist yet, deepest first."""
    out = []
    p = d.absolute()
    while not p.exists() and p != p.parent:
        out.append(p)
        p = p.parent
    return out


def _lock_folder(d: Path, lock: Path, what: str) -> int:
    """Create ``d`` and hold the exclusive lock of its ``lock`` file; the open fd."""
    import fcntl

    while True:
        try:
            d.mkdir(parents=True, exist_ok=True)
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise InputError(
                f"{what} {d}: cannot create the folder ({exc.strerror or exc})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "?"
            os.close(fd)
            raise InputError(f"{what} {d}: another wristctl (process {owner}) is recording "
                             "into this folder; choose another folder") from None
        try:
            same = os.stat(lock).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        # A refused claimant removed this lock file between our open and our lock:
        # the lock is on a file nobody else can find; claim the folder again.
        os.close(fd)
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return fd


def check_output_file(path: PathLike, *, overwrite: bool = False,
                      inputs: Iterable[PathLike] = (), suffixes: Iterable[str] | None = None,
                      what: str = "--out") -> Path:
    """Check that ``path`` can be written as a new output file; nothing is created.

    Parameters
    ----------
    path : str or Path
    overwrite : bool
        Allow replacing an existing file (never one of ``inputs``).
    inputs : iterable of paths
        The command's own input files: an output may never replace one of them.
    suffixes : iterable of str, optional
        The suffixes the writer understands (e.g. ``(".png", ".pdf")``).
    what : str
        The option's name, for the message.

    Returns
    -------
    Path

    Raises
    ------
    InputError
        Naming what is wrong and what is allowed.
    """
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{what} {p}: is a folder; name the file to write")
    if suffixes is not None:
        allowed = tuple(suffixes)
        if p.suffix.lower() not in allowed:
            raise InputError(f"{what} {p}: unknown file type {p.suffix or '(none)'!r}; "
                             f"allowed: {', '.join(allowed)}")
    folder = p.parent
    if not folder.is_dir():
        raise InputError(f"{what} {p}: the folder {folder} does not exist")
    for source in inputs:
        src = Path(source)
        if src.exists() and p.exists() and os.path.samefile(src, p):
            raise InputError(f"{what} {p}: is also an input of this command ({source}); "
                             "write the result to another file")
    if p.exists() and not overwrite:
        raise InputError(f"{what} {p}: exists; choose another name, or add --overwrite")
    _probe_writable(folder, what, p)
    return p


@contextlib.contextmanager
def writing(path: PathLike) -> Iterator[Path]:
    """Turn an OS error while writing ``path`` into an :class:`OutputError` naming it."""
    p = Path(path)
    try:
        yield p
    except OSError as exc:
        raise OutputError(f"could not write {p}: {exc.strerror or exc}") from exc


def read_summary(folder: PathLike) -> dict[str, Any] | None:
    """The recording's ``summary.json``, or None when it has none.

    Raises
    ------
    InputError
        The file is not valid JSON or not an object.
    """
    path = Path(folder) / "summary.json"
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data


def partial_reason(summary: dict[str, Any] | None) -> str | None:
    """Why a recording is partial (interrupted, or ended by a fault), or None if complete.

    Recordings written before ``complete`` existed count as complete.
    """
    if summary is None or summary.get("complete", True):
        return None
    interrupted = summary.get("interrupted")
    if interrupted:
        return f"interrupted by {interrupted.get('signal', 'a stop request')}"
    faults = summary.get("faults") or []
    if faults:
        return f"ended by a fault: {faults[0].get('detail', '?')}"
    return f"did not run to its end (final state {summary.get('final_state', '?')})"
