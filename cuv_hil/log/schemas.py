"""JSON schemas of the flight log's channels, and helpers that build their messages.

Foxglove recognises a JSON channel by its schema *name* (``foxglove.PoseInFrame``, ...):
the 3D and map panels then work without setup. The layouts below follow Foxglove's
published JSON schemas (timestamp ``{sec, nsec}``, vectors ``{x, y, z}``, quaternions
``{x, y, z, w}``), with only the fields we fill.

Frames: the project computes in NED (earth) and FRD (body), both right-handed, so poses
are logged as they are, in frame ``"ned"``. Foxglove's 3D panel draws with +z up, so a
static :func:`ned_in_enu_transform` (parent ``"enu"``, child ``"ned"``) is logged once;
choose ``enu`` as the display frame and the vehicle dives downwards on screen.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import orjson

JsonSchema = dict[str, Any]

_NUMBER: JsonSchema = {"type": "number"}


def _object(properties: Mapping[str, JsonSchema], *, title: str | None = None) -> JsonSchema:
    schema: JsonSchema = {"type": "object", "properties": dict(properties), "required": list(properties)}
    if title is not None:
        schema["title"] = title
    return schema


_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
    },
    "required": ["sec", "nsec"],
}
_VECTOR3 = _object({"x": _NUMBER, "y": _NUMBER, "z": _NUMBER}, title="foxglove.Vector3")
_QUATERNION = _object({"x": _NUMBER, "y": _NUMBER, "z": _NUMBER, "w": _NUMBER}, title="foxglove.Quaternion")
_STRING: JsonSchema = {"type": "string"}

POSE_IN_FRAME = "foxglove.PoseInFrame"
LOCATION_FIX = "foxglove.LocationFix"
FRAME_TRANSFORM = "foxglove.FrameTransform"
LINK_BYTES = "cuv_hil.LinkBytes"

#: Covariance types of ``foxglove.LocationFix`` (``position_covariance_type``).
COVARIANCE_UNKNOWN, COVARIANCE_APPROXIMATED, COVARIANCE_DIAGONAL_KNOWN, COVARIANCE_KNOWN = 0, 1, 2, 3

#: Schemas any recorder knows by name: ``write(topic, t_ns, msg, schema_name=NAME)`` on
#: an undeclared topic uses these instead of inferring one.
KNOWN_SCHEMAS: dict[str, JsonSchema] = {
    POSE_IN_FRAME: {
        **_object(
            {
                "timestamp": _TIME,
                "frame_id": _STRING,
                "pose": _object({"position": _VECTOR3, "orientation": _QUATERNION}, title="foxglove.Pose"),
            }
        ),
        "title": POSE_IN_FRAME,
    },
    LOCATION_FIX: {
        **_object(
            {
                "timestamp": _TIME,
                "frame_id": _STRING,
                "latitude": _NUMBER,  # degrees
                "longitude": _NUMBER,  # degrees
                "altitude": _NUMBER,  # metres
                # ENU, row-major, m^2, as Foxglove defines it
                "position_covariance": {"type": "array", "items": _NUMBER, "minItems": 9, "maxItems": 9},
                "position_covariance_type": {"type": "integer", "enum": [0, 1, 2, 3]},
            }
        ),
        "title": LOCATION_FIX,
    },
    FRAME_TRANSFORM: {
        **_object(
            {
                "timestamp": _TIME,
                "parent_frame_id": _STRING,
                "child_frame_id": _STRING,
                "translation": _VECTOR3,
                "rotation": _QUATERNION,
            }
        ),
        "title": FRAME_TRANSFORM,
    },
    LINK_BYTES: {
        **_object(
            {
                "protocol": {"type": "string", "enum": ["mavlink", "can"]},
                "link": _STRING,
                "direction": {"type": "string", "enum": ["rx", "tx"]},
                "size": {"type": "integer", "minimum": 0},
                # Foxglove decodes a base64 string with this annotation into bytes
                "data": {"type": "string", "contentEncoding": "base64"},
                "ids": {"type": "object", "additionalProperties": {"type": "integer"}},
            }
        ),
        "title": LINK_BYTES,
        "description": "Raw bytes that crossed a link (one MAVLink datagram or one CAN frame's payload)",
    },
}


def schema_bytes(json_schema: JsonSchema) -> bytes:
    """A JSON schema as stored in the file: the same bytes for the same layout, whoever writes
    it (the recorder, or the merge expanding a compact segment), so merges store it once."""
    return orjson.dumps(json_schema, option=orjson.OPT_SORT_KEYS)


def time_fields(t_ns: int) -> dict[str, int]:
    """Foxglove's ``{sec, nsec}`` time of ``t_ns`` (simulated ns, >= 0)."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def _xyz(v: Sequence[float]) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _xyzw(q_wxyz: Sequence[float]) -> dict[str, float]:
    # the project writes quaternions scalar-first (w, x, y, z); Foxglove names the fields
    return {"x": float(q_wxyz[1]), "y": float(q_wxyz[2]), "z": float(q_wxyz[3]), "w": float(q_wxyz[0])}


