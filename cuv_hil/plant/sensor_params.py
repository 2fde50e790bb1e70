"""Parameters of the plant's sensors and of the faults that can be injected into them.

Numbers and their sources live in ``configs/sensors/*.yaml``; the models only say
what is allowed. Every sensor has a rate (> 0) and noise sigmas (>= 0; zero is
a perfect sensor).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, ValidationInfo, field_validator

from cuv_hil.config import Model

RateHz = Annotated[float, Field(gt=0, le=1e6)]  # above 1 MHz the ns schedule means nothing
Sigma = Annotated[float, Field(ge=0)]


class ImuParams(Model):
    enabled: bool = True
    rate_hz: RateHz
    gyro_sigma_rads: Sigma  # white noise on each body rate
    accel_sigma_mps2: Sigma  # white noise on each specific-force axis


class MagParams(Model):
    enabled: bool = True
    rate_hz: RateHz
    heading_sigma_rad: Sigma  # the heading computed from the field scatters by this much
    field_total_gauss: float = Field(gt=0)
    inclination_deg: float = Field(ge=-90, le=90)  # positive down; negative in the southern hemisphere
    declination_deg: float = Field(ge=-180, le=180)  # magnetic north east of true north is positive


class PressureParams(Model):
    enabled: bool = True
    rate_hz: RateHz
    sigma_hpa: Sigma
    atmosphere_hpa: float = Field(gt=0)
    water_density_kgpm3: float = Field(gt=0)
    water_temperature_degc: float = Field(ge=-5, le=40)


class DvlParams(Model):
    enabled: bool = True
    rate_hz: RateHz
    sigma_mps: Sigma  # on each body axis


class GeoOriginParams(Model):
    lat_deg: float = Field(ge=-89, le=89)
    lon_deg: float = Field(ge=-180, le=180)


class GpsParams(Model):
    enabled: bool = True
    rate_hz: RateHz
    origin: GeoOriginParams
    surface_depth_m: float = Field(gt=0)  # a fix only while depth is shallower than this
    horizontal_sigma_m: Sigma  # on north and on east
    vertical_sigma_m: Sigma
    velocity_sigma_mps: Sigma  # on each NED axis
    satellites: int = Field(ge=0, le=255)


class SensorParams(Model):
    gravity_mps2: float = Field(gt=0)  # what the accelerometer feels and what weighs the water column
    imu: ImuParams
    mag: MagParams
    pressure: PressureParams
    dvl: DvlParams
    gps: GpsParams


class Fault(Model):
    """A fault injected into one sensor at run time.

    - ``off``: the sensor stays silent (its schedule keeps running).
    - ``stuck``: it repeats its last output (values frozen, time stamps advance).
    - ``bias``: ``value`` is added to its output channels: one number for all of
      them, or one per channel (see each sensor's ``CHANNELS``).
    - ``noise_scale``: its noise sigmas are multiplied by ``value`` (>= 0).
    """

    kind: Literal["off", "stuck", "bias", "noise_scale"]
    value: float | tuple[float, ...] = 0.0

    @field_validator("value")
    @classmethod
    def _scale_is_one_non_negative_number(cls, value: float | tuple[float, ...], info: ValidationInfo):
        if info.data.get("kind") == "noise_scale" and not (isinstance(value, float | int) and value >= 0):
            raise ValueError("noise_scale needs one number >= 0")
        return value
