"""Small, strict helpers for reading YAML configuration into typed values.

Every reader takes a :class:`Where` (file plus dotted key path) so that a bad value
raises :class:`~wristctl.errors.ConfigError` naming the file, the key and what is
allowed.  Unknown and missing keys are errors; YAML duplicate keys are errors too
(PyYAML would otherwise keep the last one silently).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from wristctl.errors import ConfigError


@dataclass(frozen=True)
class Where:
    """A location in a configuration document: the source file and a key path."""

    source: str
    path: str = ""

    def key(self, name: str | int) -> Where:
        """Return the location of child ``name`` (a mapping key or list index)."""
        if isinstance(name, int):
            return Where(self.source, f"{self.path}[{name}]")
        return Where(self.source, f"{self.path}.{name}" if self.path else name)

    def error(self, problem: str) -> ConfigError:
        """Build (not raise) the :class:`ConfigError` for this location."""
        return ConfigError(self.source, self.path or "<document>", problem)


# libyaml's parser where PyYAML was built with it (its wheels are): the same safe
# constructor and resolver as SafeLoader, so the same values, parsed 10-13x faster
# (every command reads four to six files before it does anything).
_SafeBase = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _StrictLoader(_SafeBase):  # type: ignore[misc, valid-type]
    """The safe loader (libyaml's where available) that rejects duplicate mapping keys."""


def _construct_mapping(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    loader.flatten_mapping(node)
    out: dict = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in out:
            mark = key_node.start_mark
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r} (line {mark.line + 1})", mark
            )
        out[key] = loader.construct_object(value_node, deep=deep)
    return out


_StrictLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping
)


def load_yaml(path: str | Path) -> tuple[Any, Where]:
    """Read a YAML file strictly.

    Parameters
    ----------
    path : str or Path
        File to read.

    Returns
    -------
    data : object
        The parsed document.
    where : Where
        The document root, for error messages.

    Raises
    ------
    ConfigError
        The file is missing, unreadable, not UTF-8, not YAML, or has duplicate keys.
    """
    p = Path(path)
    where = Where(str(p))
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise where.error(f"cannot read file ({exc.strerror or exc})") from exc
    except UnicodeDecodeError as exc:
        line = p.read_bytes()[: exc.start].count(b"\n") + 1
        raise where.error(
            f"not UTF-8 text: byte 0x{exc.object[exc.start]:02x} on line {line} "
            "(YAML files must be saved as UTF-8)"
        ) from exc
    return parse_yaml(text, where), where


def parse_yaml(text: str, where: Where) -> Any:
    """Parse YAML ``text`` strictly; errors name ``where.source``."""
    try:
        return yaml.load(text, Loader=_StrictLoader)  # a (C)SafeLoader subclass
    except yaml.YAMLError as exc:
        detail = str(exc).replace("\n", " ")
        raise where.error(f"invalid YAML: {detail}") from exc


def as_mapping(
    value: Any,
    where: Where,
    required: Iterable[str] = (),
    optional: Iterable[str] = (),
    *,
    open_keys: bool = False,
) -> Mapping[str, Any]:
    """Check that ``value`` is a mapping with exactly the allowed keys.

    Parameters
    ----------
    value : object
        The parsed YAML value.
    where : Where
        Its location.
    required, optional : iterable of str
        Keys that must / may appear.
    open_keys : bool
        If True any key is allowed (for name → item mappings).
    """
    if not isinstance(value, Mapping):
        raise where.error(f"expected a mapping, got {_type_name(value)}")
    required = tuple(required)
    allowed = set(required) | set(optional)
    for k in value:
        if not isinstance(k, str):
            raise where.error(f"keys must be strings, got {k!r}")
        if not open_keys and k not in allowed:
            raise where.key(k).error(f"unknown key; allowed keys are {sorted(allowed)}")
    missing = [k for k in required if k not in value]
    if missing:
        raise where.error(f"missing required key(s) {missing}")
    return value


def _rule(positive: bool, nonnegative: bool, low: float | None, high: float | None) -> str:
    """The allowed range in words: ``"> 0 and <= 60"``."""
    parts = []
    if positive and not (low is not None and low > 0):
        parts.append("> 0")
    elif nonnegative and not (low is not None and low >= 0):
        parts.append(">= 0")
    if low is not None:
        parts.append(f">= {low:g}")
    if high is not None:
        parts.append(f"<= {high:g}")
    return " and ".join(parts)


RANGES_DOC = "docs/configuration.md lists every key's range"