def pose_in_frame(t_ns: int, frame_id: str, position_m: Sequence[float], q_wxyz: Sequence[float]) -> dict:
    """A ``foxglove.PoseInFrame``; the quaternion is scalar-first (w, x, y, z)."""
    return {
        "timestamp": time_fields(t_ns),
        "frame_id": frame_id,
        "pose": {"position": _xyz(position_m), "orientation": _xyzw(q_wxyz)},
    }


def frame_transform(
    t_ns: int, parent_frame_id: str, child_frame_id: str, translation_m: Sequence[float], q_wxyz: Sequence[float]
) -> dict:
    """A ``foxglove.FrameTransform``: the child frame's origin and orientation in the parent."""
    return {
        "timestamp": time_fields(t_ns),
        "parent_frame_id": parent_frame_id,
        "child_frame_id": child_frame_id,
        "translation": _xyz(translation_m),
        "rotation": _xyzw(q_wxyz),
    }


def location_fix(
    t_ns: int,
    frame_id: str,
    latitude_deg: float,
    longitude_deg: float,
    altitude_m: float,
    position_covariance_enu_m2: Sequence[float] | None = None,
    covariance_type: int = COVARIANCE_UNKNOWN,
) -> dict:
    """A ``foxglove.LocationFix``; covariance is 9 numbers, ENU, row-major, m^2 (zeros if unknown)."""
    covariance = [0.0] * 9 if position_covariance_enu_m2 is None else [float(c) for c in position_covariance_enu_m2]
    if len(covariance) != 9:
        raise ValueError(f"position covariance needs 9 numbers, got {len(covariance)}")
    if covariance_type not in (0, 1, 2, 3):
        raise ValueError(f"position_covariance_type must be 0..3, got {covariance_type}")
    return {
        "timestamp": time_fields(t_ns),
        "frame_id": frame_id,
        "latitude": float(latitude_deg),
        "longitude": float(longitude_deg),
        "altitude": float(altitude_m),
        "position_covariance": covariance,
        "position_covariance_type": int(covariance_type),
    }


#: The rotation NED -> ENU (x_e = y_n, y_e = x_n, z_e = -z_n): 180 deg about (1, 1, 0)/sqrt 2.
NED_IN_ENU_Q_WXYZ = (0.0, math.sqrt(0.5), math.sqrt(0.5), 0.0)


def ned_in_enu_transform(t_ns: int, enu_frame_id: str = "enu", ned_frame_id: str = "ned") -> dict:
    """The static transform that lets Foxglove (z up) draw poses logged in NED."""
    return frame_transform(t_ns, enu_frame_id, ned_frame_id, (0.0, 0.0, 0.0), NED_IN_ENU_Q_WXYZ)


def infer_schema(value: Any, *, title: str | None = None) -> JsonSchema:
    """A simple JSON schema for ``value`` (the first message of an undeclared topic).

    Arrays take their item schema from the first element; numpy scalars and arrays map
    to numbers (that is how orjson writes them).
    """
    schema = _infer(value)
    if title is not None:
        schema["title"] = title
    return schema


def _infer(value: Any) -> JsonSchema:
    if isinstance(value, bool):
        return {"type": "boolean"}
    if isinstance(value, int):
        return {"type": "integer"}
    if isinstance(value, float):
        return {"type": "number"}
    if isinstance(value, str):
        return {"type": "string"}
    if value is None:
        return {"type": "null"}
    if isinstance(value, Mapping):
        return _object({str(k): _infer(v) for k, v in value.items()})
    dtype = getattr(value, "dtype", None)
    if dtype is not None:  # numpy scalar or array, without importing numpy here
        kind = {"b": "boolean", "i": "integer", "u": "integer"}.get(dtype.kind, "number")
        item: JsonSchema = {"type": kind}
        for _ in range(getattr(value, "ndim", 0)):
            item = {"type": "array", "items": item}
        return item
    if isinstance(value, (list, tuple)):
        return {"type": "array", "items": _infer(value[0]) if value else {}}
    raise TypeError(f"cannot log a value of type {type(value).__name__} as JSON (use write_raw for bytes)")
