"""The plant's side of the HIL link: truth and sensor samples → the messages of one tick.

Pure functions. The order of a tick's messages is fixed: ground truth first, then
GPS and DVL when due, HIL_SENSOR last, so that a receiver that steps on
HIL_SENSOR (as PX4 does) has everything of that tick when it steps.
"""

from __future__ import annotations

import math
from typing import Sequence

from cuv_hil.geo import GeoOrigin, ned_to_lat_lon
from cuv_hil.mavlink import hil
from cuv_hil.plant.samples import DvlSample, GpsSample, ImuSample, MagSample, PressureSample, Sample
from cuv_hil.plant.state import Truth, Vec3


def body_to_ned(euler_rad: Vec3, v_body: Vec3) -> Vec3:
    """Rotate a body-frame (FRD) vector into NED with the ZYX Euler angles."""
    phi, theta, psi = euler_rad
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    u, v, w = v_body
    return (
        cp * ct * u + (cp * st * sf - sp * cf) * v + (cp * st * cf + sp * sf) * w,
        sp * ct * u + (sp * st * sf + cp * cf) * v + (sp * st * cf - cp * sf) * w,
        -st * u + ct * sf * v + ct * cf * w,
    )


def truth_message(truth: Truth, origin: GeoOrigin) -> hil.mavlink2.MAVLink_hil_state_quaternion_message:
    x, y, z, phi, theta, psi = truth.eta
    euler = (phi, theta, psi)
    lat, lon = ned_to_lat_lon(x, y, origin)
    return hil.hil_state_quaternion(
        hil.t_ns_to_usec(truth.t_ns),
        euler_rad=euler,
        rates_rads=(truth.nu[3], truth.nu[4], truth.nu[5]),
        lat_deg=lat,
        lon_deg=lon,
        alt_m=-z,
        vel_ned_mps=body_to_ned(euler, (truth.nu[0], truth.nu[1], truth.nu[2])),
        accel_body_mps2=(truth.nu_dot[0], truth.nu_dot[1], truth.nu_dot[2]),
    )


def esc_status_messages(time_usec: int, readings: Sequence, now_ns: int, max_age_ns: int) -> list:
    """The gateway's latest esc.Status per ESC as ESC_STATUS messages (4 ESCs each: index 0, 4, ...).

    ``readings[i]`` is ESC i's ``StatusReading`` (``t_ns``, ``status``) or None; one never
    received or older than ``max_age_ns`` goes out as NaN, so the autopilot sees a silent ESC.
    """
    telemetry = [
        hil.EscTelemetry(i, r.status.rpm, r.status.voltage, r.status.current)
        if r is not None and now_ns - r.t_ns <= max_age_ns
        else None
        for i, r in enumerate(readings)
    ]
    per = hil.ESCS_PER_MESSAGE
    return [hil.esc_status(time_usec, first, telemetry[first : first + per]) for first in range(0, len(telemetry), per)]


def tick_messages(
    truth: Truth,
    samples: Sequence[Sample],
    origin: GeoOrigin,
    *,
    dvl_variance_m2ps2: float,
    send_truth: bool,
) -> list:
    """The messages of the tick at ``truth.t_ns``: one HIL_SENSOR always (it carries the clock)."""
    time_usec = hil.t_ns_to_usec(truth.t_ns)
    out: list = [truth_message(truth, origin)] if send_truth else []
    imu = mag = pressure = None
    for s in samples:
        if isinstance(s, ImuSample):
            imu = s
        elif isinstance(s, MagSample):
            mag = s
        elif isinstance(s, PressureSample):
            pressure = s
        elif isinstance(s, DvlSample):
            out.append(hil.vision_speed_estimate(time_usec, s.velocity_body_mps, dvl_variance_m2ps2))
        elif isinstance(s, GpsSample):
            out.append(
                hil.hil_gps(
                    time_usec,
                    lat_deg=s.lat_deg,
                    lon_deg=s.lon_deg,
                    alt_m=s.alt_m,
                    vel_ned_mps=s.vel_ned_mps,
                    eph_m=s.eph_m,
                    satellites=s.satellites,
                )
            )
    out.append(
        hil.hil_sensor(
            time_usec,
            accel_mps2=imu.accel_mps2 if imu else None,
            gyro_rads=imu.gyro_rads if imu else None,
            mag_gauss=mag.field_gauss if mag else None,
            abs_pressure_hpa=pressure.abs_pressure_hpa if pressure else None,
            temperature_degc=pressure.temperature_degc if pressure else None,
        )
    )
    return out
