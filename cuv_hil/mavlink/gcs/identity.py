"""Who we are: AUTOPILOT_VERSION (with honest capabilities), PROTOCOL_VERSION, AVAILABLE_MODES."""

from __future__ import annotations

from typing import Sequence

from cuv_hil.mavlink.gcs.dialect import MAVLink_protocol_version_message, Message, mavlink
from cuv_hil.mavlink.gcs.vehicle import ModeInfo

# Only what the services really do. Not claimed: MISSION_FENCE / MISSION_RALLY (not
# implemented: QGroundControl then neither uploads nor plans them), FTP (answered with a
# NAK only), SET_ATTITUDE_TARGET / SET_POSITION_TARGET_* (not handled), PARAM_ENCODE_*
# (every parameter is REAL32, so no integer encoding is ever needed).
CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
)

SOFTWARE_VERSION = (0, 1, 0)
_UID_PREFIX = 0x4355_5648_0000_0000  # "CUVH" + system id: stable across restarts


def autopilot_version(system_id: int) -> Message:
    major, minor, patch = SOFTWARE_VERSION
    version = (major << 24) | (minor << 16) | (patch << 8) | mavlink.FIRMWARE_VERSION_TYPE_DEV
    return mavlink.MAVLink_autopilot_version_message(
        CAPABILITIES, version, 0, 0, 0, bytes(8), bytes(8), bytes(8), 0, 0, _UID_PREFIX | system_id
    )


def protocol_version() -> Message:
    return MAVLink_protocol_version_message(200, 100, 200)


def available_modes(modes: Sequence[ModeInfo], index: int) -> list[Message]:
    """AVAILABLE_MODES for the 1-based ``index``, or for all modes when ``index`` is 0."""
    chosen = range(1, len(modes) + 1) if index == 0 else ([index] if 1 <= index <= len(modes) else [])
    return [
        mavlink.MAVLink_available_modes_message(
            len(modes), i, modes[i - 1].standard_mode, modes[i - 1].custom_mode, 0, modes[i - 1].name.encode()[:35]
        )
        for i in chosen
    ]
