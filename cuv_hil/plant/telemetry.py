"""What the plant logs (topics in docs/logging.md), kept out of the bridge loop.

Per tick: ground truth (η, ν, ν̇, thrusts, current), every sensor sample, the decoded
ESC command sent and each fresh ESC status; at 25 Hz the truth as Foxglove pose and
location fix; once the ENU→NED frame transform. The HIL link's datagrams and messages
and the gateway's CAN frames are logged by taps (``cuv_hil.log.link_tap``).

The per-tick records are *packed* (``cuv_hil.log.packed``): each is one ``struct`` pack of
its values, on a channel declared from the first message as the dict it used to be; the
log holds that dict's JSON once expanded after the flight. No dict and no JSON on the tick.
"""

from __future__ import annotations

import keyword
import struct
from dataclasses import fields
from operator import attrgetter
from typing import Callable

from cuv_hil.geo import GeoOrigin, ned_to_lat_lon
from cuv_hil.log import schemas
from cuv_hil.log.link_tap import CanTap, MavlinkTap, RecorderLike
from cuv_hil.log.packed import Layout, declare_packed, layout_of
from cuv_hil.mavlink import hil
from cuv_hil.plant.state import Truth

_POSE_EVERY_TICKS = 10  # Foxglove's 3D and map panels: 25 Hz is plenty
SENSOR_TOPICS = {"ImuSample": "imu", "MagSample": "mag", "PressureSample": "pressure", "DvlSample": "dvl", "GpsSample": "gps"}
_ESC_NAMES = ("hl", "hr", "vfl", "vfr", "vbl", "vbr")
_NO_COMMAND = (0,) * len(_ESC_NAMES)
_ESC_NAME_BYTES = tuple(name.encode() for name in _ESC_NAMES)
_NED = b"ned"
# the packers of the fixed-shape records, in their messages' key order (checked against the
# layout of the first message by declare_packed)
_TRUTH = struct.Struct("<33d")  # eta, nu, nu_dot, thrust_n, esc_duty_pct (6 each), current_ned_mps (3)
_COMMAND = struct.Struct("<6q??")  # raw, sent, failsafe
_STATUS = struct.Struct("<32pqqdddqq")  # esc, node_id, error_count, voltage_v, current_a, temperature_k, rpm, power_rating_pct
_POSE = struct.Struct("<qq32p7d")  # timestamp, frame_id, position, orientation (x, y, z, w)
_FIX = struct.Struct("<qq32p3d9dq")  # timestamp, frame_id, latitude, longitude, altitude, covariance, its type
_ZERO_COVARIANCE = (0.0,) * 9
_SCALAR_KINDS = frozenset("dq?s")  # what a generated packer unpacks in place (not "c": nothing is packed)


