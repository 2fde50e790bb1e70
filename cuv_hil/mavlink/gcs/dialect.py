"""The MAVLink 2 dialect the GCS link packs and parses with.

``pymavlink.dialects.v20.all`` is the superset QGroundControl, MAVSDK and MAVProxy
speak (common + development + ardupilotmega), so nothing a ground station sends is
"unknown" to us. Using the v20 module explicitly makes the link MAVLink 2 whatever
dialect ``mavutil`` picked at import.

pymavlink's generated dialects lack PROTOCOL_VERSION (id 300, from minimal.xml), which
QGroundControl requests on connect (without it, it falls back to MAVLink 1 and loses
the ``mission_type`` extension). It is defined here from the message definition
(3 x uint16, 2 x uint8[8]; CRC extra 217) and registered so either side decodes it.
"""

from __future__ import annotations

import struct

import cuv_hil.mavlink  # noqa: F401  (sets MAVLINK20 before mavutil is imported anywhere)
from pymavlink.dialects.v20 import all as mavlink

MAVLINK_MSG_ID_PROTOCOL_VERSION = 300


class MAVLink_protocol_version_message(mavlink.MAVLink_message):
    """PROTOCOL_VERSION: MAVLink versions this system supports (100 = v1, 200 = v2)."""

    id = MAVLINK_MSG_ID_PROTOCOL_VERSION
    msgname = "PROTOCOL_VERSION"
    fieldnames = ["version", "min_version", "max_version", "spec_version_hash", "library_version_hash"]
    ordered_fieldnames = fieldnames
    fieldtypes = ["uint16_t", "uint16_t", "uint16_t", "uint8_t", "uint8_t"]
    fielddisplays_by_name: dict[str, str] = {}
    fieldenums_by_name: dict[str, str] = {}
    fieldunits_by_name: dict[str, str] = {}
    native_format = bytearray(b"<HHHBB")
    orders = [0, 1, 2, 3, 4]
    lengths = [1, 1, 1, 8, 8]
    array_lengths = [0, 0, 0, 8, 8]
    crc_extra = 217
    unpacker = struct.Struct("<HHH8B8B")
    instance_field = None
    instance_offset = -1

    def __init__(
        self,
        version: int,
        min_version: int,
        max_version: int,
        spec_version_hash: bytes | list[int] = bytes(8),
        library_version_hash: bytes | list[int] = bytes(8),
    ) -> None:
        mavlink.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field = None
        self._instance_offset = -1
        self.version = version
        self.min_version = min_version
        self.max_version = max_version
        self.spec_version_hash = list(spec_version_hash)
        self.library_version_hash = list(library_version_hash)

    def pack(self, mav: "mavlink.MAVLink", force_mavlink1: bool = False) -> bytes:
        payload = self.unpacker.pack(
            self.version, self.min_version, self.max_version, *self.spec_version_hash, *self.library_version_hash
        )
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)


mavlink.mavlink_map.setdefault(MAVLINK_MSG_ID_PROTOCOL_VERSION, MAVLink_protocol_version_message)
mavlink.MAVLINK_MSG_ID_PROTOCOL_VERSION = MAVLINK_MSG_ID_PROTOCOL_VERSION

Message = mavlink.MAVLink_message
