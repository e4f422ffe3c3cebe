"""Endpoint access over CAN: RxSdo (0x04) reads and writes, TxSdo (0x05) answers.

An SDO frame carries an opcode (or, in a TxSdo, a status), a 16-bit endpoint id of
the firmware's ``flat_endpoints.json`` (:mod:`.endpoints`) and 4 value bytes
(:func:`pack_sdo_value`).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

import can

from wristctl.canbus.odrive.layout import (
    Command,
    checked_node,
    command_frame,
    enum_or_int,
    float32,
)


class SdoOpcode(IntEnum):
    """Opcode of RxSdo (0x04)."""

    READ = 0
    WRITE = 1


class SdoStatus(IntEnum):
    """What the virtual drive puts in TxSdo's Reserved0 byte.

    The firmware leaves the byte 0 and does not answer an access it cannot serve;
    the virtual drive answers it with one of these codes (Value 0) so that a client
    sees at once why instead of timing out.
    """

    OK = 0
    UNKNOWN_ENDPOINT = 1
    READ_ONLY = 2
    BAD_VALUE = 3


SDO_TYPES: dict[str, str] = {
    "bool": "<?", "uint8": "<B", "int8": "<b", "uint16": "<H", "int16": "<h",
    "uint32": "<I", "int32": "<i", "float": "<f",
}
"""``struct`` format of each endpoint type an SDO value can carry (≤ 4 bytes)."""


def pack_sdo_value(value: bool | int | float, type_name: str) -> bytes:
    """The 4 value bytes of an SDO frame for a value of ``flat_endpoints.json`` type
    ``type_name`` (zero-padded).

    Raises
    ------
    ValueError
        An unknown type (the message lists the known ones) or a value that does not
        fit it.
    """
    fmt = _sdo_format(type_name)
    if type_name == "float":
        value = float32("value", float(value))
    try:
        raw = struct.pack(fmt, value)
    except struct.error as exc:
        raise ValueError(f"value {value!r} does not fit SDO type {type_name}: {exc}") from None
    return (raw + bytes(4))[:4]


def unpack_sdo_value(data: bytes, type_name: str) -> bool | int | float:
    """Read a value of ``type_name`` from the 4 value bytes of an SDO frame."""
    return struct.unpack_from(_sdo_format(type_name), bytes(data))[0]


def _sdo_format(type_name: str) -> str:
    fmt = SDO_TYPES.get(type_name)
    if fmt is None:
        raise ValueError(f"SDO type {type_name!r} is not carried in 4 bytes; "
                         f"known: {sorted(SDO_TYPES)}")
    return fmt


def _sdo(node_id: int, cmd: Command, first: int, endpoint_id: int, third: int,
         value: bytes) -> can.Message:
    if isinstance(endpoint_id, bool) or not isinstance(endpoint_id, int) \
            or not 0 <= endpoint_id <= 0xFFFF:
        raise ValueError(f"endpoint_id must be a uint16, got {endpoint_id!r}")
    if len(value) != 4:
        raise ValueError(f"an SDO value is 4 bytes, got {len(value)}")
    payload = struct.pack("<BHB", first, endpoint_id, third) + bytes(value)
    return command_frame(node_id, cmd, payload)


def encode_rx_sdo(node_id: int, opcode: SdoOpcode | int, endpoint_id: int,
                  value: bytes = bytes(4)) -> can.Message:
    """RxSdo (0x04): read (``value`` ignored) or write endpoint ``endpoint_id``.

    ``value`` is 4 bytes from :func:`pack_sdo_value`.
    """
    return _sdo(node_id, Command.RX_SDO, SdoOpcode(opcode), endpoint_id, 0, value)


def encode_tx_sdo(node_id: int, endpoint_id: int, value: bytes,
                  status: SdoStatus | int = SdoStatus.OK) -> can.Message:
    """TxSdo (0x05): a drive's answer to an SDO read (``status`` in Reserved0)."""
    return _sdo(node_id, Command.TX_SDO, SdoStatus(status), endpoint_id, 0, value)


@dataclass(frozen=True)
class Sdo:
    """RxSdo (0x04) or TxSdo (0x05).  ``opcode`` is None for TxSdo, ``status`` for RxSdo
    is always OK; ``value`` holds the 4 raw value bytes."""

    node_id: int
    opcode: SdoOpcode | int | None
    endpoint_id: int
    value: bytes
    status: SdoStatus | int = SdoStatus.OK


def decode_rx_sdo(msg: can.Message) -> Sdo:
    """Decode an RxSdo (0x04) frame; an unknown opcode stays an int."""
    node = checked_node(msg, Command.RX_SDO)
    opcode, endpoint, _reserved = struct.unpack_from("<BHB", bytes(msg.data))
    return Sdo(node, enum_or_int(SdoOpcode, opcode), endpoint, bytes(msg.data)[4:8])


def decode_tx_sdo(msg: can.Message) -> Sdo:
    """Decode a TxSdo (0x05) frame."""
    node = checked_node(msg, Command.TX_SDO)
    status, endpoint, _reserved = struct.unpack_from("<BHB", bytes(msg.data))
    return Sdo(node, None, endpoint, bytes(msg.data)[4:8], enum_or_int(SdoStatus, status))