class PlantTelemetry:
    def __init__(self, recorder: RecorderLike, origin: GeoOrigin, now: Callable[[], int]) -> None:
        self._rec = recorder
        self._origin = origin
        self._now = now
        self._ticks = 0
        self._status_t_ns = [-1] * len(_ESC_NAMES)
        self._readings_seen: list = []  # the gateway's readings at the last statuses() call
        self._stage = recorder.stage  # the command and statuses: put in the chunk with the next tick's records
        self._append_many = recorder.append_many
        # per sample type: its record maker, sample -> (channel id, t_ns, packed bytes, 0)
        self._samples: dict[type, Callable[[object], tuple]] = {}
        self._truth_id: int | None = None
        self._command_id: int | None = None
        self._command_last: tuple = ()  # (raw command, failsafe, its packed bytes) of the last call
        self._status_ids: list[int | None] = [None] * len(_ESC_NAMES)
        self._pose_id: int | None = None
        self._fix_id: int | None = None
        recorder.write("/foxglove/ned_in_enu", 0, schemas.ned_in_enu_transform(0), schema_name=schemas.FRAME_TRANSFORM)

    def attach(self, link, gateway) -> None:
        """Tap the HIL link (``/plant/link/hil``) and the gateway's CAN frames (``/plant/can``)."""
        link.tap = MavlinkTap(self._rec, "/plant/link/hil", "hil", self._now)
        gateway.tap = CanTap(self._rec, "/plant/can", "esc", self._now)

    def tick(self, truth: Truth, samples: list, esc_duty_pct, readings=None) -> None:
        """The tick's truth, samples and (at 25 Hz) pose and fix; with the gateway's ``readings``,
        also what :meth:`statuses` logs of them, after the rest (one call, one append)."""
        t_ns = truth.t_ns
        data = _TRUTH.pack(*truth.eta, *truth.nu, *truth.nu_dot, *truth.thrust_n, *esc_duty_pct, *truth.current_ned_mps)
        if self._truth_id is None:
            self._truth_id = declare_packed(self._rec, "/plant/truth", {
                "eta": truth.eta, "nu": truth.nu, "nu_dot": truth.nu_dot, "thrust_n": truth.thrust_n,
                "esc_duty_pct": esc_duty_pct, "current_ned_mps": truth.current_ned_mps,
            }, data)
        records = [(self._truth_id, t_ns, data, 0)]  # the tick's records, appended at once
        makers = self._samples
        for sample in samples:
            make = makers.get(sample.__class__) or self._first_sample(sample)
            records.append(make(sample))
        if self._ticks % _POSE_EVERY_TICKS == 0:
            x, y, z, phi, theta, psi = truth.eta
            q = hil.quaternion_from_euler(phi, theta, psi)
            sec, nsec = divmod(t_ns, 1_000_000_000)
            data = _POSE.pack(sec, nsec, _NED, x, y, z, q[1], q[2], q[3], q[0])
            if self._pose_id is None:
                self._pose_id = declare_packed(self._rec, "/plant/pose", schemas.pose_in_frame(t_ns, "ned", (x, y, z), q),
                                               data, schema_name=schemas.POSE_IN_FRAME)
            records.append((self._pose_id, t_ns, data, 0))
            lat, lon = ned_to_lat_lon(x, y, self._origin)
            data = _FIX.pack(sec, nsec, _NED, lat, lon, -z, *_ZERO_COVARIANCE, schemas.COVARIANCE_UNKNOWN)
            if self._fix_id is None:
                self._fix_id = declare_packed(self._rec, "/plant/fix", schemas.location_fix(t_ns, "ned", lat, lon, -z),
                                              data, schema_name=schemas.LOCATION_FIX)
            records.append((self._fix_id, t_ns, data, 0))
        if readings is not None and readings != self._readings_seen:
            self._status_records(readings, records)
        self._append_many(records)
        self._ticks += 1

    def _first_sample(self, sample) -> Callable[[object], tuple]:
        """Declare a sample type's topic from its first sample and build its record maker."""
        name = type(sample).__name__
        topic = f"/plant/sensors/{SENSOR_TOPICS.get(name, name.lower())}"
        names = tuple(f.name for f in fields(sample) if f.name != "t_ns")
        message = {name: getattr(sample, name) for name in names}
        layout = Layout(layout_of(message))
        channel_id = declare_packed(self._rec, topic, message, _sample_packer(layout, names)(sample))
        make = self._samples[sample.__class__] = _record_maker(channel_id, layout, names)
        return make

    def command(self, t_ns: int, raw_command: tuple[int, ...] | None, failsafe: bool) -> None:
        """The RawCommand values the gateway sent this tick (None: rejected, nothing sent)."""
        sent = raw_command is not None
        last = self._command_last
        if last and last[0] == raw_command and last[1] == failsafe:  # the same command as the last tick
            data = last[2]
        else:
            data = _COMMAND.pack(*(raw_command if sent else _NO_COMMAND), sent, failsafe)
            self._command_last = (raw_command, failsafe, data)
        if self._command_id is None:
            self._command_id = declare_packed(self._rec, "/plant/esc/command", {
                "raw": raw_command if sent else _NO_COMMAND, "sent": sent, "failsafe": failsafe}, data)
        self._stage(self._command_id, t_ns, data)

    def statuses(self, readings) -> None:
        """Each ESC status the gateway took since the last call, on ``/esc/<index>/status``."""
        if readings == self._readings_seen:  # the same reading objects (most ticks): nothing new
            return
        records: list = []
        self._status_records(readings, records)
        for record in records:
            self._stage(*record)

    def _status_records(self, readings, records: list) -> None:
        """Append to ``records`` those of the readings not logged yet."""
        self._readings_seen = list(readings)  # a copy: the gateway replaces its entries in place
        for index, reading in enumerate(readings):
            if reading is None or reading.t_ns == self._status_t_ns[index]:
                continue
            self._status_t_ns[index] = reading.t_ns
            s = reading.status
            data = _STATUS.pack(_ESC_NAME_BYTES[index], reading.source_node_id, s.error_count, s.voltage, s.current,
                                s.temperature, s.rpm, s.power_rating_pct)
            channel_id = self._status_ids[index]
            if channel_id is None:
                channel_id = self._status_ids[index] = declare_packed(self._rec, f"/esc/{index}/status", {
                    "esc": _ESC_NAMES[index], "node_id": reading.source_node_id, "error_count": s.error_count,
                    "voltage_v": s.voltage, "current_a": s.current, "temperature_k": s.temperature, "rpm": s.rpm,
                    "power_rating_pct": s.power_rating_pct,
                }, data)
            records.append((channel_id, reading.t_ns, data, 0))

    def event(self, t_ns: int, kind: str) -> None:
        self._rec.write("/plant/events", t_ns, {"event": kind})


