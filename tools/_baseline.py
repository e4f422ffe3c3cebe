"""Another commit of this repository checked out beside the tree, for the benchmarks.

Every benchmark that compares with a baseline does it one way: the revision is
checked out into a temporary ``git worktree`` (:func:`checkout`) and the *same*
measurement code runs against its ``src/`` in a subprocess (:func:`tree_env`), so
both columns come from one run on one machine.  The worktree is removed afterwards.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

#: The repository the tools belong to.
ROOT = Path(__file__).resolve().parent.parent


def short_commit(rev: str) -> str:
    """The abbreviated commit ``rev`` names in this repository.

    Raises
    ------
    ValueError
        ``rev`` names no commit here.
    """
    out = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "--verify",
                          f"{rev}^{{commit}}"], capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise ValueError(f"--baseline {rev!r} names no commit of {ROOT} "
                         f"(git: {out.stderr.strip()})")
    return out.stdout.strip()


@contextlib.contextmanager
def checkout(rev: str) -> Iterator[Path]:
    """``rev`` checked out in a temporary worktree (removed afterwards); its folder."""
    commit = short_commit(rev)
    folder = Path(tempfile.mkdtemp(prefix="wristctl-baseline-"))
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(folder),
                    commit], check=True, capture_output=True)
    try:
        yield folder
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(folder)],
                       check=False, capture_output=True)


def tree_env(tree: Path, **extra: str) -> dict[str, str]:
    """This process's environment with ``PYTHONPATH=<tree>/src`` (and ``extra``), so a
    subprocess imports that tree's wristctl and finds that tree's ``config/``, and
    writes bytecode as an installed package has it."""
    # PYTHONDONTWRITEBYTECODE is dropped: an installed wristctl has its bytecode (pip
    # compiles it at install); with the variable set, every module changed since the
    # last bytecode was written compiles from source at every start, a cost no user
    # pays (a tree's first run writes it).
    env = {k: v for k, v in os.environ.items()
           if k not in ("WRISTCTL_CONFIG_DIR", "PYTHONDONTWRITEBYTECODE")}
    env["PYTHONPATH"] = str(tree / "src")
    env.update(extra)
    return env
