"""``--plant`` references: files, named presets, and which kind of overlay each one is.

A ``--plant`` value is a path, or the name of a file in the configuration's
``plants/`` folder (``--plant prototype`` is ``config/plants/prototype.yaml``).  A
plant file is one of two kinds, told apart by its top-level keys:

* a **wrist overlay** (``elements:``, ``transmission:`` …): the true mechanism's
  parameters, in ``wrist.yaml``'s schema (e.g. ``plants/perturbed.yaml``);
* a **sim overlay** (only ``rig:``, ``sensors:``, ``mocap:``, ``odrive:``, ``mit:``,
  ``plant:``): the virtual prototype's physics, in ``sim.yaml``'s schema
  (e.g. ``plants/prototype.yaml``).

``--sim FILE`` is always a sim overlay.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from wristctl.config._schema import load_yaml
from wristctl.errors import ConfigError
from wristctl.paths import config_search_dirs
from wristctl.sim.config import SimConfig, load_sim_config

PathLike = str | Path

#: Top-level keys of ``sim.yaml``: a plant file holding only these is a sim overlay.
SIM_KEYS = frozenset({"odrive", "mit", "plant", "mocap", "rig", "sensors"})


def preset_names() -> tuple[str, ...]:
    """The named plant files (``plants/*.yaml`` in the configuration folders)."""
    names: set[str] = set()
    for folder in config_search_dirs():
        names.update(p.stem for p in (folder / "plants").glob("*.yaml"))
    return tuple(sorted(names))


def resolve_plant(ref: PathLike) -> Path:
    """The file a ``--plant`` value names.

    Raises
    ------
    ConfigError
        Neither an existing file nor a preset name.
    """
    path = Path(ref)
    if path.is_file():
        return path
    if path.suffix == "" and len(path.parts) == 1:
        for folder in config_search_dirs():
            candidate = folder / "plants" / f"{path.name}.yaml"
            if candidate.is_file():
                return candidate
    raise ConfigError(str(ref), "--plant",
                      f"no such file, and not a preset name; presets: {list(preset_names())}")


def is_sim_overlay(path: PathLike) -> bool:
    """True if the file's top-level keys are all ``sim.yaml`` keys (see module docstring)."""
    data, _where = load_yaml(path)
    return isinstance(data, dict) and bool(data) and set(data) <= SIM_KEYS


def split_plant(refs: Sequence[PathLike]) -> tuple[tuple[Path, ...], tuple[Path, ...]]:
    """``--plant`` values as (wrist overlays, sim overlays), in the order given."""
    wrist: list[Path] = []
    sim: list[Path] = []
    for ref in refs:
        path = resolve_plant(ref)
        (sim if is_sim_overlay(path) else wrist).append(path)
    return tuple(wrist), tuple(sim)


def virtual_sim_config(sim_overlays: Sequence[PathLike],
                       path: PathLike | None = None) -> SimConfig:
    """``sim.yaml`` (built-in when ``path`` is None) with the overlays applied in order."""
    return load_sim_config(path, tuple(sim_overlays))
