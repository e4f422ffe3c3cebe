"""Answers kept on disk between runs, keyed by everything they depend on.

A scene's run repeats work the previous run of the same scene did: the limit-tilt
searches of its limit waypoints (:func:`wristctl.scenes.limit_finder`) and the exact
inverse solutions along its planned path (:meth:`wristctl.kinematics.path.PathInverse.prime`).
Each answer is one JSON file ``<prefix>-<key>.json`` in :func:`cache_dir`, whose key is
the SHA-256 of a document naming what the answer depends on (the configuration
content, the query, the settings and :func:`solver_source_digest`), so a changed
model, query or solver never reads an old answer.  Computed floats enter a key as
whole multiples of a fine quantum (:func:`quantized`), so another CPU's last bits give
the same key.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import tempfile
from collections.abc import Callable, Iterable
from functools import cache
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


def cache_dir() -> Path:
    """``$WRISTCTL_CACHE_DIR`` if set, else ``~/.cache/wristctl``."""
    env = os.environ.get("WRISTCTL_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "wristctl"


def quantized(values: Iterable[float], quantum: float) -> list[int]:
    """``values`` as whole multiples of ``quantum`` (a key's form of computed floats)."""
    return [round(float(v) / quantum) for v in values]


@cache
def solver_source_digest() -> str:
    """SHA-256 of the statics and kinematics sources (what a cached answer came from).

    Computed once per process: the sources of a running process do not change.
    """
    import wristctl.kinematics
    import wristctl.statics

    h = hashlib.sha256()
    for package in (wristctl.statics, wristctl.kinematics):
        for path in sorted(Path(package.__file__).parent.glob("*.py")):
            h.update(path.name.encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def cached_json(folder: Path, prefix: str, doc: dict[str, Any], compute: Callable[[], T],
                encode: Callable[[T], Any], decode: Callable[[Any], T],
                what: str) -> tuple[T, bool]:
    """``compute()``, kept in ``folder/<prefix>-<sha256 of doc>.json``.

    Parameters
    ----------
    folder : Path
        The cache folder (made when missing).
    prefix : str
        The entry's kind, the start of its file name.
    doc : dict
        Everything the answer depends on (JSON-serialisable; other values by ``repr``).
    compute : callable
        Makes the answer when no readable entry exists.
    encode, decode : callable
        Answer → JSON value and back; ``decode`` raises ``ValueError``, ``KeyError``,
        ``TypeError`` or ``IndexError`` on a value it cannot read.
    what : str
        The answer in words, for the message when the folder cannot be written.

    Returns
    -------
    answer, from_disk : (T, bool)
        An unreadable entry is computed again and replaced; a folder that cannot be
        written keeps the answer for this process only, and says so on stderr (once
        per folder).
    """
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), default=repr)
    key = hashlib.sha256(text.encode()).hexdigest()
    path = folder / f"{prefix}-{key[:24]}.json"
    try:
        entry = json.loads(path.read_text(encoding="utf-8"))
        if entry.get("key") == key:
            return decode(entry["value"]), True
    except (OSError, ValueError, KeyError, TypeError, IndexError, AttributeError):
        pass  # missing or unreadable: compute it (and replace the entry)
    value = compute()
    write_entry(folder, path.name, {"key": key, "value": encode(value)}, what,
                "this run's answers are computed again next time")
    return value, False


def write_entry(folder: Path, name: str, value: Any, what: str, consequence: str) -> bool:
    """Write ``value`` as JSON to ``folder/name`` at once (a temporary file renamed over
    it, so a reader never sees half of it); False when the folder cannot be written,
    which is said on stderr once per folder (``what`` cannot be cached there, and the
    ``consequence``).
    """
    tmp = None
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{name}-", dir=folder)
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(value, fh)
        os.replace(tmp, folder / name)
        return True
    except OSError as exc:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
        if folder not in _UNWRITABLE:  # said once per folder: a run caches several
            _UNWRITABLE.add(folder)
            sys.stderr.write(f"wristctl: cannot cache {what} in {folder} "
                             f"({exc.strerror or exc}); {consequence} (set "
                             "WRISTCTL_CACHE_DIR to a writable folder)\n")
        return False


#: Cache folders this process could not write (each is reported once).
_UNWRITABLE: set[Path] = set()
