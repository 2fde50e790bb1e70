"""ESC_STATUS (id 291, common.xml): rpm, voltage and current of 4 ESCs per message.

pymavlink's generated dialects (2.4.x) lack it, so it is defined here from the message
definition (uint64 time_usec, int32[4] rpm, float[4] voltage, float[4] current, uint8
index; wire order by size; CRC extra 10, 57 bytes) and registered in the ``common`` and
``all`` v2 dialects, so every link of ours packs and parses it. ``index`` is the first
ESC the message describes (0 for ESCs 0-3, 4 for 4-7). NaN voltage and current mean
"no fresh status from this ESC" (MAVLink's convention for an unknown float).
"""

from __future__ import annotations

import struct
from typing import Sequence

import cuv_hil.mavlink  # noqa: F401  (MAVLINK20 before mavutil)
from pymavlink.dialects.v20 import all as mavlink_all
from pymavlink.dialects.v20 import common as mavlink2

MAVLINK_MSG_ID_ESC_STATUS = 291
ESCS_PER_MESSAGE = 4


class MAVLink_esc_status_message(mavlink2.MAVLink_message):
    id = MAVLINK_MSG_ID_ESC_STATUS
    msgname = "ESC_STATUS"
    fieldnames = ["index", "time_usec", "rpm", "voltage", "current"]
    ordered_fieldnames = ["time_usec", "rpm", "voltage", "current", "index"]
    fieldtypes = ["uint8_t", "uint64_t", "int32_t", "float", "float"]
    fielddisplays_by_name: dict[str, str] = {}
    fieldenums_by_name: dict[str, str] = {}
    fieldunits_by_name: dict[str, str] = {"time_usec": "us", "rpm": "rpm", "voltage": "V", "current": "A"}
    native_format = bytearray(b"<QiffB")
    orders = [4, 0, 1, 2, 3]
    lengths = [1, 4, 4, 4, 1]
    array_lengths = [0, 4, 4, 4, 0]
    crc_extra = 10
    unpacker = struct.Struct("<Q4i4f4fB")
    instance_field = "index"
    instance_offset = 56

    def __init__(
        self, index: int, time_usec: int, rpm: Sequence[int], voltage: Sequence[float], current: Sequence[float]
    ) -> None:
        mavlink2.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field = self.instance_field
        self._instance_offset = self.instance_offset
        self.index = index
        self.time_usec = time_usec
        self.rpm = list(rpm)
        self.voltage = list(voltage)
        self.current = list(current)

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        payload = self.unpacker.pack(self.time_usec, *self.rpm, *self.voltage, *self.current, self.index)
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)


for _dialect in (mavlink2, mavlink_all):
    _dialect.mavlink_map.setdefault(MAVLINK_MSG_ID_ESC_STATUS, MAVLink_esc_status_message)
    _dialect.MAVLINK_MSG_ID_ESC_STATUS = MAVLINK_MSG_ID_ESC_STATUS
