"""ODrive SDO endpoint tables (the firmware's ``flat_endpoints.json`` layout).

An ODrive publishes its parameters as *endpoints*: a path such as
``axis0.config.watchdog_timeout``, a 16-bit id and a type.  RxSdo (0x04) reads or
writes one by id, TxSdo (0x05) answers a read.  The ids differ between firmware
builds, so a client loads the table of the firmware it talks to.
``config/odrive_endpoints.json`` is the table of the virtual ODrive
(:mod:`wristctl.sim.odrive_axis`) and what :class:`~wristctl.canbus.driver.MotorDriver`
uses by default; its ids start at 0xF001, above any firmware's, so a write by them to
a real drive addresses nothing.  Against a real drive pass the firmware's own
``flat_endpoints.json``.

File layout::

    {"fw_version": "0.6.10",
     "endpoints": {"axis0.config.enable_watchdog": {"id": 1, "type": "bool", "access": "rw"},
                   ...}}

Only the types an 8-byte SDO frame carries (:data:`~wristctl.canbus.odrive.SDO_TYPES`)
are accepted.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from wristctl.canbus.odrive import SDO_TYPES
from wristctl.errors import ConfigError
from wristctl.paths import default_config_file

ENDPOINTS_FILE = "odrive_endpoints.json"


@dataclass(frozen=True)
class Endpoint:
    """One endpoint: its path, id, ``flat_endpoints.json`` type and access."""

    path: str
    id: int
    type: str
    writable: bool


@dataclass(frozen=True)
class EndpointTable:
    """Endpoints by path and by id (build with :func:`load_endpoints`)."""

    source: str
    fw_version: str
    by_path: dict[str, Endpoint]
    by_id: dict[int, Endpoint]

    def __getitem__(self, path: str) -> Endpoint:
        try:
            return self.by_path[path]
        except KeyError:
            raise KeyError(f"{self.source} has no endpoint {path!r}; it has "
                           f"{sorted(self.by_path)}") from None


def load_endpoints(path: str | Path | None = None) -> EndpointTable:
    """Load an endpoint table (the built-in ``config/odrive_endpoints.json`` when None).

    Raises
    ------
    ConfigError
        Naming the file and the endpoint: unreadable JSON, a missing field, an id
        outside uint16 or used twice, a type an SDO frame cannot carry.
    """
    file = default_config_file(ENDPOINTS_FILE) if path is None else Path(path)
    src = str(file)
    try:
        doc = json.loads(Path(file).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError(src, "<file>", f"cannot read an endpoint table: {exc}") from exc
    if not isinstance(doc, dict) or not isinstance(doc.get("endpoints"), dict):
        raise ConfigError(src, "endpoints", "expected a mapping path -> {id, type, access}")
    by_path: dict[str, Endpoint] = {}
    by_id: dict[int, Endpoint] = {}
    for name, item in doc["endpoints"].items():
        key = f"endpoints.{name}"
        if not isinstance(item, dict) or not {"id", "type", "access"} <= set(item):
            raise ConfigError(src, key, "expected {id, type, access}")
        eid, etype, access = item["id"], item["type"], item["access"]
        if isinstance(eid, bool) or not isinstance(eid, int) or not 0 <= eid <= 0xFFFF:
            raise ConfigError(src, f"{key}.id", f"must be a uint16, got {eid!r}")
        if eid in by_id:
            raise ConfigError(src, f"{key}.id", f"id {eid} is also {by_id[eid].path}")
        if etype not in SDO_TYPES:
            raise ConfigError(src, f"{key}.type",
                              f"{etype!r} does not fit an SDO frame; allowed {sorted(SDO_TYPES)}")
        if access not in ("r", "rw"):
            raise ConfigError(src, f"{key}.access", f"must be 'r' or 'rw', got {access!r}")
        ep = Endpoint(name, eid, etype, access == "rw")
        by_path[name] = ep
        by_id[eid] = ep
    return EndpointTable(src, str(doc.get("fw_version", "")), by_path, by_id)
