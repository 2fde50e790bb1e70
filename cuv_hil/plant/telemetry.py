"""What the plant logs (topics in docs/logging.md), kept out of the bridge loop.

Per tick: ground truth (η, ν, ν̇, thrusts, current), every sensor sample, the decoded
ESC command sent and each fresh ESC status; at 25 Hz the truth as Foxglove pose and
location fix; once the ENU→NED frame transform. The HIL link's datagrams and messages
and the gateway's CAN frames are logged by taps (``cuv_hil.log.link_tap``).
"""

from __future__ import annotations

from dataclasses import fields
from typing import Callable

from cuv_hil.geo import GeoOrigin, ned_to_lat_lon
from cuv_hil.log import schemas
from cuv_hil.log.link_tap import CanTap, MavlinkTap, RecorderLike
from cuv_hil.mavlink import hil
from cuv_hil.plant.state import Truth

_POSE_EVERY_TICKS = 10  # Foxglove's 3D and map panels: 25 Hz is plenty
SENSOR_TOPICS = {"ImuSample": "imu", "MagSample": "mag", "PressureSample": "pressure", "DvlSample": "dvl", "GpsSample": "gps"}
_ESC_NAMES = ("hl", "hr", "vfl", "vfr", "vbl", "vbr")
_NO_COMMAND = (0,) * len(_ESC_NAMES)


class PlantTelemetry:
    def __init__(self, recorder: RecorderLike, origin: GeoOrigin, now: Callable[[], int]) -> None:
        self._rec = recorder
        self._origin = origin
        self._now = now
        self._ticks = 0
        self._status_t_ns = [-1] * len(_ESC_NAMES)
        self._sample_fields: dict[type, tuple[str, str, tuple[str, ...]]] = {}
        recorder.write("/foxglove/ned_in_enu", 0, schemas.ned_in_enu_transform(0), schema_name=schemas.FRAME_TRANSFORM)

    def attach(self, link, gateway) -> None:
        """Tap the HIL link (``/plant/link/hil``) and the gateway's CAN frames (``/plant/can``)."""
        link.tap = MavlinkTap(self._rec, "/plant/link/hil", "hil", self._now)
        gateway.tap = CanTap(self._rec, "/plant/can", "esc", self._now)

    def tick(self, truth: Truth, samples: list, esc_duty_pct) -> None:
        rec, t_ns = self._rec, truth.t_ns
        rec.write("/plant/truth", t_ns, {
            "eta": truth.eta, "nu": truth.nu, "nu_dot": truth.nu_dot, "thrust_n": truth.thrust_n,
            "esc_duty_pct": esc_duty_pct, "current_ned_mps": truth.current_ned_mps,
        })
        for sample in samples:
            topic, names = self._fields_of(sample)
            rec.write(topic, sample.t_ns, {name: getattr(sample, name) for name in names})
        if self._ticks % _POSE_EVERY_TICKS == 0:
            x, y, z, phi, theta, psi = truth.eta
            q = hil.quaternion_from_euler(phi, theta, psi)
            rec.write("/plant/pose", t_ns, schemas.pose_in_frame(t_ns, "ned", (x, y, z), q),
                      schema_name=schemas.POSE_IN_FRAME)
            lat, lon = ned_to_lat_lon(x, y, self._origin)
            rec.write("/plant/fix", t_ns, schemas.location_fix(t_ns, "ned", lat, lon, -z),
                      schema_name=schemas.LOCATION_FIX)
        self._ticks += 1

    def _fields_of(self, sample) -> tuple[str, tuple[str, ...]]:
        known = self._sample_fields.get(type(sample))
        if known is None:
            name = type(sample).__name__
            topic = f"/plant/sensors/{SENSOR_TOPICS.get(name, name.lower())}"
            known = self._sample_fields[type(sample)] = (topic, tuple(f.name for f in fields(sample) if f.name != "t_ns"))
        return known

    def command(self, t_ns: int, raw_command: tuple[int, ...] | None, failsafe: bool) -> None:
        """The RawCommand values the gateway sent this tick (None: rejected, nothing sent)."""
        sent = raw_command is not None
        self._rec.write("/plant/esc/command", t_ns, {"raw": raw_command if sent else _NO_COMMAND, "sent": sent,
                                                     "failsafe": failsafe})

    def statuses(self, readings) -> None:
        """Each ESC status the gateway took since the last call, on ``/esc/<index>/status``."""
        for index, reading in enumerate(readings):
            if reading is None or reading.t_ns == self._status_t_ns[index]:
                continue
            self._status_t_ns[index] = reading.t_ns
            s = reading.status
            self._rec.write(f"/esc/{index}/status", reading.t_ns, {
                "esc": _ESC_NAMES[index], "node_id": reading.source_node_id, "error_count": s.error_count,
                "voltage_v": s.voltage, "current_a": s.current, "temperature_k": s.temperature, "rpm": s.rpm,
                "power_rating_pct": s.power_rating_pct,
            })

    def event(self, t_ns: int, kind: str) -> None:
        self._rec.write("/plant/events", t_ns, {"event": kind})
