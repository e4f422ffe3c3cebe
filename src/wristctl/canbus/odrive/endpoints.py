"""ODrive SDO endpoint tables (the firmware's ``flat_endpoints.json`` layout).

An ODrive publishes its parameters and functions as *endpoints*: a path such as
``axis0.config.watchdog_timeout``, a 16-bit id and a type.  RxSdo (0x04) reads or
writes one by id (a function is called by writing its arguments), TxSdo (0x05)
answers a read or a call with return values.  The ids differ between firmware
builds, so a client loads the table of the firmware it talks to and checks, with
Get_Version, that the drive runs that firmware (ODrive's ``can_param_access.py``
example does the same).

``config/odrive_endpoints.json`` is the table of the virtual ODrive
(:mod:`wristctl.sim.odrive`): its ids start at 0xF001, above any firmware's,
so that a write by them to a real drive addresses nothing, and it says so with
``"virtual_drive": true``.  Against a real drive pass the ``flat_endpoints.json``
ODrive publishes with each firmware release (``--endpoints FILE``, or the same file
name in ``--config-dir``).

File layout::

    {"fw_version": "0.6.10", "hw_version": "0.0.0",
     "endpoints": {
        "axis0.config.enable_watchdog": {"id": 1, "type": "bool", "access": "rw"},
        "get_adc_voltage": {"id": 9, "type": "function",
                            "inputs": [{"name": "gpio", "type": "uint32"}],
                            "outputs": [{"name": "voltage", "type": "float"}]},
        ...}}

Every entry needs an id (uint16, unique) and a type.  Entries wristctl never
touches may have any type the firmware uses; the ones it needs
(:data:`REQUIRED_ENDPOINTS`) must have the type given there and be writable, and
the whole table is refused otherwise (naming the file and the key).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wristctl.canbus.odrive.sdo import SDO_TYPES
from wristctl.errors import ConfigError
from wristctl.paths import default_config_dir, default_config_file

ENDPOINTS_FILE = "odrive_endpoints.json"

REQUIRED_ENDPOINTS: dict[str, str] = {
    "axis0.config.watchdog_timeout": "float",
    "axis0.config.enable_watchdog": "bool",
}
"""The endpoints the enable sequence writes and reads back, with their type."""

FUNCTION = "function"
_VERSION = re.compile(r"^(\d+)\.(\d+)\.(\d+)(-.*)?$")
_ACCESS = ("r", "w", "rw")


@dataclass(frozen=True)
class Argument:
    """One input or output of a function endpoint: its name and value type."""

    name: str
    type: str


@dataclass(frozen=True)
class Endpoint:
    """One endpoint: its path, id, ``flat_endpoints.json`` type and access.

    Attributes
    ----------
    path : str
    id : int
        0..0xFFFF.
    type : str
        A value type (``float``, ``uint32`` …), ``function``, or any other type the
        firmware lists (kept, never read or written).
    writable : bool
        Access ``w`` or ``rw`` (functions: True, a call is a write).
    inputs, outputs : tuple of Argument
        A function's arguments and return values (empty for properties).
    """

    path: str
    id: int
    type: str
    writable: bool
    inputs: tuple[Argument, ...] = ()
    outputs: tuple[Argument, ...] = ()

    @property
    def is_function(self) -> bool:
        """True for a function endpoint (called by an RxSdo write of its arguments)."""
        return self.type == FUNCTION

    @property
    def sdo_value(self) -> bool:
        """True for a property whose value fits one SDO frame (4 bytes)."""
        return self.type in SDO_TYPES


@dataclass(frozen=True)
class EndpointTable:
    """Endpoints by path and by id (build with :func:`load_endpoints`).

    Attributes
    ----------
    source : str
        The file it was read from.
    fw_version : str
        Firmware the table belongs to, ``"0.6.10"`` (a ``-suffix`` is allowed).
    hw_version : str or None
        Board the table belongs to, ``"3.6.56"``; None when the table names none.
    virtual_drive : bool
        The table of wristctl's virtual ODrive (its ids address nothing on a real
        drive).
    """

    source: str
    fw_version: str
    by_path: dict[str, Endpoint]
    by_id: dict[int, Endpoint]
    hw_version: str | None = None
    virtual_drive: bool = False

    def __getitem__(self, path: str) -> Endpoint:
        try:
            return self.by_path[path]
        except KeyError:
            raise KeyError(f"{self.source} has no endpoint {path!r}; it has "
                           f"{sorted(self.by_path)}") from None

    @property
    def fw_tuple(self) -> tuple[int, int, int]:
        """``fw_version`` as (major, minor, revision)."""
        return version_tuple(self.fw_version)

    @property
    def hw_tuple(self) -> tuple[int, int, int] | None:
        """``hw_version`` as (product line, version, variant), or None."""
        return None if self.hw_version is None else version_tuple(self.hw_version)


def version_tuple(text: str) -> tuple[int, int, int]:
    """``"0.6.10"`` (or ``"0.6.10-1"``) as ``(0, 6, 10)``.

    Raises
    ------
    ValueError
        Not three dot-separated integers.
    """
    m = _VERSION.match(text)
    if m is None:
        raise ValueError(f"expected a version 'a.b.c' (e.g. '0.6.10'), got {text!r}")
    return int(m.group(1)), int(m.group(2)), int(m.group(3))


def version_text(version: tuple[int, int, int]) -> str:
    """``(0, 6, 10)`` as ``"0.6.10"``."""
    return ".".join(str(v) for v in version)


def _version_field(src: str, doc: dict[str, Any], key: str, required: bool) -> str | None:
    value = doc.get(key)
    if value is None and not required:
        return None
    if not isinstance(value, str):
        raise ConfigError(src, key, f"must be a version string like '0.6.10', got {value!r}")
    try:
        version_tuple(value)
    except ValueError as exc:
        raise ConfigError(src, key, str(exc)) from None
    return value


def _arguments(src: str, key: str, value: Any) -> tuple[Argument, ...]:
    if value is None:
        return ()
    if not isinstance(value, list):
        raise ConfigError(src, key, f"expected a list of {{name, type}}, got {value!r}")
    out = []
    for i, arg in enumerate(value):
        if not isinstance(arg, dict) or not isinstance(arg.get("type"), str):
            raise ConfigError(src, f"{key}[{i}]", f"expected {{name, type}}, got {arg!r}")
        out.append(Argument(str(arg.get("name", f"arg{i}")), arg["type"]))
    return tuple(out)


def parse_endpoints(doc: Any, source: str) -> EndpointTable:
    """Build an :class:`EndpointTable` from a decoded ``flat_endpoints.json`` document.

    Raises
    ------
    ConfigError
        Naming ``source`` and the key: no ``endpoints`` mapping, a missing or
        malformed ``fw_version`` / ``hw_version``, an entry without a uint16 ``id``
        or a ``type``, an id used twice, an unknown access, or a required endpoint
        (:data:`REQUIRED_ENDPOINTS`) missing, of another type or read-only.
    """
    src = source
    if not isinstance(doc, dict) or not isinstance(doc.get("endpoints"), dict):
        raise ConfigError(src, "endpoints", "expected a mapping path -> {id, type, access}")
    fw = _version_field(src, doc, "fw_version", required=True)
    assert fw is not None
    hw = _version_field(src, doc, "hw_version", required=False)
    virtual = doc.get("virtual_drive", False)
    if not isinstance(virtual, bool):
        raise ConfigError(src, "virtual_drive", f"must be true or false, got {virtual!r}")
    by_path: dict[str, Endpoint] = {}
    by_id: dict[int, Endpoint] = {}
    for name, item in doc["endpoints"].items():
        key = f"endpoints.{name}"
        if not isinstance(item, dict) or "id" not in item or "type" not in item:
            raise ConfigError(src, key, f"expected {{id, type, access}}, got {item!r}")
        eid, etype = item["id"], item["type"]
        if isinstance(eid, bool) or not isinstance(eid, int) or not 0 <= eid <= 0xFFFF:
            raise ConfigError(src, f"{key}.id", f"must be a uint16, got {eid!r}")
        if eid in by_id:
            raise ConfigError(src, f"{key}.id", f"id {eid} is also {by_id[eid].path}")
        if not isinstance(etype, str):
            raise ConfigError(src, f"{key}.type", f"must be a type name, got {etype!r}")
        if etype == FUNCTION:
            ep = Endpoint(name, eid, etype, True, _arguments(src, f"{key}.inputs",
                                                             item.get("inputs")),
                          _arguments(src, f"{key}.outputs", item.get("outputs")))
        else:
            access = item.get("access", "r")
            if access not in _ACCESS:
                raise ConfigError(src, f"{key}.access",
                                  f"must be one of {list(_ACCESS)}, got {access!r}")
            ep = Endpoint(name, eid, etype, "w" in access)
        by_path[name] = ep
        by_id[eid] = ep
    for name, etype in REQUIRED_ENDPOINTS.items():
        key = f"endpoints.{name}"
        ep = by_path.get(name)
        if ep is None:
            raise ConfigError(src, key, "missing: the enable sequence writes and reads back "
                                        "this endpoint (is this a flat_endpoints.json?)")
        if ep.type != etype:
            raise ConfigError(src, f"{key}.type", f"must be {etype!r}, got {ep.type!r}")
        if not ep.writable:
            raise ConfigError(src, f"{key}.access", "must be 'rw': the enable sequence writes it")
    return EndpointTable(src, fw, by_path, by_id, hw, virtual)


def load_endpoints(path: str | Path | None = None) -> EndpointTable:
    """Load an endpoint table (``odrive_endpoints.json`` in use when None: the one in
    the configuration folder, else the built-in table of the virtual ODrive).

    Raises
    ------
    ConfigError
        Naming the file and the key: unreadable or invalid JSON, and everything
        :func:`parse_endpoints` refuses.
    """
    file = default_config_file(ENDPOINTS_FILE) if path is None else Path(path)
    src = str(file)
    try:
        text = Path(file).read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(src, "<file>", f"cannot read an endpoint table: "
                                         f"{exc.strerror or exc}") from exc
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(src, "<file>", f"not valid JSON (line {exc.lineno}, column "
                                         f"{exc.colno}: {exc.msg})") from exc
    return parse_endpoints(doc, src)


def virtual_endpoints() -> EndpointTable:
    """The built-in table of the virtual ODrive (never a configuration folder's copy:
    the virtual drives run the virtual firmware whatever the rig's table is)."""
    return load_endpoints(default_config_dir() / ENDPOINTS_FILE)
