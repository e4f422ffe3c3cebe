"""Where the configuration files live.

The repository's ``config/`` folder is the one source of the default data.  A wheel
carries a copy as ``wristctl/_config`` (see ``pyproject.toml``); an editable or
source-tree run reads the repository folder directly.

A user's own configuration folder (``--config-dir DIR`` on every command, or the
``WRISTCTL_CONFIG_DIR`` environment variable) comes first: each file found there
(``wrist.yaml``, ``motors.yaml``, ``controller.yaml``, ``sim.yaml``,
``calibration.yaml``, ``mit_models.yaml``, ``odrive_endpoints.json`` — the drives'
firmware endpoint table — and scenes in ``scenes/``) replaces the
built-in one, and the files it does not hold stay built-in.  ``wristctl config
init DIR`` copies the defaults there to edit.
"""

from __future__ import annotations

import os
from pathlib import Path

from wristctl.errors import InputError

_PACKAGE_DIR = Path(__file__).resolve().parent

#: The environment variable naming the user's configuration folder.
CONFIG_DIR_ENV = "WRISTCTL_CONFIG_DIR"

#: The configuration files wristctl reads, in the order ``wristctl config`` lists them.
CONFIG_FILES = ("wrist.yaml", "motors.yaml", "mit_models.yaml", "controller.yaml", "sim.yaml",
                "calibration.yaml", "odrive_endpoints.json")


def default_config_dir() -> Path:
    """Return the folder holding the built-in ``wrist.yaml``, ``motors.yaml`` and scenes."""
    installed = _PACKAGE_DIR / "_config"
    if (installed / "wrist.yaml").is_file():
        return installed
    source_tree = _PACKAGE_DIR.parent.parent / "config"
    if (source_tree / "wrist.yaml").is_file():
        return source_tree
    raise FileNotFoundError(
        f"wristctl's built-in configuration is missing: looked in {installed} and {source_tree}"
    )


def user_config_dir() -> Path | None:
    """The user's configuration folder (``$WRISTCTL_CONFIG_DIR``), or None.

    Raises
    ------
    InputError
        The variable names something that is not a folder: wristctl never falls
        back to the built-in files without a word.
    """
    value = os.environ.get(CONFIG_DIR_ENV)
    if not value:
        return None
    folder = Path(value)
    if not folder.is_dir():
        what = "is not a folder" if os.path.lexists(folder) else "no such folder"
        raise InputError(f"{CONFIG_DIR_ENV}={value}: {what} (create one with `wristctl config "
                         f"init {value}`, or unset {CONFIG_DIR_ENV})")
    return folder


def user_file(folder: Path, name: str) -> Path | None:
    """``folder / name`` when it is a file, None when nothing is there.

    Raises
    ------
    InputError
        Something is there that is not a readable file (a folder, a broken link, a
        link loop): it was meant to be used, so it is not silently passed over.
    """
    path = folder / name
    if path.is_file():
        return path
    if not os.path.lexists(path):
        return None
    if path.is_dir():
        kind = "a folder"
    else:
        try:
            path.stat()
            kind = "not a regular file"
        except OSError as exc:
            kind = f"a link that cannot be followed ({exc.strerror or exc})"
    raise InputError(f"{path}: is {kind}, not a configuration file; fix or remove it")


def config_search_dirs() -> tuple[Path, ...]:
    """The folders searched for a configuration file, first match wins."""
    user = user_config_dir()
    builtin = default_config_dir()
    return (builtin,) if user is None else (user, builtin)


def default_config_file(name: str) -> Path:
    """Return the path of configuration file ``name`` (e.g. ``"motors.yaml"``) in use."""
    for folder in config_search_dirs():
        found = user_file(folder, name)
        if found is not None:
            return found
    return default_config_dir() / name


def config_files_in_use() -> dict[str, Path]:
    """Each configuration file and the path it is read from."""
    return {name: default_config_file(name) for name in CONFIG_FILES}


def scene_dirs() -> tuple[Path, ...]:
    """The folders whose ``*.yaml`` files are scenes that can be named, first match wins."""
    return tuple(d / "scenes" for d in config_search_dirs())