def _record_maker(channel_id: int, layout: Layout, names: tuple[str, ...]) -> Callable[[object], tuple]:
    """sample -> its record ``(channel id, t_ns, bytes of its fields in layout, 0)``."""
    pack = layout.struct.pack
    args = _packed_arguments(layout, names)
    if args is not None:  # one generated function per sample type: one Python call per sample on the tick
        source = f"lambda s: (channel_id, s.t_ns, pack({args}), 0)"
        return eval(compile(source, "<cuv_hil generated sample record>", "eval"), {"channel_id": channel_id, "pack": pack})  # noqa: S307
    generic = _generic_packer(layout, names)
    return lambda sample: (channel_id, sample.t_ns, generic(sample), 0)


def _packed_arguments(layout: Layout, names: tuple[str, ...]) -> str | None:
    """``pack``'s arguments for a sample ``s`` as source (``*s.accel_mps2, *s.gyro_rads``): scalars,
    flat tuples and strings (every sample type) unpacked in place, about half the cost of
    flattening them through ``attrgetter``; None for another shape (nested lists)."""
    kinds = tuple((kind, size) for _, kind, size in layout.fields)
    if len(kinds) != len(names) or not all(n.isidentifier() and not keyword.iskeyword(n) for n in names):
        return None
    if not all(kind in _SCALAR_KINDS and not isinstance(size, list) for kind, size in kinds):
        return None
    return ", ".join(f"s.{n}.encode()" if kind == "s" else f"*s.{n}" if size else f"s.{n}" for n, (kind, size) in zip(names, kinds))


def _sample_packer(layout: Layout, names: tuple[str, ...]) -> Callable[[object], bytes]:
    """bytes of a sample's fields ``names`` in ``layout`` (tuples flattened, strings encoded)."""
    args = _packed_arguments(layout, names)
    if args is None:
        return _generic_packer(layout, names)
    source = f"lambda s: pack({args})"
    return eval(compile(source, "<cuv_hil generated sample packer>", "eval"), {"pack": layout.struct.pack})  # noqa: S307


def _generic_packer(layout: Layout, names: tuple[str, ...]) -> Callable[[object], bytes]:
    pack = layout.struct.pack
    kinds = tuple((kind, size) for _, kind, size in layout.fields)
    get = attrgetter(*names) if len(names) > 1 else (lambda s, a=attrgetter(names[0]): (a(s),))

    def generic(sample) -> bytes:
        values: list = []
        for value, (kind, size) in zip(get(sample), kinds):
            if kind == "s":
                values.append(value.encode())
            elif isinstance(size, list):
                for row in value:
                    values.extend(row)
            elif size:
                values.extend(value)
            else:
                values.append(value)
        return pack(*values)

    return generic
