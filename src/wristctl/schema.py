"""The contracts of a recording: JSON Schemas (draft 2020-12) of ``summary.json`` and of
a ``telemetry.csv`` row, shipped in the package (``wristctl/schemas/``).

``summary.json`` carries ``schema_version`` (:data:`SUMMARY_SCHEMA_VERSION`); a change
of any key's meaning or unit increments it.  ``wristctl schema summary`` and
``wristctl schema telemetry`` print the schemas.  Validating needs the third-party
``jsonschema`` package (the ``test`` extra): :func:`validate_summary`.
"""

from __future__ import annotations

import json
from functools import cache
from importlib import resources
from typing import Any

SUMMARY_SCHEMA_VERSION = 1
"""``schema_version`` of the ``summary.json`` this wristctl writes."""

SCHEMAS = ("summary", "telemetry")
"""The schemas :func:`load_schema` knows."""


@cache
def _text(name: str) -> str:
    return resources.files("wristctl").joinpath("schemas", f"{name}.schema.json").read_text(
        encoding="utf-8")


def load_schema(name: str) -> dict[str, Any]:
    """The JSON Schema ``name`` (one of :data:`SCHEMAS`), as a fresh dict.

    Raises
    ------
    ValueError
        An unknown name (the message lists the known ones).
    """
    if name not in SCHEMAS:
        raise ValueError(f"no schema {name!r}; known: {', '.join(SCHEMAS)}")
    return json.loads(_text(name))


def schema_text(name: str) -> str:
    """The schema file ``name`` as shipped (what ``wristctl schema NAME`` prints)."""
    load_schema(name)  # the name check
    return _text(name)


def validate_summary(summary: dict[str, Any]) -> None:
    """Validate a ``summary.json`` document against the summary schema.

    Raises
    ------
    jsonschema.ValidationError
        The first violation, with the path of the offending key.
    ImportError
        ``jsonschema`` is not installed (``pip install wristctl[test]``).
    """
    import jsonschema

    schema = load_schema("summary")
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.Draft202012Validator(
        schema, format_checker=jsonschema.Draft202012Validator.FORMAT_CHECKER).validate(summary)