def as_float(
    value: Any,
    where: Where,
    *,
    positive: bool = False,
    nonnegative: bool = False,
    low: float | None = None,
    high: float | None = None,
    plausible: tuple[float, float] | None = None,
) -> float:
    """Read a finite real number, optionally bounded (bounds inclusive).

    Parameters
    ----------
    value : object
    where : Where
    positive, nonnegative : bool
    low, high : float, optional
        Hard bounds: outside them is a :class:`ConfigError` naming the key and the
        allowed range.
    plausible : (float, float), optional
        A softer range inside the hard one: a value outside it is read but a
        :class:`ImplausibleValue` warning names the key (e.g. 10 mm written as 10 m
        fails the hard bound; 0.2 m passes it with a warning).
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise where.error(f"expected a number, got {_type_name(value)} {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise where.error(f"expected a finite number, got {x}")
    violated = None
    if positive and not x > 0.0:
        violated = "> 0"
    elif nonnegative and x < 0.0:
        violated = ">= 0"
    elif low is not None and x < low:
        violated = f">= {low}"
    elif high is not None and x > high:
        violated = f"<= {high}"
    if violated is not None:
        rule = _rule(positive, nonnegative, low, high)
        extra = f" (allowed: {rule}; {RANGES_DOC})" if rule != violated else ""
        raise where.error(f"must be {violated}, got {x}{extra}")
    if plausible is not None and not plausible[0] <= x <= plausible[1]:
        warnings.warn(ImplausibleValue(
            f"{where.source}: {where.path}: {x:g} is unusual (a plausible value lies in "
            f"[{plausible[0]:g}, {plausible[1]:g}]); check the unit"), stacklevel=2)
    return x


def as_int(value: Any, where: Where, *, low: int | None = None, high: int | None = None) -> int:
    """Read an integer, optionally bounded (bounds inclusive)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise where.error(f"expected an integer, got {_type_name(value)} {value!r}")
    rule = _rule(False, False, low, high)
    if low is not None and value < low:
        extra = f" (allowed: {rule}; {RANGES_DOC})" if high is not None else ""
        raise where.error(f"must be >= {low}, got {value}{extra}")
    if high is not None and value > high:
        extra = f" (allowed: {rule}; {RANGES_DOC})" if low is not None else ""
        raise where.error(f"must be <= {high}, got {value}{extra}")
    return int(value)


class ImplausibleValue(UserWarning):
    """A configuration value inside its hard bounds but outside its plausible range.

    The command line prints it as one ``warning:`` line on stderr.
    """


def as_bool(value: Any, where: Where) -> bool:
    """Read a boolean (YAML ``true``/``false`` only)."""
    if not isinstance(value, bool):
        raise where.error(f"expected true or false, got {_type_name(value)} {value!r}")
    return value


def as_str(value: Any, where: Where, *, choices: Iterable[str] | None = None) -> str:
    """Read a non-empty string, optionally one of ``choices``."""
    if not isinstance(value, str) or not value:
        raise where.error(f"expected a non-empty string, got {_type_name(value)} {value!r}")
    if choices is not None:
        choices = tuple(choices)
        if value not in choices:
            raise where.error(f"{value!r} is not allowed; choose one of {list(choices)}")
    return value


def as_vector(value: Any, where: Where, n: int) -> tuple[float, ...]:
    """Read a list of exactly ``n`` finite numbers."""
    if not isinstance(value, (list, tuple)):
        raise where.error(f"expected a list of {n} numbers, got {_type_name(value)}")
    if len(value) != n:
        raise where.error(f"expected {n} numbers, got {len(value)}")
    return tuple(as_float(v, where.key(i)) for i, v in enumerate(value))


def as_list(value: Any, where: Where, *, min_items: int = 0) -> list:
    """Read a list with at least ``min_items`` entries."""
    if not isinstance(value, list):
        raise where.error(f"expected a list, got {_type_name(value)}")
    if len(value) < min_items:
        raise where.error(f"expected at least {min_items} item(s), got {len(value)}")
    return value


def merge_overlay(base: Any, overlay: Any, where: Where) -> Any:
    """Apply a configuration overlay to a parsed base document.

    Mappings merge key by key (recursively); a list of mappings that all carry a
    ``name`` merges item by item by name (an overlay may change one element without
    repeating the others); anything else is replaced.  An overlay may not introduce
    a name the base does not have, so a typo cannot silently add an element.

    Parameters
    ----------
    base : object
        Parsed base document (not modified).
    overlay : object
        Parsed overlay in the same schema.
    where : Where
        Location of ``overlay`` for error messages.
    """
    if isinstance(base, Mapping) and isinstance(overlay, Mapping):
        out = dict(base)
        for k, v in overlay.items():
            if k not in base:
                raise where.key(k).error(
                    f"overlay key not present in the base configuration; known keys: "
                    f"{sorted(map(str, base))}"
                )
            out[k] = merge_overlay(base[k], v, where.key(k))
        return out
    if _is_named_list(base) and isinstance(overlay, list):
        by_name = {item["name"]: i for i, item in enumerate(base)}
        out_list = list(base)
        for j, item in enumerate(overlay):
            w = where.key(j)
            if not isinstance(item, Mapping) or "name" not in item:
                raise w.error("overlay list items must be mappings with a 'name'")
            if item["name"] not in by_name:
                raise w.key("name").error(
                    f"{item['name']!r} is not in the base configuration; known: {sorted(by_name)}"
                )
            i = by_name[item["name"]]
            out_list[i] = merge_overlay(base[i], item, w)
        return out_list
    return overlay


def _is_named_list(value: Any) -> bool:
    return (
        isinstance(value, list)
        and bool(value)
        and all(isinstance(i, Mapping) and "name" in i for i in value)
    )


def _type_name(value: Any) -> str:
    if value is None:
        return "nothing (null)"
    return type(value).__name__
