"""Parameters of the autopilot process: its links, start mode, MANUAL laws, outputs, decoder."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from cuv_hil.autopilot.modes import Mode
from cuv_hil.autopilot.params import NavigationParams
from cuv_hil.config import Model
from cuv_hil.errors import ConfigError
from cuv_hil.mavlink.gcs.gcs_params import GcsParams
from cuv_hil.mavlink.gcs.server import check_loopback

Six = tuple[float, float, float, float, float, float]
ModeName = Literal["DISARMED", "MANUAL", "DEPTH_HOLD", "POSITION_HOLD", "AUTO", "SURFACE"]


class HilDecoderParams(Model):
    """What the autopilot assumes about its sensors (its own copy, not the plant's)."""

    atmosphere_hpa: float = Field(gt=0)  # surface air pressure, subtracted from the absolute pressure
    water_density_kgpm3: float = Field(gt=0)
    gravity_mps2: float = Field(gt=0)
    declination_deg: float = Field(ge=-180, le=180)  # added to the magnetic heading (east positive)
    origin_lat_deg: float = Field(ge=-89, le=89)  # local NED origin for GPS fixes
    origin_lon_deg: float = Field(ge=-180, le=180)
    gps_default_sigma_m: float = Field(gt=0)  # when HIL_GPS says eph unknown
    perfect_sigma_m: float = Field(default=0.01, gt=0)  # the sigma a perfect-sensors position fix claims


class ProfileSegment(Model):
    start_s: float = Field(ge=0)  # from the start of the run (simulated time)
    thrust_n: Six  # HL, HR, VFL, VFR, VBL, VBR; held until the next segment


class ManualParams(Model):
    max_thrust_n: float = Field(gt=0)  # per thruster at full stick
    manual_control_timeout_s: float = Field(gt=0)  # an older MANUAL_CONTROL counts as none (sticks centred)
    profile: tuple[ProfileSegment, ...] = ()  # scripted open-loop thrusts; empty: sticks only

    @model_validator(mode="after")
    def _sorted(self) -> "ManualParams":
        starts = [s.start_s for s in self.profile]
        if starts != sorted(starts):
            raise ValueError(f"profile start_s = {starts}: must be in increasing order")
        return self


class OutputParams(Model):
    message: Literal["servo_output_raw", "hil_actuator_controls"] = "servo_output_raw"
    channels: tuple[int, int, int, int, int, int] = (1, 2, 3, 4, 5, 6)  # output channel (1-based) per thruster
    lockstep_flag: bool = True  # HIL_ACTUATOR_CONTROLS flags bit 0

    @model_validator(mode="after")
    def _channels_valid(self) -> "OutputParams":
        if len(set(self.channels)) != 6 or not all(1 <= c <= 16 for c in self.channels):
            raise ValueError(f"channels = {list(self.channels)}: six distinct channels in 1..16")
        return self


class ModeRequest(Model):
    """A scripted mode change, asked for as a pilot would (refused if its inputs are missing)."""

    at_s: float = Field(ge=0)  # simulated time
    mode: ModeName


class PointReference(Model):
    """AUTO steers for one point and holds there (Fig. 6/7)."""

    kind: Literal["point"]
    north_m: float
    east_m: float
    depth_m: float | None = None  # None: the depth at engagement


class WaypointParams(Model):
    north_m: float
    east_m: float
    depth_m: float | None = None


class WaypointsReference(Model):
    kind: Literal["waypoints"]
    waypoints: tuple[WaypointParams, ...] = Field(min_length=1)


class EllipseReference(Model):
    """Fig. 5's ellipse (``navigation.guidance.ellipse``), started at ``start_s`` of simulated time."""

    kind: Literal["ellipse"]
    start_s: float = Field(default=0.0, ge=0)
    depth_m: float | None = None


Reference = Annotated[PointReference | WaypointsReference | EllipseReference, Field(discriminator="kind")]


class AutopilotProcessParams(Model):
    link: str = "udpin:127.0.0.1:14560"  # HIL link (pymavlink connection string)
    system_id: int = Field(default=1, ge=1, le=254)
    component_id: int = Field(default=1, ge=1, le=254)
    plant_system_id: int = Field(default=1, ge=1, le=254)  # only its HIL messages are accepted
    plant_component_id: int = Field(default=51, ge=1, le=254)
    initial_mode: ModeName = "DISARMED"
    mode_schedule: tuple[ModeRequest, ...] = ()  # scripted mode changes, in time order
    reference: Reference | None = None  # AUTO's reference from the start (a GCS mission may replace it)
    estimator: Literal["ekf", "raw"] = "ekf"  # the paper's EKF, or raw measurements (its "without EKF")
    perfect_sensors: bool = False  # steer by HIL_STATE_QUATERNION (truth) instead of the sensors
    spin_wait_s: float = Field(default=0.0, ge=0, le=0.1)  # busy-poll the HIL link this long before sleeping
    startup_timeout_s: float = Field(default=60.0, gt=0)  # wall time for the first HIL_SENSOR
    peer_timeout_s: float = Field(default=5.0, gt=0)  # wall time without any HIL message → plant lost
    decoder: HilDecoderParams
    manual: ManualParams
    output: OutputParams = OutputParams()
    navigation: NavigationParams  # the navigation stack's parameters, incl. the autopilot's own thruster fit
    gcs: GcsParams | None = None  # the ground-station link (QGroundControl, MAVSDK, MAVProxy); None = none
    gcs_loss_action: Literal["continue", "surface"] = "surface"  # when the GCS heartbeat times out while armed
    esc_timeout_s: float = Field(default=0.5, gt=0)  # simulated time without a fresh ESC_STATUS → that ESC is dead
    gcs_time: Literal["wall", "simulated"] = "wall"  # the GCS services' clock (see process.py)
    gcs_step_s: float = Field(default=0.002, gt=0, le=0.1)  # wall time between GCS services (not every HIL tick)

    @model_validator(mode="after")
    def _schedule_sorted(self) -> "AutopilotProcessParams":
        times = [r.at_s for r in self.mode_schedule]
        if times != sorted(times):
            raise ValueError(f"mode_schedule at_s = {times}: must be in increasing order")
        return self

    @model_validator(mode="after")
    def _gcs_origin_is_ours(self) -> "AutopilotProcessParams":
        # The GCS places the estimate (NED about the decoder's origin) on its map and sends
        # waypoints back in lat/lon: both conversions must use the one origin.
        g, d = self.gcs, self.decoder
        if g is not None:
            try:  # refused here, at load, not later in a child process
                check_loopback(g.connection, g.allow_non_loopback)
            except ConfigError as exc:
                raise ValueError(str(exc)) from None
        if g is not None and (g.origin.lat_deg, g.origin.lon_deg) != (d.origin_lat_deg, d.origin_lon_deg):
            raise ValueError(
                f"gcs.origin = ({g.origin.lat_deg}, {g.origin.lon_deg}): must equal the decoder's origin "
                f"({d.origin_lat_deg}, {d.origin_lon_deg}), the frame of the estimate"
            )
        return self

    @property
    def start_mode(self) -> Mode:
        return Mode[self.initial_mode]
