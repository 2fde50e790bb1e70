"""Configuration of the ground-station link and its services (``configs/gcs.yaml``)."""

from __future__ import annotations

from pydantic import Field

from cuv_hil.config import Model


class OriginParams(Model):
    """Origin of the local NED frame, also the home position reported to the GCS."""

    lat_deg: float = Field(-43.5225, ge=-90.0, le=90.0)
    lon_deg: float = Field(172.5808, ge=-180.0, le=180.0)
    alt_m: float = 0.0  # AMSL altitude of the water surface at the origin


class StreamRates(Model):
    """Default telemetry rates; a GCS changes them with SET_MESSAGE_INTERVAL (0 = off)."""

    sys_status_hz: float = Field(1.0, ge=0.0, le=50.0)
    attitude_hz: float = Field(10.0, ge=0.0, le=50.0)
    global_position_int_hz: float = Field(5.0, ge=0.0, le=50.0)
    local_position_ned_hz: float = Field(5.0, ge=0.0, le=50.0)
    vfr_hud_hz: float = Field(4.0, ge=0.0, le=50.0)
    home_position_hz: float = Field(0.2, ge=0.0, le=50.0)
    mission_current_hz: float = Field(1.0, ge=0.0, le=50.0)
    servo_output_raw_hz: float = Field(2.0, ge=0.0, le=50.0)
    battery_status_hz: float = Field(1.0, ge=0.0, le=50.0)
    extended_sys_state_hz: float = Field(1.0, ge=0.0, le=50.0)


class MissionParams(Model):
    item_timeout_s: float = Field(0.25, gt=0.0)  # mavlink-devguide mission.md: 250 ms for items
    retries: int = Field(5, ge=0)  # mission.md: 5 retries, then cancel
    max_items: int = Field(500, ge=1, le=65535)
    max_depth_m: float = Field(100.0, gt=0.0)  # deeper waypoints are refused (INVALID_PARAM7)


class ParamServiceParams(Model):
    file: str | None = None  # JSON file the values persist in; None = not persisted
    send_rate_hz: float = Field(2000.0, gt=0.0)  # PARAM_VALUE pacing of a list
    burst: int = Field(20, ge=1)  # at most this many back to back


class SigningParams(Model):
    """MAVLink 2 signing. Key = SHA-256 of the passphrase (as MAVProxy's ``signing setup``)."""

    passphrase_file: str | None = None  # None = signing off
    link_id: int = Field(0, ge=0, le=255)
    unsigned_allowed: tuple[str, ...] = ("HEARTBEAT", "RADIO_STATUS")


class GcsParams(Model):
    connection: str = "udpout:127.0.0.1:14550"  # QGroundControl listens on 14550
    allow_non_loopback: bool = False  # the link binds/sends to 127.0.0.0/8 unless this is true
    system_id: int = Field(1, ge=1, le=254)
    component_id: int = Field(1, ge=1, le=255)  # QGC and MAVSDK treat only component 1 as the autopilot
    heartbeat_hz: float = Field(1.0, gt=0.0)
    gcs_timeout_s: float = Field(5.0, gt=0.0)
    command_dedupe_s: float = Field(10.0, ge=0.0)  # a retried command within this gets the first answer
    origin: OriginParams = OriginParams()
    rates: StreamRates = StreamRates()
    mission: MissionParams = MissionParams()
    params: ParamServiceParams = ParamServiceParams()
    signing: SigningParams = SigningParams()
