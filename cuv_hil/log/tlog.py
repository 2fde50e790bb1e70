"""Export the MAVLink traffic of a flight log as a ``.tlog`` (MAVProxy, mavlogdump, QGC replay).

A tlog is, per packet, an 8-byte big-endian uint64 time in microseconds since the Unix
epoch followed by the raw MAVLink packet (pymavlink ``mavutil.mavlogfile`` reads it that
way). The log's times are simulated ns from the start of the run, so the epoch time is
the recorder's ``start_wall_ns`` (metadata record ``cuv-hil``) plus the log time.

Each logged datagram is split into its MAVLink packets with pymavlink's parser (common
dialect); bytes that do not parse as a valid packet -- a peer's garbage, a message
outside the common dialect -- are counted and left out, so every tlog entry is one
whole packet.
"""

from __future__ import annotations

import base64
import binascii
import os
import struct
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

import cuv_hil.mavlink.esc_status  # noqa: F401  (registers ESC_STATUS, which the HIL link carries)
from cuv_hil.errors import UserError
from cuv_hil.log.reader import FlightLog
from cuv_hil.log.recorder import METADATA_NAME
from cuv_hil.log.scan import Progress
from cuv_hil.log.schemas import LINK_BYTES

_TIMESTAMP = struct.Struct(">Q")
_REPORT_EVERY = 5000


@dataclass(frozen=True)
class TlogReport:
    packets: int
    datagrams: int
    bad_datagrams: int  # held bytes that are not a valid MAVLink packet (dropped)
    topics: tuple[str, ...]


def start_wall_us(log: FlightLog) -> int:
    """Epoch µs of log time 0: the earliest ``start_wall_ns`` of the log's segments (0 if none)."""
    starts = [int(data["start_wall_ns"]) for name, data in log.metadata if name == METADATA_NAME and "start_wall_ns" in data]
    return min(starts) // 1000 if starts else 0


def mavlink_topics(log: FlightLog) -> list[str]:
    return sorted({c.topic for c in log.channels.values() if log.schema_of(c)[0] == LINK_BYTES})


def split_packets(datagram: bytes) -> tuple[list[bytes], bool]:
    """The valid MAVLink packets in ``datagram``, and whether some bytes were not one."""
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True
    packets, bad = [], False
    try:
        messages = parser.parse_buffer(datagram) or []
    except mavlink2.MAVError:
        return [], True
    for message in messages:
        if isinstance(message, mavlink2.MAVLink_bad_data):
            bad = True
        else:
            packets.append(bytes(message.get_msgbuf()))
    return packets, bad or parser.buf_len() > 0  # leftover bytes: a torn packet


def export_tlog(
    log: FlightLog,
    out_path: str | os.PathLike,
    *,
    topics: Iterable[str] | None = None,
    progress: Progress | None = None,
) -> TlogReport:
    """Write the MAVLink packets of ``topics`` (default: every raw-bytes topic) in time order."""
    available = mavlink_topics(log)
    chosen = available if topics is None else list(topics)
    unknown = sorted(set(chosen) - set(available))
    if unknown or not chosen:
        raise UserError(
            f"{log.path}: no raw MAVLink topic {', '.join(map(repr, unknown)) if unknown else 'at all'}; "
            f"raw topics: {', '.join(available) or 'none'}"
        )
    t0_us = start_wall_us(log)
    packets = datagrams = bad = 0
    total = sum(s.count for s in log.summary().topics if s.topic in chosen)
    out_path = Path(out_path)
    try:
        f = open(out_path, "wb")
    except OSError as exc:
        raise UserError(f"cannot create {out_path}: {exc.strerror or exc}") from exc
    with f:
        for message in log.messages(chosen, allow_damaged=True):
            if message.data.get("protocol") != "mavlink":
                continue
            datagrams += 1
            try:
                raw = base64.b64decode(message.data["data"], validate=True)
            except (KeyError, TypeError, binascii.Error):
                bad += 1
                continue
            found, torn = split_packets(raw)
            bad += torn
            stamp = _TIMESTAMP.pack(t0_us + message.t_ns // 1000)
            for packet in found:
                f.write(stamp + packet)
            packets += len(found)
            if progress is not None and datagrams % _REPORT_EVERY == 0:
                progress(datagrams, total)
    error = log.damage_error()
    if error is not None:
        raise error
    return TlogReport(packets, datagrams, bad, tuple(chosen))
