"""Calibration overlays on disk: ``wrist.yaml``-schema YAML that ``--calibration`` loads."""

from __future__ import annotations

import copy
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import yaml

from wristctl.config._schema import load_yaml

PathLike = str | Path


def combine(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    """Two overlays as one: mappings merge by key, ``name``-keyed lists by name.

    Unlike :func:`wristctl.config._schema.merge_overlay` (an overlay onto the full
    configuration), either side may hold keys the other lacks.
    """
    out = copy.deepcopy(base)
    for k, v in update.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = combine(out[k], v)
        elif (isinstance(v, list) and isinstance(out.get(k), list)
              and all(isinstance(i, dict) and "name" in i for i in (*v, *out[k]))):
            items = {i["name"]: i for i in out[k]}
            for item in v:
                if item["name"] in items:
                    items[item["name"]].update(copy.deepcopy(item))
                else:
                    out[k].append(copy.deepcopy(item))
        else:
            out[k] = copy.deepcopy(v)
    return out


def read_overlays(paths: Sequence[PathLike]) -> dict[str, Any]:
    """The given calibration overlays, combined in order (an empty dict for none)."""
    out: dict[str, Any] = {}
    for p in paths:
        data, _ = load_yaml(p)
        out = combine(out, data or {})
    return out


def write_overlay(path: PathLike, overlay: dict[str, Any], header: Iterable[str]) -> Path:
    """Write an overlay with ``# `` comment lines on top; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = "".join(f"# {line}\n" if line else "#\n" for line in header)
    text += yaml.safe_dump(overlay, sort_keys=False, default_flow_style=None)
    path.write_text(text, encoding="utf-8")
    return path
